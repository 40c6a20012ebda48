"""The ``hod_scaled`` kind: an HOD whose M_0 and M_1 move with M_min, floored at resolution."""

import math
from dataclasses import asdict

import numpy as np
import pytest

from bullseye.tracers import hod_scaled
from bullseye.tracers.halos import HaloCatalog
from bullseye.tracers.hod import expected_number_density, mean_occupation
from tracers._fake_halos import fake_halos

PARAMS = {**hod_scaled.DEFAULTS, "log_m0_offset": -0.2, "log_m1_offset": 1.1, "alpha": 0.9}
#: 1e11 Msun/h particles: the floor of 20 members is log10(2e12) = 12.301.
ATTRS = {"min_members": 20, "particle_mass": 1e11, "omega_m": 0.3, "linking_length": 0.2}


def _halos(n=3000, box=200.0):
    return HaloCatalog(**{**asdict(fake_halos(n, box, seed=3)), "attrs": ATTRS})


def test_offsets_tie_m0_and_m1_to_m_min():
    hod = hod_scaled.occupation(PARAMS, 13.1)
    assert (hod.log_m_min, hod.log_m0, hod.log_m1) == pytest.approx((13.1, 12.9, 14.2))
    # the occupation is Zheng et al.'s at those masses, by hand at M = 10^14
    centrals, satellites = mean_occupation(np.array([1e14]), hod)
    assert centrals[0] == pytest.approx(0.5 * (1 + math.erf((14 - 13.1) / 0.3)))
    assert satellites[0] == pytest.approx(((1e14 - 10**12.9) / 10**14.2) ** 0.9)


def test_solved_m_min_gives_the_density_with_the_satellites_moving_along():
    halos = _halos()
    target = 2e-4  # 1600 galaxies of 3000 halos in (200 Mpc/h)^3
    log_m_min = hod_scaled.solve_scaled_log_m_min(halos, PARAMS, target)
    got = expected_number_density(halos, hod_scaled.occupation(PARAMS, log_m_min))
    assert got == pytest.approx(target, rel=1e-8)  # brentq's xtol 1e-10 in log M_min
    hod = hod_scaled.occupation(PARAMS, log_m_min)
    assert hod.log_m1 - hod.log_m_min == pytest.approx(1.1)  # moved along, not fixed


def test_a_density_beyond_the_resolved_halos_is_drawn_at_the_floor_and_flagged():
    halos = _halos()
    floor = hod_scaled.resolution_floor(halos)
    assert floor == pytest.approx(math.log10(2e12))
    rng = np.random.default_rng(0)
    asked = 1e-2  # 8e4 galaxies: more than 3000 halos give at any M_min above 12.3
    galaxies, info = hod_scaled._make(None, rng, halos, asked, **PARAMS)
    assert info["resolution_capped"] is True
    assert info["log_m_min_used"] == pytest.approx(floor)
    expected = expected_number_density(halos, hod_scaled.occupation(PARAMS, floor))
    assert expected < asked
    # the draw is the floor's HOD: its count within 5 Poisson sigma of the mean
    mean = expected * halos.box_size**3
    assert abs(len(galaxies.position) - mean) < 5 * math.sqrt(mean)


def test_a_reachable_density_is_not_capped():
    halos = _halos()
    galaxies, info = hod_scaled._make(None, np.random.default_rng(1), halos, 2e-4, **PARAMS)
    assert info["resolution_capped"] is False
    assert info["log_m_min_used"] > hod_scaled.resolution_floor(halos)
    mean = 2e-4 * halos.box_size**3
    assert abs(len(galaxies.position) - mean) < 5 * math.sqrt(mean)
