import math

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.fields.geometry import extract_slices
from bullseye.fields.slicing_rule import (
    ASPECT,
    GALAXIES,
    PAPER_CELL_SIZE,
    PAPER_SMOOTHING_LENGTH,
    dense_limit,
    slicing_rule,
)

#: Densities of the issue's range and beyond, (h/Mpc)^3: galaxies to the paper's particles.
DENSITIES = np.geomspace(1e-5, 10.0, 2001)


def _lengths(n):
    rule = slicing_rule(n)
    return np.array([rule.thickness, rule.smoothing_floor, rule.extra_smoothing])


def test_dense_limit_is_the_papers_setup():
    n_star = dense_limit()
    # the two branches meet where the paper's 2 Mpc/h smoothing holds the galaxies
    assert n_star == pytest.approx(GALAXIES / (4 * math.pi * PAPER_CELL_SIZE * 4.0), rel=1e-12)
    for n in (n_star, 0.42, 2.0, math.inf):  # the presets' particles, the paper's
        rule = slicing_rule(n)
        assert rule.thickness == PAPER_CELL_SIZE and rule.extra_smoothing == 0.0
        assert rule.slice_options() == {"thickness": 1, "smoothing_fraction": 0.5}
        assert rule.box_smoothing(4.1) == 0.5 * 4.1  # lambda = r0 / 2, bit for bit
    sparse = slicing_rule(0.999 * n_star)
    assert sparse.thickness > PAPER_CELL_SIZE and sparse.extra_smoothing > 0


def test_the_smoothing_volume_holds_the_galaxies_at_every_density():
    for n in DENSITIES:
        rule = slicing_rule(n)
        # the rule's defining equation n t 4 pi lambda_n^2 = galaxies (rounding only)
        held = n * rule.thickness * 4 * math.pi * rule.smoothing_floor**2
        assert held == pytest.approx(GALAXIES, rel=1e-12)
        assert rule.thickness >= PAPER_CELL_SIZE
        if rule.thickness > PAPER_CELL_SIZE:  # the slab grows with the kernel
            assert rule.thickness / rule.smoothing_floor == pytest.approx(ASPECT, rel=1e-12)
        # a slice of the paper's r0 (r0 / 2 = 2 Mpc/h) is smoothed by at least lambda_n
        lam = rule.box_smoothing(2 * PAPER_SMOOTHING_LENGTH)
        assert lam == pytest.approx(max(PAPER_SMOOTHING_LENGTH, rule.smoothing_floor), rel=1e-12)


def test_lengths_are_continuous_in_the_density():
    # A jump would stay as the density step shrinks; a continuous rule's steps shrink with
    # it (linearly, or as a square root at the onset of the extra smoothing): a 100 times
    # finer grid must shrink the largest neighbour difference by at least sqrt(100) - 1.
    coarse = np.array([_lengths(n) for n in DENSITIES])
    fine_n = np.geomspace(1e-5, 10.0, 200001)
    fine = np.array([_lengths(n) for n in fine_n[::7]])  # a sample of the fine grid's steps
    fine_next = np.array([_lengths(n) for n in fine_n[1::7]])
    jump_coarse = np.abs(np.diff(coarse, axis=0)).max(axis=0)
    jump_fine = np.abs(fine_next - fine).max(axis=0)
    assert np.all(jump_fine < jump_coarse / 9)
    # and across the branch point itself
    n_star = dense_limit()
    below, above = _lengths(n_star * (1 - 1e-12)), _lengths(n_star * (1 + 1e-12))
    assert np.allclose(below, above, rtol=0, atol=1e-5)


def test_rule_at_galaxy_densities():
    # n_g = 1e-3 (h/Mpc)^3: lambda_n = (5 / (4 pi 1e-3 ASPECT))^(1/3) = 8.42 Mpc/h, t = 5.61
    rule = slicing_rule(1e-3)
    assert rule.smoothing_floor == pytest.approx((5 / (4 * math.pi * 1e-3 * ASPECT)) ** (1 / 3))
    assert rule.thickness == pytest.approx(5.61, abs=0.01)
    assert rule.thickness_cells == pytest.approx(rule.thickness / PAPER_CELL_SIZE, rel=1e-15)
    options = rule.slice_options()
    assert isinstance(options["thickness"], float) and options["extra_smoothing"] > 0


@pytest.mark.parametrize("bad", [0.0, -1e-3, math.nan])
def test_a_density_that_is_not_positive_is_one_line(bad):
    with pytest.raises(BullseyeError, match="number density must be positive"):
        slicing_rule(bad)


def test_fractional_thickness_weights_the_last_plane_and_is_continuous():
    mesh = np.random.default_rng(3).normal(size=(16, 16, 16))
    whole, _ = extract_slices(mesh, "x", stride=4, thickness=2)
    # whole thicknesses keep their exact sums (the paper's setup, bit for bit)
    two = (mesh[:, :, 0::4] + mesh[:, :, 1::4]) / 2
    np.testing.assert_array_equal(whole, np.moveaxis(two, 2, 0))
    part, _ = extract_slices(mesh, "x", stride=4, thickness=2.25)
    brute = (mesh[:, :, 0::4] + mesh[:, :, 1::4] + 0.25 * mesh[:, :, 2::4]) / 2.25
    np.testing.assert_allclose(part, np.moveaxis(brute, 2, 0), rtol=1e-12, atol=1e-14)
    near, _ = extract_slices(mesh, "x", stride=4, thickness=2 + 1e-9)
    assert np.abs(near - whole).max() < 1e-8  # no jump at a whole number of cells
