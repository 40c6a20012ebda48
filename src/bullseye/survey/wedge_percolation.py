"""Percolation across a survey wedge: whether the void and structure regions inside the mask
connect the wedge's near edge to its far edge (spanning radially) and its two sides (spanning
transversely), and the filling factor at which each first does (docs/survey.md, "Percolation
across the wedge"; Thomas et al. 2003, section 2.2, for the box's axes).

Clusters are those of :func:`bullseye.stats.percolation.clusters`, the box's union-find with
the Dominik & Shandarin (1992) connectivity: occupied edge neighbours join, and occupied
diagonal neighbours join when the mean of their 2 x 2 block is above the threshold. The mask
enters by giving every cell outside it the threshold itself: such a cell is occupied in
neither phase, and in a block mean it is neutral (the block's mean is above the threshold
exactly when the mean of its cells inside the mask is), so no connection runs through the
outside of the survey. The void phase is the structure phase of the negated field: cells
strictly below the threshold.

**Edges** of a region (the mask, or its interior beyond an edge margin,
:func:`bullseye.survey.wedge_paths.wedge_interior`), from the polar coordinates of its cells
(distance r from the observer, plane angle phi): the near edge is the cells within 1.5 cells
of the region's least distance, the far edge those within 1.5 cells of its greatest (both
arcs of constant distance in a wedge; the near edge of a wedge reaching the observer is its
apex); the sides are the other cells on the region's boundary (a cell with an edge neighbour
outside the region), on either side of the region's median angle. A hole in a HEALPix mask
counts as side. A cluster spans radially when it holds a near and a far cell, transversely
when it holds a cell of each side.

**Spanning filling factors**: spanning by *some* cluster (not the box's largest cluster) only
grows as the threshold falls (cells and diagonal bonds are only added), so the first level
that spans is found exactly by bisection over the levels k / N of the region's N cells
(thresholds as :func:`bullseye.stats.thresholds.filling_factor_thresholds`): the structure
filling factor (the fraction of cells above) at which structure first spans, and the void
filling factor (the fraction below) at which void first spans; 1.0 when a phase spans only
once every cell is in it, NaN when the region itself does not connect the two edges.
"""

import numpy as np

from .._errors import BullseyeError
from ..stats.paths import KINDS
from ..stats.percolation import clusters
from ..stats.thresholds import filling_factor_thresholds
from .wedge_paths import wedge_interior

#: Directions of spanning and the edges they join.
DIRECTIONS = {"radial": ("near", "far"), "transverse": ("low", "high")}

#: Width of the near and far edges, cells: a cell's centre is within a cell's diagonal of an
#: arc of constant distance drawn across the grid.
_EDGE_WIDTH = 1.5


def wedge_edges(grid, margin=0.0):
    """The region of a wedge and its four edges.

    Parameters
    ----------
    grid : WedgeGrid
        The wedge.
    margin : float
        Edge margin in cells (:func:`~bullseye.survey.wedge_paths.wedge_interior`).

    Returns
    -------
    region : (n_u, n_v) bool array
        The cells the phases live in.
    edges : dict
        ``"near"``, ``"far"``, ``"low"``, ``"high"``: bool arrays of the region's edge cells.
    """
    region = wedge_interior(grid, margin)
    if np.count_nonzero(region) < 2:
        raise BullseyeError(
            f"the wedge has fewer than 2 cells farther than {margin:g} cells from its edge"
        )
    i, j = np.indices(grid.shape)
    u = grid.origin[0] + (i + 0.5) * grid.cell_size
    v = grid.origin[1] + (j + 0.5) * grid.cell_size
    r, phi = np.hypot(u, v) / grid.cell_size, np.arctan2(v, u)
    near = region & (r < r[region].min() + _EDGE_WIDTH)
    far = region & (r > r[region].max() - _EDGE_WIDTH)
    padded = np.pad(region, 1)
    boundary = region & ~(
        padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    )
    side = boundary & ~near & ~far
    middle = np.median(phi[region])
    return region, {
        "near": near,
        "far": far,
        "low": side & (phi < middle),
        "high": side & (phi >= middle),
    }


def _phase_labels(phase, region, level):
    """Cluster labels of the cells of ``phase`` (the image, or minus it for voids) strictly
    above ``level`` inside the region, the cells outside held at the level (occupied in
    neither phase, neutral in block means)."""
    return clusters(np.where(region, phase, level), level)[0]


