"""Percolation across a wedge: analytic channels and rings, and a brute-force twin (scipy's
labelling plus the diagonal rule) over every level of small random wedges."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter, label
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from bullseye import BullseyeError
from bullseye.survey.footprint import Footprint
from bullseye.survey.slabs import survey_slabs, wedge_grid
from bullseye.survey.wedge_percolation import wedge_edges, wedge_percolation, wedge_spans

STRIP = Footprint.from_bounds(150, 225, -5, 5)


def _grid(depth, near=0.0, footprint=STRIP):
    slab = survey_slabs(footprint, depth, tilts=[0.0])[0]
    return wedge_grid(slab, footprint, depth, cell_size=1.0, min_distance=near)


def _plane(grid):
    i, j = np.indices(grid.shape)
    return grid.origin[0] + (i + 0.5) * grid.cell_size, grid.origin[1] + (j + 0.5) * grid.cell_size


def test_a_radial_channel_spans_radially_and_not_transversely():
    grid = _grid(60.0, near=10.0)
    u, v = _plane(grid)
    channel = np.where(np.abs(v) < 2.0, 1.0, 0.0)  # straight, 4 cells wide, along the ray v = 0
    assert wedge_spans(channel, grid, 0.5, "structure") == {"radial": True, "transverse": False}
    # the void on either side reaches near to far but is cut in two across
    assert wedge_spans(channel, grid, 0.5, "void") == {"radial": True, "transverse": False}
    # with an edge margin the channel still runs from the interior's near to its far edge
    assert wedge_spans(channel, grid, 0.5, "structure", margin=3.0)["radial"]


def test_a_ring_spans_transversely_and_not_radially():
    grid = _grid(60.0, near=10.0)
    u, v = _plane(grid)
    ring = np.where(np.abs(np.hypot(u, v) - 35.0) < 2.0, 1.0, 0.0)
    assert wedge_spans(ring, grid, 0.5, "structure") == {"radial": False, "transverse": True}
    assert wedge_spans(ring, grid, 0.5, "void") == {"radial": False, "transverse": True}


def test_nothing_connects_through_the_outside_of_the_mask():
    # structure strips along both sides, the outside of the mask held high: were the outside
    # structure, the strips would join round the wedge and span it transversely
    grid = _grid(60.0, near=10.0)
    u, v = _plane(grid)
    r, phi = np.hypot(u, v), np.arctan2(v, u)
    low, high = phi[grid.mask].min(), phi[grid.mask].max()
    strips = (phi < low + 3.0 / r) | (phi > high - 3.0 / r)
    image = np.where(strips, 1.0, 0.0)
    image[~grid.mask] = 5.0
    assert wedge_spans(image, grid, 0.5, "structure") == {"radial": True, "transverse": False}
    # a band along the far edge, inside the mask, does join them
    image[grid.mask & (r > 57.0)] = 1.0
    assert wedge_spans(image, grid, 0.5, "structure") == {"radial": True, "transverse": True}


def _brute_spans(phase, region, edges, level):
    """Spanning by scipy's 4-connected labels joined across 2 x 2 blocks whose two diagonal
    cells are occupied, the other two not, and whose region cells' mean exceeds the level."""
    occupied = region & (phase > level)
    labels, count = label(occupied)
    inside = region.astype(float)
    values = np.where(region, phase, 0.0)
    # 2 x 2 blocks with lower corner (i, j): the mean of their region cells
    total = values[:-1, :-1] + values[1:, :-1] + values[:-1, 1:] + values[1:, 1:]
    cells = inside[:-1, :-1] + inside[1:, :-1] + inside[:-1, 1:] + inside[1:, 1:]
    with np.errstate(invalid="ignore"):
        above = total / cells > level
    o00, o10, o01, o11 = occupied[:-1, :-1], occupied[1:, :-1], occupied[:-1, 1:], occupied[1:, 1:]
    main = o00 & o11 & ~o10 & ~o01 & above
    anti = o10 & o01 & ~o00 & ~o11 & above
    l00, l10, l01, l11 = labels[:-1, :-1], labels[1:, :-1], labels[:-1, 1:], labels[1:, 1:]
    a = np.concatenate([l00[main], l10[anti]])
    b = np.concatenate([l11[main], l01[anti]])
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(count + 1, count + 1))
    _, component = connected_components(graph, directed=False)
    joined = np.where(occupied, component[labels], -1)
    out = {}
    for direction, (e1, e2) in {"radial": ("near", "far"), "transverse": ("low", "high")}.items():
        first = set(joined[edges[e1]].tolist()) - {-1}
        out[direction] = bool(first & set(joined[edges[e2]].tolist()))
    return out


def test_percolation_matches_a_brute_force_twin_at_every_level(seed=0):
    grid = _grid(22.0, near=4.0, footprint=Footprint.from_bounds(160, 215, -5, 5))
    rng = np.random.default_rng(seed)
    image = gaussian_filter(rng.normal(size=grid.shape), 1.5)
    region, edges = wedge_edges(grid)
    phi = np.array([0.1, 0.3, 0.5, 0.7])
    got = wedge_percolation(image, grid, phi)
    n = np.count_nonzero(region)
    for kind, sign in (("structure", 1.0), ("void", -1.0)):
        phase = sign * image
        ordered = np.sort(phase[region])[::-1]
        levels = [0.5 * (ordered[k - 1] + ordered[k]) for k in range(1, n)] + [ordered[-1] - 1]
        first = {"radial": np.nan, "transverse": np.nan}
        for k, level in enumerate(levels, start=1):
            for direction, spans in _brute_spans(phase, region, edges, level).items():
                if spans and np.isnan(first[direction]):
                    first[direction] = k / n
        for direction in first:
            assert got[f"{kind}_percolation_{direction}"][0] == first[direction]
            # spanning at a row's filling factor: at or beyond the first spanning level
            own = phi if kind == "structure" else 1.0 - phi
            expected = np.rint(own * n) / n >= first[direction]
            np.testing.assert_array_equal(got[f"{kind}_spans_{direction}"], expected.astype(int))


def test_a_region_too_small_is_one_line_error():
    grid = _grid(22.0, near=4.0)
    with pytest.raises(BullseyeError, match="fewer than 2 cells"):
        wedge_percolation(np.zeros(grid.shape), grid, [0.5], margin=1000.0)
