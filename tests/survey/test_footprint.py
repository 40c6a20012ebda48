"""Footprints: RA/Dec bounds with wrap-around, random directions, the catalogue's own footprint
(largest RA gap, HEALPix coverage map), HEALPix map files, HEALPix without healpy."""

import importlib.util

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.survey.footprint import (
    COVERAGE_GALAXIES,
    Footprint,
    catalog_footprint,
    ra_range_from_gap,
    read_healpix_footprint,
    write_healpix_footprint,
)
from bullseye.survey.mocks import footprint_sha256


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


def _strip(ra_min, ra_max, dec_min, dec_max, n, seed):
    """n directions uniform in solid angle inside RA/Dec bounds (deg)."""
    return Footprint.from_bounds(ra_min, ra_max, dec_min, dec_max).random_directions(
        n, np.random.default_rng(seed)
    )


@pytest.mark.parametrize("bounds", [(330, 30), (150, 225), (359, 1), (0.5, 359.5)])
def test_ra_range_from_the_largest_gap_matches_brute_force(bounds):
    ra, _ = _strip(*bounds, -5, 5, 3000, 7)
    ra_min, ra_max = ra_range_from_gap(ra)
    footprint = Footprint.from_bounds(ra_min, ra_max, -90, 90)
    assert footprint.contains(ra, np.zeros_like(ra)).all()
    # brute force: the narrowest arc holding every RA starts at one of them
    widths = [np.max((ra - start) % 360.0) for start in ra]
    assert footprint.ra_width == pytest.approx(min(widths), abs=1e-9)
    assert footprint.wraps == (bounds[0] > bounds[1] and footprint.ra_width < 359)


def test_a_strip_through_ra_zero_is_not_the_box_of_min_and_max():
    ra, dec = _strip(340, 20, -4, 4, 5000, 8)
    footprint = catalog_footprint(ra, dec, rule="bounds")
    assert footprint.wraps and footprint.ra_width == pytest.approx(40, abs=0.1)
    centre_ra, centre_dec = footprint.centre
    assert min(centre_ra, 360 - centre_ra) < 0.5 and abs(centre_dec) < 0.1  # where the data are


needs_healpy = pytest.mark.skipif(
    importlib.util.find_spec("healpy") is None, reason="healpy not installed (test extra)"
)


@needs_healpy
def test_coverage_mask_of_a_patchy_catalogue():
    import healpy

    # two patches with an empty band between them: the bounds hold both, the coverage map
    # only the patches
    ra1, dec1 = _strip(150, 170, 0, 10, 8000, 9)
    ra2, dec2 = _strip(190, 210, 0, 10, 8000, 10)
    ra, dec = np.concatenate([ra1, ra2]), np.concatenate([dec1, dec2])
    footprint = catalog_footprint(ra, dec)  # the default rule: bounds and coverage map
    nside = healpy.npix2nside(footprint.healpix_mask.size)
    # the documented rule: the finest nside with a median of >= 20 galaxies per occupied pixel
    counts = np.bincount(healpy.ang2pix(nside, ra, dec, lonlat=True), minlength=12 * nside**2)
    assert np.median(counts[counts > 0]) >= COVERAGE_GALAXIES
    finer = np.bincount(healpy.ang2pix(2 * nside, ra, dec, lonlat=True))
    assert np.median(finer[finer > 0]) < COVERAGE_GALAXIES
    assert not footprint.contains([180.0], [5.0])[0]  # the empty band is out
    assert footprint.contains([160.0, 200.0], [5.0, 5.0]).all()
    # the area is the two patches': the pixels cut by their edges are in or out by the fill
    # threshold, so along the perimeter (2 x 60 deg) each edge is off by at most about half
    # a pixel's width on average: 120 deg x pixel / 2 over the 400 deg^2
    patches = 2 * Footprint.from_bounds(150, 170, 0, 10).bounds_solid_angle
    pixel = np.degrees(healpy.nside2resol(nside))
    assert footprint.solid_angle() == pytest.approx(patches, rel=120 * pixel / 2 / 400)
    inside = footprint.contains(ra, dec)
    assert np.mean(inside) > 0.97  # only galaxies in sparse edge pixels are outside
    # random directions follow the mask
    rd, dd = footprint.random_directions(2000, np.random.default_rng(1))
    assert footprint.contains(rd, dd).all() and not np.any((rd > 172) & (rd < 188))


@needs_healpy
def test_healpix_footprint_file_round_trip(tmp_path):
    import healpy

    ra, dec = _strip(350, 10, -3, 3, 6000, 11)
    footprint = catalog_footprint(ra, dec)
    path = tmp_path / "mask.fits"
    healpy.write_map(str(path), footprint.healpix_mask.astype(np.float32), dtype=np.float32)
    back = read_healpix_footprint(path)
    np.testing.assert_array_equal(back.healpix_mask, footprint.healpix_mask)
    assert back.wraps  # the map's bounds are found by the same gap rule
    probe_ra, probe_dec = footprint.random_directions(3000, np.random.default_rng(2))
    assert back.contains(probe_ra, probe_dec).all()
    # a map without bounds in its header gets its pixels' (padded): not the catalogue's
    assert (back.ra_min, back.dec_max) != (footprint.ra_min, footprint.dec_max)
    # written with its bounds, it reads back as the same footprint, to the sha256 that keys
    # a survey calibration (in RING and NESTED order)
    for nest in (False, True):
        mask = footprint.healpix_mask
        if nest:
            mask = mask[healpy.nest2ring(healpy.npix2nside(mask.size), np.arange(mask.size))]
        source = Footprint.from_healpix(
            mask, nest, (footprint.ra_min, footprint.ra_max), (footprint.dec_min, footprint.dec_max)
        )
        written = write_healpix_footprint(tmp_path / f"bounds{nest}.fits", source)
        same = read_healpix_footprint(written)
        assert same.nest == nest and footprint_sha256(same) == footprint_sha256(source)
        assert same.contains(probe_ra, probe_dec).all()
    with pytest.raises(BullseyeError, match="no HEALPix map"):
        write_healpix_footprint(tmp_path / "none.fits", Footprint.from_bounds(0, 10, 0, 10))
    empty = tmp_path / "empty.fits"
    healpy.write_map(str(empty), np.zeros(12 * 16**2, np.float32), dtype=np.float32)
    with pytest.raises(BullseyeError, match="empty footprint"):
        read_healpix_footprint(empty)
    broken = tmp_path / "broken.fits"
    broken.write_text("not a map")
    with pytest.raises(BullseyeError, match="not a HEALPix map") as info:
        read_healpix_footprint(broken)
    assert "\n" not in str(info.value)
