"""Paths along open, masked lines (the edge rule) and along rays and arcs of a wedge."""

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.fields.geometry import SampledLines
from bullseye.survey.footprint import Footprint
from bullseye.survey.slabs import survey_slabs, wedge_grid
from bullseye.survey.wedge_paths import (
    open_path_lengths,
    wedge_interior,
    wedge_line_families,
    wedge_path_ratios,
)


def brute_force(values, valid, threshold, kind):
    """Paths between consecutive crossings of each valid run, both ends crossings."""
    out = []
    for line, ok in zip(values, valid, strict=True):
        runs, run = [], []
        for i, keep in enumerate(ok):
            if keep:
                run.append(i)
            else:
                runs.append(run)
                run = []
        runs.append(run)
        for run in runs:
            crossings = []
            for a, b in zip(run[:-1], run[1:], strict=True):
                x, y = line[a], line[b]
                if (x > threshold) != (y > threshold):
                    crossings.append((a + (threshold - x) / (y - x), y > threshold))
            for (p, up), (q, _) in zip(crossings[:-1], crossings[1:], strict=True):
                if up == (kind == "structure"):
                    out.append(q - p)
    return np.array(out)


def test_edge_rule_on_a_hand_made_line():
    line = np.array([[0.0, 2, 2, 0, 0, 2, 0, 0]])
    sampled = SampledLines(line, False, None)
    # up at 0.5, down at 2.5, up at 4.5, down at 5.5: structures 2 and 1; the void between
    # them 2; the voids before 0.5 and after 5.5 reach the line's ends: censored
    np.testing.assert_allclose(open_path_lengths(sampled, 1.0, "structure"), [2.0, 1.0])
    np.testing.assert_allclose(open_path_lengths(sampled, 1.0, "void"), [2.0])
    # a masked sample inside the second structure censors it and the void before it stays
    valid = np.ones_like(line, dtype=bool)
    valid[0, 5] = False
    masked = SampledLines(line, False, valid)
    np.testing.assert_allclose(open_path_lengths(masked, 1.0, "structure"), [2.0])
    np.testing.assert_allclose(open_path_lengths(masked, 1.0, "void"), [])
    # a line with no crossing gives nothing (no 2N rule in a survey)
    flat = SampledLines(np.zeros((1, 9)), False, None)
    assert open_path_lengths(flat, 1.0, "void").size == 0


@pytest.mark.parametrize("kind", ["void", "structure"])
def test_open_paths_match_brute_force(kind):
    rng = np.random.default_rng(4)
    values = np.cumsum(rng.normal(size=(30, 80)), axis=1)
    valid = rng.random(values.shape) > 0.05
    got = open_path_lengths(SampledLines(values, False, valid), 0.3, kind)
    np.testing.assert_allclose(got, brute_force(values, valid, 0.3, kind), rtol=1e-12)


def _polar_image(grid, function):
    i, j = np.indices(grid.shape)
    u = grid.origin[0] + (i + 0.5) * grid.cell_size
    v = grid.origin[1] + (j + 0.5) * grid.cell_size
    return function(np.hypot(u, v), np.arctan2(v, u))


def test_rings_give_radial_paths_and_no_arc_paths():
    strip = Footprint.from_bounds(150, 225, -5, 5)
    grid = wedge_grid(survey_slabs(strip, 200.0, tilts=[0.0])[0], strip, 200.0, cell_size=1.0)
    wavelength = 12.0  # Mpc/h = cells
    image = _polar_image(grid, lambda r, phi: np.cos(2 * np.pi * r / wavelength) + 1e-3 * phi)
    out = wedge_path_ratios(image, grid, [0.5])
    # rings: along a ray a void and the next structure path make one wavelength, each about
    # half (the median of the sector's cells is not exactly the cosine's zero; the bilinear
    # interpolation of a 12-cell cosine moves crossings by well under a tenth of a cell)
    period = out["void_radial"][0] + out["structure_radial"][0]
    assert period == pytest.approx(wavelength, abs=0.1)
    assert out["void_radial"][0] == pytest.approx(6.0, abs=0.3)
    # an arc of constant distance stays on one side: no crossing, every arc censored
    assert out["void_transverse_count"][0] == 0 and np.isnan(out["void_ratio"][0])


def test_spokes_give_arc_paths_of_their_arc_length():
    strip = Footprint.from_bounds(150, 225, -5, 5)
    grid = wedge_grid(survey_slabs(strip, 200.0, tilts=[0.0])[0], strip, 200.0, cell_size=1.0)
    period = np.radians(3.0)  # spokes: a period of 3 deg in the plane angle
    image = _polar_image(grid, lambda r, phi: np.cos(2 * np.pi * phi / period))
    lines = wedge_line_families(grid)["transverse"].sample(image)
    r_min = grid.distance[grid.mask].min()
    for row in range(10, lines.n_lines):  # arcs beyond 40 Mpc/h: spokes over 2 cells wide
        one = SampledLines(lines.values[row : row + 1], False, lines.valid[row : row + 1])
        lengths = open_path_lengths(one, 0.0, "void")
        radius = r_min + 2 + 4 * row  # arcs from r_min + stride / 2, stride 4 cells of 1
        # half a period of arc at the arc's radius, to the interpolation (under a cell)
        assert lengths.size > 0
        np.testing.assert_allclose(lengths, 0.5 * period * radius, atol=1.0)


def test_interior_is_the_cells_beyond_the_margin_from_any_outside_cell():
    strip = Footprint.from_bounds(150, 225, -5, 5)
    grid = wedge_grid(survey_slabs(strip, 40.0, tilts=[0.0])[0], strip, 40.0, cell_size=1.0)
    # brute force: distance from each cell centre to the nearest centre outside the mask (a
    # k-d tree), the ring of cells round the grid counted as outside
    from scipy.spatial import cKDTree

    padded = np.pad(grid.mask, 1)
    nearest, _ = cKDTree(np.argwhere(~padded)).query(np.argwhere(padded))
    for margin in (0.0, 1.5, 3.0):
        got = wedge_interior(grid, margin)
        expected = np.zeros_like(padded)
        expected[tuple(np.argwhere(padded).T)] = (nearest > margin) | (margin == 0)
        np.testing.assert_array_equal(got, expected[1:-1, 1:-1])
        assert not got[~grid.mask].any()


def test_margin_censors_lines_at_the_interior_edge():
    strip = Footprint.from_bounds(150, 225, -5, 5)
    grid = wedge_grid(survey_slabs(strip, 200.0, tilts=[0.0])[0], strip, 200.0, cell_size=1.0)
    wavelength = 12.0
    image = _polar_image(grid, lambda r, phi: np.cos(2 * np.pi * r / wavelength) + 1e-3 * phi)
    whole = wedge_path_ratios(image, grid, [0.5])
    inner = wedge_path_ratios(image, grid, [0.5], margin=20.0)
    # the rings' paths are the same length inside, fewer of them (20 cells off every edge)
    assert inner["void_radial"][0] == pytest.approx(whole["void_radial"][0], abs=0.3)
    assert 0 < inner["void_radial_count"][0] < whole["void_radial_count"][0]
    with pytest.raises(BullseyeError, match="farther than"):
        wedge_path_ratios(image, grid, [0.5], margin=1000.0)
