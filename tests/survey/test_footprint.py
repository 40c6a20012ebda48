"""Footprints: RA/Dec bounds with wrap-around, random directions, HEALPix without healpy."""

import importlib.util

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.survey.footprint import Footprint


def test_bounds_and_wrap_around():
    strip = Footprint.from_bounds(150, 225, -5, 5)
    assert strip.ra_width == 75
    inside = strip.contains([150, 224.9, 225, 149.9, 180, 180], [0, 0, 0, 0, 5, 5.01])
    assert inside.tolist() == [True, True, False, False, True, False]
    wrapped = Footprint.from_bounds(330, 30, -10, 10)
    assert wrapped.wraps and wrapped.ra_width == 60
    assert wrapped.contains([335, 0, 29, 31, 329, -20], [0] * 6).tolist() == [
        True,
        True,
        True,
        False,
        False,
        True,
    ]
    assert Footprint.from_bounds(-10, 370, -90, 90).ra_width == 360
    # solid angle: the whole sky and a band
    assert Footprint().bounds_solid_angle == pytest.approx(4 * np.pi)
    assert strip.bounds_solid_angle == pytest.approx(np.radians(75) * 2 * np.sin(np.radians(5)))


@pytest.mark.parametrize("bounds", [(0, 10, 5, 5), (0, 10, 10, -10), (10, 10, -5, 5)])
def test_empty_footprint_is_one_line_error(bounds):
    with pytest.raises(BullseyeError, match="empty footprint") as info:
        Footprint.from_bounds(*bounds)
    assert "\n" not in str(info.value)


def test_random_directions_are_uniform_in_solid_angle():
    rng = np.random.default_rng(5)
    footprint = Footprint.from_bounds(330, 30, -20, 40)
    ra, dec = footprint.random_directions(20000, rng)
    assert footprint.contains(ra, dec).all()
    # A sub-band holds its share of the solid angle (binomial, 5 sigma).
    band = Footprint.from_bounds(340, 10, 0, 30)
    share = band.bounds_solid_angle / footprint.bounds_solid_angle
    count = np.count_nonzero(band.contains(ra, dec))
    assert abs(count - 20000 * share) < 5 * np.sqrt(20000 * share * (1 - share))
    # Uniform on the whole sphere: the fraction in a strip is its solid angle over 4 pi.
    ra, dec = Footprint().random_directions(40000, rng)
    strip = Footprint.from_bounds(150, 225, -5, 5)
    share = strip.bounds_solid_angle / (4 * np.pi)
    count = np.count_nonzero(strip.contains(ra, dec))
    assert abs(count - 40000 * share) < 5 * np.sqrt(40000 * share)


def test_random_positions_uniform_in_volume():
    rng = np.random.default_rng(6)
    p = Footprint.from_bounds(0, 90, 0, 90).random_positions(30000, 100.0, rng, 20.0)
    r = np.linalg.norm(p, axis=1)
    assert r.min() >= 20 and r.max() <= 100 and np.all(p > -1e-9)
    # fraction within r < 60: (60^3 - 20^3) / (100^3 - 20^3)
    share = (60**3 - 20**3) / (100**3 - 20**3)
    assert abs(np.mean(r < 60) - share) < 5 * np.sqrt(share * (1 - share) / 30000)


@pytest.mark.skipif(importlib.util.find_spec("healpy") is not None, reason="healpy installed")
def test_healpix_without_healpy_is_one_line_error():
    with pytest.raises(BullseyeError, match="healpy") as info:
        Footprint.from_healpix(np.ones(12, dtype=bool))
    assert "\n" not in str(info.value)
