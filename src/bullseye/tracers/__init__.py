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

import importlib

#: Public name -> the module of this package that defines it. They are imported when first
#: used (PEP 562): the halo finder and the kinds pull in numba, which a command that only
#: reads a config should not pay for.
_EXPORTS = {
    "HaloCatalog": "halos",
    "find_halos": "halos",
    "fof_labels": "halos",
    "read_halos": "halos",
    "write_halos": "halos",
    "HODParameters": "hod",
    "halo_environment": "hod",
    "mean_occupation": "hod",
    "populate": "hod",
    "solve_log_m_min": "hod",
    "KINDS": "registry",
    "make_tracers": "registry",
    "read_tracers": "tracer_file",
    "tracer_snapshot": "tracer_file",
    "write_tracers": "tracer_file",
    "TracerSet": "tracer_set",
}


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))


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
