"""Stage 3 of the data flow: tracers, the points a survey would see, drawn from a snapshot.

A tracer model is a registered kind with one job: from a snapshot (and, where it needs
them, its halos) and a seeded generator, return a :class:`TracerSet` (positions,
velocities, optional weights) with its provenance. The later stages (fields, survey,
study) read tracers, never a kind's internals. The kinds and the one entry point,
:func:`make_tracers`, are :mod:`bullseye.tracers.registry`; the tracer file is
:mod:`bullseye.tracers.tracer_file`.
"""

from .registry import KINDS, make_tracers
from .tracer_file import read_tracers, tracer_snapshot, write_tracers
from .tracer_set import TracerSet

__all__ = ["KINDS", "TracerSet", "make_tracers", "read_tracers", "tracer_snapshot", "write_tracers"]
