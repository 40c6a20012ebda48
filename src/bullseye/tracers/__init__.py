"""Stage 3 of the data flow: tracers, the points a survey would see, drawn from a snapshot.

A tracer model is a registered kind with one job: from a snapshot (and, where it needs
them, its halos) and a seeded generator, return a :class:`TracerSet` (positions,
velocities, optional weights) with its provenance. The later stages (fields, survey,
study) read tracers, never a kind's internals. The kinds and the one entry point,
:func:`make_tracers`, are :mod:`bullseye.tracers.registry`; the tracer file is
:mod:`bullseye.tracers.tracer_file`.

- :mod:`~bullseye.tracers.halos`: friends-of-friends halos (:func:`find_halos`);
- :mod:`~bullseye.tracers.profiles`: R_200m, sigma_vir and the NFW profile of a mass;
- :mod:`~bullseye.tracers.hod`: galaxies in halos, the Zheng et al. (2007) occupation
  (:func:`populate`).
"""

from .halos import HaloCatalog, find_halos, fof_labels, read_halos, write_halos
from .hod import (
    HODParameters,
    halo_environment,
    mean_occupation,
    populate,
    solve_log_m_min,
)
from .registry import KINDS, make_tracers
from .tracer_file import read_tracers, tracer_snapshot, write_tracers
from .tracer_set import TracerSet

__all__ = [
    "KINDS",
    "HODParameters",
    "HaloCatalog",
    "TracerSet",
    "find_halos",
    "fof_labels",
    "halo_environment",
    "make_tracers",
    "mean_occupation",
    "populate",
    "read_halos",
    "read_tracers",
    "solve_log_m_min",
    "tracer_snapshot",
    "write_halos",
    "write_tracers",
]
