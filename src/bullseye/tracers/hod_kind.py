"""Galaxies in friends-of-friends halos by an occupation model: the ``hod`` tracer kind.

The halos are :func:`bullseye.tracers.halos.find_halos` of the snapshot (or a catalogue
given, e.g. the study's cached halos stage); the galaxies are
:func:`bullseye.tracers.hod.populate` with the Zheng et al. (2007) five parameters and
the velocity and assembly-bias options of :class:`bullseye.tracers.hod.HODParameters`.
With a number density, log M_min is solved for it
(:func:`bullseye.tracers.hod.solve_log_m_min`) and the solved value is recorded. The
local environment of the decorated HOD (Hearin et al. 2016) is measured only when an
assembly-bias parameter is set.
"""

import dataclasses

from .._errors import BullseyeError
from .halos import find_halos
from .hod import HODParameters, halo_environment, populate, solve_log_m_min
from .kind import TracerKind

#: The occupation parameters of the kind, with HODParameters' names (log10 Msun/h for
#: the masses); defaults a sample near 1e-3 (h/Mpc)^3 when log M_min is not solved.
HOD_DEFAULTS = {
    "log_m_min": 13.0,
    "sigma_log_m": 0.3,
    "log_m0": 13.2,
    "log_m1": 14.0,
    "alpha": 1.0,
    "alpha_c": 0.0,
    "alpha_s": 1.0,
    "a_cen": 0.0,
    "a_sat": 0.0,
}
#: The halo finder's parameters (they make the halos, the study's cached stage).
HALO_DEFAULTS = {"linking_length": 0.2, "min_members": 20}


def halo_parameters(params):
    """The halo finder's share of a ``hod`` kind's parameters."""
    return {k: params[k] for k in HALO_DEFAULTS}


def _make(snapshot, rng, halos, number_density, **params):
    """HOD galaxies of one draw, and the log M_min it used (solved or given)."""
    occupation = HODParameters(**{k: float(params[k]) for k in HOD_DEFAULTS})
    if halos is None:
        halos = find_halos(snapshot, **halo_parameters(params))
    if len(halos.mass) == 0:
        raise BullseyeError("hod tracers: the snapshot has no halo above the minimum membership")
    environment = None
    if occupation.a_cen or occupation.a_sat:  # before the solve: it moves the mean density
        environment = halo_environment(snapshot, halos)
    if number_density is not None:
        log_m_min = float(solve_log_m_min(halos, occupation, number_density, environment))
        occupation = dataclasses.replace(occupation, log_m_min=log_m_min)
    galaxies = populate(halos, occupation, rng, environment=environment)
    return galaxies, {"log_m_min_used": float(occupation.log_m_min), "n_halos": len(halos.mass)}


#: The ``hod`` tracer kind (:mod:`bullseye.tracers.registry`).
KIND = TracerKind(
    "hod",
    _make,
    {**HOD_DEFAULTS, **HALO_DEFAULTS},
    units={
        **{k: "log10 Msun/h" for k in ("log_m_min", "log_m0", "log_m1")},
        "sigma_log_m": "dex",
        "alpha": "",
        "alpha_c": "of sigma_vir",
        "alpha_s": "of sigma_vir",
        "a_cen": "",
        "a_sat": "",
        "linking_length": "mean interparticle spacings",
        "min_members": "particles",
    },
    description="galaxies in FoF halos by an HOD (Zheng et al. 2007; Hearin et al. 2016)",
    selects=False,
    needs_halos=True,
    halo_parameters=tuple(HALO_DEFAULTS),
)
