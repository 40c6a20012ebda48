"""CIC density-contrast meshes of a snapshot's particles, real or redshift space.

The mesh is the particle grid of the run (n^3 cells for n^3 particles, the
paper's 2 Mpc cell) unless a cell size is chosen, which snapshots from other
codes need. Mass assignment is the project's one CIC kernel
(:func:`bullseye.sim._cic.paint`); docs/science.md section 3.
"""

from dataclasses import replace

import numpy as np

from .._errors import BullseyeError
from ..sim._cic import paint
from .geometry import SPACES, as_geometry, mesh_size

__all__ = ["SPACES", "density_contrast", "mesh_size", "snapshot_mesh", "space_positions"]


def density_contrast(position, box_size, n_mesh, dtype=np.float64):
    """CIC density contrast delta = rho / mean(rho) - 1 of equal-mass particles.

    Parameters
    ----------
    position : (N, 3) array
        Comoving positions in Mpc/h, in [0, box_size).
    box_size : float
        Box side in Mpc/h.
    n_mesh : int
        Cells per side.
    dtype : numpy dtype
        Of the returned mesh.

    Returns
    -------
    (n_mesh, n_mesh, n_mesh) array
        Density contrast per cell (dimensionless; its mean is zero). Cell i
        covers [i, i+1) * box/n_mesh along each axis.
    """
    n_particles = len(position)
    if n_particles == 0:
        raise BullseyeError("cannot build a density mesh from zero particles")
    mesh = paint(position, int(n_mesh), float(box_size), dtype=dtype)
    mesh *= n_mesh**3 / n_particles
    mesh -= 1
    return mesh


def space_positions(snapshot, space, axis):
    """Particle positions in real space, or in redshift space as a geometry sees them (Mpc/h).

    ``axis`` is a :class:`bullseye.fields.geometry.Geometry`, or an axis name ``"x"``, ``"y"``,
    ``"z"`` for the plane-parallel geometry along it (:meth:`Geometry.positions`).
    """
    return as_geometry(axis).positions(snapshot, space)


def snapshot_mesh(snapshot, space="real", axis="z", tags=None, cell_size=None, dtype=np.float64):
    """Density contrast of all particles, or of the tagged ones, on a periodic mesh.

    Parameters
    ----------
    snapshot : Snapshot
        The particles.
    space : {"real", "redshift"}
        Real positions, or redshift-space positions seen by the geometry ``axis``.
    axis : {"x", "y", "z"} or Geometry
        The observer of the redshift-space mapping (unused in real space): a
        :class:`bullseye.fields.geometry.Geometry`, or a line-of-sight axis name for the
        plane-parallel geometry along it.
    tags : (N,) bool array, optional
        Keep only these particles (the biased field).
    cell_size : float, optional
        Cell side in Mpc/h; default the run's particle grid (:func:`mesh_size`).
    dtype : numpy dtype
        Of the mesh.

    Returns
    -------
    mesh : (n, n, n) array
        Density contrast (dimensionless).
    cell : float
        Actual cell side in Mpc/h.
    """
    geometry = as_geometry(axis)
    n = mesh_size(snapshot, cell_size)
    if tags is not None:
        tags = np.asarray(tags)
        if tags.dtype != bool or tags.shape != (snapshot.n_particles,):
            raise BullseyeError(
                f"tags must be one boolean per particle ({snapshot.n_particles}), "
                f"got {tags.dtype} {tags.shape}"
            )
        if not tags.any():
            raise BullseyeError("no particle is tagged: the biased field is empty")
        # Map only the tagged particles (each particle maps on its own).
        snapshot = replace(snapshot, position=snapshot.position[tags],
                           velocity=snapshot.velocity[tags], id=snapshot.id[tags])  # fmt: skip
    position = geometry.positions(snapshot, space)
    return density_contrast(position, snapshot.box_size, n, dtype=dtype), snapshot.box_size / n
