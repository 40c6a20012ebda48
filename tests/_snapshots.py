"""Snapshots for tests, importable from every folder (tests/conftest.py puts tests/ on the path)."""

import numpy as np

from bullseye.sim.ic import lpt_displacements
from bullseye.sim.snapshot import Snapshot


def lattice_snapshot(delta_linear, box, displacement_scale=0.0, order=None):
    """Particles on the Lagrangian lattice moved by Zel'dovich displacements of
    ``delta_linear`` times ``displacement_scale`` (Mpc/h), ids in lattice order
    (or permuted by ``order``)."""
    n = delta_linear.shape[0]
    q = (np.indices((n, n, n)).reshape(3, -1).T + 0.5) * (box / n)
    ids = np.arange(n**3, dtype=np.uint64)
    if displacement_scale:
        psi1, _ = lpt_displacements(delta_linear, box, lpt_order=1)
        q = q + displacement_scale * psi1
    if order is not None:
        q, ids = q[order], ids[order]
    position = np.mod(q, box).astype(np.float32)
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=1.0,
        omega_lambda=0.0,
        h=2 / 3,
        position=position,
        velocity=np.zeros_like(position),
        id=ids,
        delta_linear=delta_linear.astype(np.float32),
        attrs={"n_side": n},
    )


def points_snapshot(position, box, n_side=16):
    """A snapshot of particles at given positions (Mpc/h), at rest, ids in order; ``n_side``
    sets the mesh the density-based code paints on."""
    n = len(position)
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=0.3,
        omega_lambda=0.7,
        h=0.7,
        position=np.asarray(position).astype(np.float32),
        velocity=np.zeros((n, 3), np.float32),
        id=np.arange(n, dtype=np.uint64),
        attrs={"n_side": n_side},
    )