def _phase(image, kind):
    """The field whose cells above a level are the phase: the image, or minus it (voids)."""
    image = np.asarray(image, dtype=np.float64)
    return image if kind == "structure" else -image


def _spanning(labels, edges):
    """{direction: True when one cluster holds cells of both its edges}."""
    out = {}
    for direction, (a, b) in DIRECTIONS.items():
        first = np.unique(labels[edges[a]])
        second = np.unique(labels[edges[b]])
        out[direction] = bool(np.intersect1d(first[first > 0], second[second > 0]).size)
    return out


def wedge_spans(image, grid, threshold, kind, margin=0.0):
    """Whether the phase ``kind`` at ``threshold`` spans the wedge radially and transversely.

    Parameters
    ----------
    image : (n_u, n_v) array
        Smoothed density contrast of the wedge.
    grid : WedgeGrid
        Its grid and mask.
    threshold : float
        Contour level (units of ``image``): structure is above it, void below.
    kind : {"void", "structure"}
        The phase.
    margin : float
        Edge margin in cells.

    Returns
    -------
    dict
        ``{"radial": bool, "transverse": bool}``.
    """
    if kind not in KINDS:
        raise BullseyeError(f"kind must be 'void' or 'structure', got {kind!r}")
    region, edges = wedge_edges(grid, margin)
    level = float(threshold) if kind == "structure" else -float(threshold)
    return _spanning(_phase_labels(_phase(image, kind), region, level), edges)


def _first_spanning(phase, region, edges):
    """{direction: the phase's filling factor k / N at which it first spans}, by bisection
    over the levels k of the N region cells sorted by the phase's value (level k midway
    between the k-th and (k+1)-th largest, below the least for k = N)."""
    ordered = np.sort(phase[region])[::-1]
    n = ordered.size
    spans_at = {}

    def spans(k):
        if k not in spans_at:
            level = 0.5 * (ordered[k - 1] + ordered[k]) if k < n else ordered[-1] - 1.0
            spans_at[k] = _spanning(_phase_labels(phase, region, level), edges)
        return spans_at[k]

    out = {}
    for direction in DIRECTIONS:
        if not spans(n)[direction]:
            out[direction] = float("nan")
            continue
        lo, hi = 0, n  # spans with hi cells in the phase, not with lo (none)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if spans(mid)[direction] else (mid, hi)
        out[direction] = hi / n
    return out


def wedge_percolation(image, grid, filling_factors, margin=0.0):
    """Spanning of the void and structure phases across a wedge, per filling factor, and the
    spanning filling factors.

    Parameters
    ----------
    image : (n_u, n_v) array
        Smoothed density contrast of the wedge.
    grid : WedgeGrid
        Its grid and mask.
    filling_factors : array_like
        Structure filling factors in (0, 1) (the fraction of the region's cells above the
        threshold, as for the paths); the void phase at a row is the cells below (a void
        filling factor of 1 - phi).
    margin : float
        Edge margin in cells (the region is the wedge's interior beyond it).

    Returns
    -------
    dict
        ``{kind}_spans_{radial,transverse}``: int arrays over the filling factors, 1 when the
        phase spans; ``{kind}_percolation_{radial,transverse}``: the phase's own filling
        factor (dimensionless, in (0, 1]; NaN when the region does not connect the edges) at
        which it first spans, repeated over the filling factors.
    """
    phi = np.atleast_1d(np.asarray(filling_factors, dtype=np.float64))
    region, edges = wedge_edges(grid, margin)
    image = np.asarray(image, dtype=np.float64)
    thresholds = np.atleast_1d(filling_factor_thresholds(image[region], phi))
    out = {}
    for kind in KINDS:
        phase = _phase(image, kind)
        levels = thresholds if kind == "structure" else -thresholds
        for direction in DIRECTIONS:
            out[f"{kind}_spans_{direction}"] = np.zeros(phi.size, dtype=np.int64)
        for k, level in enumerate(levels):
            for direction, spans in _spanning(_phase_labels(phase, region, level), edges).items():
                out[f"{kind}_spans_{direction}"][k] = int(spans)
        for direction, value in _first_spanning(phase, region, edges).items():
            out[f"{kind}_percolation_{direction}"] = np.full(phi.size, value)
    return out
