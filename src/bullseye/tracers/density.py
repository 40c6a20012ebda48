"""Particles of high final density: the ``density`` tracer kind (a validation model).

A tracer model the calibration never saw (issue 14): the particles whose final
real-space density, CIC-painted on the particle grid and Gaussian-smoothed at one
cell, is highest. Not a model of galaxies and never calibrated on; it tests how far
the estimate moves for tracers chosen by their final density rather than their
initial one.
"""

import numpy as np

from .._errors import BullseyeError
from .._fft import irfftn, rfftn, wavenumbers
from ..sim._cic import paint
from ..sim._cic_reference import readout
from .kind import TracerKind


def _grid_cells(snapshot):
    """Cells per side of the particle grid: the run's ``n_side``, or the cube root of N."""
    if "n_side" in snapshot.attrs:
        return int(snapshot.attrs["n_side"])
    n = round(snapshot.n_particles ** (1 / 3))
    if n**3 != snapshot.n_particles:
        raise BullseyeError(
            f"{snapshot.n_particles} particles are not a cubic grid: give the density mesh n_mesh"
        )
    return n


def particle_density(snapshot, n_mesh=None):
    """Final real-space density contrast, Gaussian-smoothed at one cell, at each particle.

    Parameters
    ----------
    snapshot : Snapshot
        The particles.
    n_mesh : int, optional
        Cells per side of the mesh; default the particle grid.

    Returns
    -------
    (N,) float64
        delta (dimensionless): CIC paint, a Gaussian of sigma one cell (in Fourier
        space, periodic), CIC read back at each particle.
    """
    n = int(n_mesh or _grid_cells(snapshot))
    if n < 1:
        raise BullseyeError(f"density mesh needs at least one cell per side, got {n_mesh}")
    box = float(snapshot.box_size)
    delta = paint(snapshot.position, n, box) * (n**3 / snapshot.n_particles) - 1.0
    cell = box / n
    k = wavenumbers(n, box)
    kz = wavenumbers(n, box, real=True)
    k2 = k[:, None, None] ** 2 + k[None, :, None] ** 2 + kz[None, None, :] ** 2
    smoothed = irfftn(rfftn(delta) * np.exp(-0.5 * k2 * cell**2), delta.shape)
    return readout(np.ascontiguousarray(smoothed), snapshot.position, box)


def density_tracers(snapshot, fraction, n_mesh=None):
    """The ``fraction`` of particles of highest smoothed final density ((N,) bool).

    Exactly round(fraction N) particles (:func:`particle_density`; ties broken by order).
    """
    if not 0 < fraction <= 1:
        raise BullseyeError(f"tracer fraction must lie in (0, 1], got {fraction}")
    density = particle_density(snapshot, n_mesh)
    count = int(round(fraction * len(density)))
    tags = np.zeros(len(density), dtype=bool)
    if count:
        tags[np.argsort(-density, kind="stable")[:count]] = True
    return tags


def _select(snapshot, threshold, fraction, n_mesh):
    """Particles above a density contrast ``threshold``, or the densest ``fraction``."""
    if (threshold is None) == (fraction is None):
        raise BullseyeError("density tracers: give a threshold or a fraction, exactly one")
    if fraction is not None:
        return density_tracers(snapshot, float(fraction), n_mesh)
    threshold = float(threshold)
    if not np.isfinite(threshold) or threshold <= -1:
        raise BullseyeError(f"density threshold must be a contrast above -1, got {threshold}")
    return particle_density(snapshot, n_mesh) > threshold


#: The ``density`` tracer kind (:mod:`bullseye.tracers.registry`).
KIND = TracerKind(
    "density",
    _select,
    {"threshold": None, "fraction": None, "n_mesh": None},
    units={
        "threshold": "density contrast, smoothed at one cell",
        "fraction": "of the particles",
        "n_mesh": "cells per side",
    },
    description="particles of high final density (validation only, never calibrated on)",
    calibrated=False,
)
