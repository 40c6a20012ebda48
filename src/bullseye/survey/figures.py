"""Figures of a survey's own geometry (docs/survey.md, "Figures and report").

- :func:`wedge_figure`, the paper's Figs. 2-3 in a survey: one slab's galaxies as a point map
  in its plane (u towards the middle of the wedge, v across, Mpc/h, the observer at the
  origin), the regions where the smoothed density lies above the threshold of a filling
  factor, and the outline of the wedge's mask; redshift space and the real-space null side by
  side when a null is given.
- :func:`rings_figure`, the Bull's Eye as it was first seen (Praton, Melott & McKee 1997,
  ApJ 479, L15): an observer inside a simulation box, a thick slab through the observer, the
  full circle. Coherent infall squashes walls along the line of sight, so in redshift space
  they bend into rings around the observer. The rings are quantified, not only shown
  (:func:`ring_crossings`): the rate of contour crossings per unit length along rays from the
  observer over that along circles around it, in distance bins. Squashed structure is crossed
  more often radially than tangentially, so the ratio exceeds 1 in redshift space and is 1 in
  real space, where the field is isotropic; its redshift-over-real ratio is drawn under the
  maps.

The crossing rate is used rather than the power of the density's gradients because it is set
by the contours alone (a level set at a filling factor, as for the paper's paths): the
gradient power of a nonlinear field is dominated by a few dense clusters, and its
radial-over-tangential ratio in one real-space disc scatters by a factor 2 around 1. For a
Gaussian field the two agree: Rice's formula makes the crossing rate along a direction
proportional to the rms gradient along it.
"""

from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .._errors import BullseyeError  # noqa: E402
from .._outputs import save_figure  # noqa: E402
from ..stats.thresholds import filling_factor_thresholds  # noqa: E402
from .slabs import wedge_density, wedge_grid  # noqa: E402

#: Filling factors of the ring measure's contours: where a smoothed field has the most
#: crossings (0.5) and the paper's structure-dominated range (0.3).
RING_FILLING_FACTORS = (0.3, 0.5)

#: Most galaxies a point map draws (a random subset beyond; the caption says so).
MAX_POINTS = 30000

SPACE_COLOURS = {"redshift": "tab:red", "real": "0.35", "null": "0.35"}

#: How figures and the report name a space: a null that is not a real-space mock (randoms of
#: the same geometry) is "null", never "real space".
SPACE_LABELS = {
    "redshift": "redshift space",
    "real": "real-space null",
    "null": "null (same footprint)",
    "double": "redshift / null",
}


@dataclass(frozen=True, eq=False)
class WedgeView:
    """One slab's wedge, ready to draw and measure.

    Attributes
    ----------
    grid : WedgeGrid
        The wedge's grid and mask.
    image : (n_u, n_v) array
        Smoothed density contrast inside the mask (0 outside).
    points : (M, 2) array
        Plane coordinates (u, v) of the slab's galaxies, Mpc/h.
    smoothing_length : float
        Gaussian sigma of ``image``, Mpc/h.
    selection : callable, optional
        The n(r) ((h/Mpc)^3 at Mpc/h) the density contrast was taken against.
    """

    grid: object
    image: np.ndarray
    points: np.ndarray
    smoothing_length: float
    selection: object = None


def wedge_view(
    position,
    slab,
    footprint,
    max_distance,
    selection,
    smoothing_length,
    weight=None,
    cell_size=None,
    min_distance=0.0,
):
    """The smoothed wedge of one slab, as :func:`bullseye.survey.statistics.slab_statistics`
    builds it (mask, selection, mask-respecting smoothing).

    Parameters
    ----------
    position : (N, 3) array
        Observer-frame galaxy positions, Mpc/h.
    slab : Slab
        The slab.
    footprint : Footprint
        The sky covered.
    max_distance : float
        Depth, Mpc/h.
    selection : callable
        n(r) in (h/Mpc)^3.
    smoothing_length : float
        Gaussian sigma, Mpc/h.
    weight : (N,) array, optional
        Galaxy weights.
    cell_size : float, optional
        Grid cell, Mpc/h; default the slab thickness.
    min_distance : float
        Near edge of the survey, Mpc/h.

    Returns
    -------
    WedgeView
    """
    position = np.asarray(position, dtype=np.float64)
    inside = slab.contains(position)
    grid = wedge_grid(slab, footprint, max_distance, cell_size, min_distance)
    w = slab.weights(position[inside])
    if weight is not None:
        w = w * np.asarray(weight, dtype=np.float64)[inside]
    uv = slab.project(position[inside])
    image = wedge_density(grid, uv, selection, float(smoothing_length), w)
    return WedgeView(grid, image, uv, float(smoothing_length), selection)


def _cell_centres(grid):
    n_u, n_v = grid.shape
    u = grid.origin[0] + (np.arange(n_u) + 0.5) * grid.cell_size
    v = grid.origin[1] + (np.arange(n_v) + 0.5) * grid.cell_size
    return u, v


def _draw_wedge(ax, view, filling_factor, rng, colour="k"):
    """Points, the regions above the threshold and the mask's outline, u up, v across."""
    u, v = _cell_centres(view.grid)
    threshold = float(filling_factor_thresholds(view.image[view.grid.mask], [filling_factor])[0])
    above = np.where(view.grid.mask, view.image, -np.inf)
    ax.contourf(v, u, above, levels=[threshold, np.inf], colors=["0.8"])
    ax.contour(v, u, above, levels=[threshold], colors=["0.45"], linewidths=0.5)
    ax.contour(v, u, view.grid.mask.astype(float), levels=[0.5], colors=["k"], linewidths=1.0)
    points = view.points
    if len(points) > MAX_POINTS:
        points = points[rng.choice(len(points), MAX_POINTS, replace=False)]
    size = float(np.clip(2e4 / max(len(points), 1), 0.6, 6.0))  # sparse wedges stay visible
    ax.scatter(points[:, 1], points[:, 0], s=size, color=colour, linewidths=0)
    ax.plot([0], [0], marker="*", color="tab:orange", markersize=9)  # the observer
    ax.set_aspect("equal")
    ax.set_xlabel("v, across the wedge [Mpc/h]")
    ax.set_ylabel("u, towards the middle of the wedge [Mpc/h]")
    return len(points), threshold


def wedge_figure(views, filling_factor=0.15, title="", seed=0):
    """The paper's Figs. 2-3 in a survey wedge: galaxies, contours and the mask.

    Parameters
    ----------
    views : dict
        label ("redshift", "real") -> :class:`WedgeView`; one panel each, side by side.
    filling_factor : float
        The grey regions lie above the threshold that leaves this fraction of the wedge's
        cells above it (counted inside the mask).
    title : str
        A heading (e.g. the slab's tilt).
    seed : int
        Seed of the subset drawn when a slab has more than :data:`MAX_POINTS` galaxies.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not views:
        raise BullseyeError("a wedge figure needs at least one wedge")
    rng = np.random.default_rng(seed)
    fig, axes = plt.subplots(1, len(views), figsize=(5.5 * len(views), 6), squeeze=False)
    for ax, (label, view) in zip(axes[0], views.items(), strict=True):
        drawn, _ = _draw_wedge(ax, view, filling_factor, rng, SPACE_COLOURS.get(label, "k"))
        name = {"redshift": "redshift space", "real": "real space"}.get(label, label)
        ax.set_title(
            f"{name}: {len(view.points)} galaxies"
            + (f" ({drawn} drawn)" if drawn < len(view.points) else "")
        )
    fig.suptitle(
        (title + "\n" if title else "")
        + f"grey: smoothed density above the threshold of phi = {filling_factor:g} "
        f"(Gaussian sigma {next(iter(views.values())).smoothing_length:.3g} Mpc/h); "
        "black line: the wedge's mask; star: the observer"
    )
    fig.tight_layout()
    return fig


# --- the Bull's Eye rings -------------------------------------------------------------------


def _pair_counts(above, valid, next_index, bin_index, n_bins):
    """Crossings and valid pairs per bin between samples i and next_index[i] (the pair's bin
    ``bin_index[i]``, -1 for none): a pair counts when both samples are valid."""
    ok = valid & valid[next_index] & (bin_index >= 0)
    crossed = ok & (above != above[next_index])
    crossings = np.bincount(bin_index[crossed], minlength=n_bins)[:n_bins]
    pairs = np.bincount(bin_index[ok], minlength=n_bins)[:n_bins]
    return crossings, pairs


def ring_crossings(view, distance_edges, filling_factors=RING_FILLING_FACTORS, step=None):
    """Contour crossings along rays from the observer and along circles around it.

    The wedge's image is sampled (bilinear, :func:`bullseye.survey.wedge_paths._sample`)
    every ``step`` along rays spaced one cell apart at the outer edge, and every ``step``
    along circles spaced ``step`` apart in distance; a crossing of the threshold of a filling
    factor (set from the cells inside the mask) counts between two consecutive samples that
    are both inside the mask, in the distance bin of their midpoint (rays) or of the circle.

    Parameters
    ----------
    view : WedgeView
        The wedge.
    distance_edges : (n_bins + 1,) array
        Distance bins, Mpc/h.
    filling_factors : sequence of float
        Filling factors of the contours.
    step : float, optional
        Sample spacing, Mpc/h; default half a cell.

    Returns
    -------
    dict
        ``radial_crossings`` and ``tangential_crossings`` (n_bins, n_phi) counts,
        ``radial_length`` and ``tangential_length`` (n_bins,) lengths sampled, Mpc/h.
    """
    from .wedge_paths import _sample

    grid = view.grid
    edges = np.asarray(distance_edges, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0) or edges[0] < 0:
        raise BullseyeError("distance bins must be increasing, non-negative edges (Mpc/h)")
    step = 0.5 * grid.cell_size if step is None else float(step)
    n_bins = len(edges) - 1
    thresholds = filling_factor_thresholds(view.image[grid.mask], list(filling_factors))
    thresholds = np.atleast_1d(thresholds)
    # Rays: one cell apart at the outer edge; pairs (k, k + 1) along each ray.
    n_rays = int(np.ceil(2 * np.pi * edges[-1] / grid.cell_size))
    angle = (np.arange(n_rays) + 0.5) * 2 * np.pi / n_rays
    radius = edges[0] + np.arange(int(np.floor((edges[-1] - edges[0]) / step)) + 1) * step
    u, v = radius[None] * np.cos(angle)[:, None], radius[None] * np.sin(angle)[:, None]
    values, valid = (a.ravel() for a in _sample(grid, view.image, u, v))
    index = np.arange(values.size).reshape(u.shape)
    next_ray = np.concatenate([index[:, 1:], index[:, -1:]], axis=1).ravel()
    middle = np.concatenate([radius[:-1] + 0.5 * step, [np.inf]])
    ray_bin = np.digitize(np.broadcast_to(middle, u.shape).ravel(), edges) - 1
    ray_bin[(ray_bin >= n_bins) | (next_ray == np.arange(values.size))] = -1
    # Circles: every `step` in distance, each sampled every `step` of arc, closed.
    circles = edges[0] + (np.arange(int(np.floor((edges[-1] - edges[0]) / step))) + 0.5) * step
    counts = np.ceil(2 * np.pi * circles / step).astype(np.int64)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    circle = np.repeat(np.arange(len(circles)), counts)
    position = np.arange(counts.sum()) - start[circle]
    phase = (position + 0.5) * 2 * np.pi / counts[circle]
    r = circles[circle]
    arc_values, arc_valid = _sample(grid, view.image, r * np.cos(phase), r * np.sin(phase))
    next_arc = start[circle] + (position + 1) % counts[circle]
    arc_bin = np.digitize(r, edges) - 1
    arc_bin[arc_bin >= n_bins] = -1
    arc_length = 2 * np.pi * circles / counts  # one pair's length on each circle
    out = {
        "radial_crossings": np.zeros((n_bins, len(thresholds)), dtype=np.int64),
        "tangential_crossings": np.zeros((n_bins, len(thresholds)), dtype=np.int64),
    }
    for k, threshold in enumerate(thresholds):
        crossings, pairs = _pair_counts(values > threshold, valid, next_ray, ray_bin, n_bins)
        out["radial_crossings"][:, k] = crossings
        out["radial_length"] = pairs * step
        above = arc_values > threshold
        crossings, _ = _pair_counts(above, arc_valid, next_arc, arc_bin, n_bins)
        out["tangential_crossings"][:, k] = crossings
    ok = arc_valid & arc_valid[next_arc] & (arc_bin >= 0)
    out["tangential_length"] = np.bincount(
        arc_bin[ok], weights=arc_length[circle[ok]], minlength=n_bins
    )[:n_bins]
    return out


def crossing_ratio(measure):
    """Radial over tangential crossing rate (per Mpc/h) of :func:`ring_crossings`, per bin and
    filling factor; NaN where a direction has no sampled length or the circles no crossing."""
    with np.errstate(invalid="ignore", divide="ignore"):
        radial = measure["radial_crossings"] / measure["radial_length"][:, None]
        tangential = measure["tangential_crossings"] / measure["tangential_length"][:, None]
        ratio = radial / tangential
    return np.where(np.isfinite(ratio), ratio, np.nan)


def default_ring_bins(view, bins=5):
    """Distance edges (Mpc/h) from 2 smoothing lengths (the observer's neighbourhood, where a
    circle is a few cells round) to 2 short of the edge (where the masked smoothing is one
    sided), in ``bins`` equal bins."""
    far = float(view.grid.distance[view.grid.mask].max())
    lo, hi = 2 * view.smoothing_length, far - 2 * view.smoothing_length
    if not hi > lo:
        raise BullseyeError(
            f"the circle of {far:.3g} Mpc/h is too small for rings at a smoothing of "
            f"{view.smoothing_length:.3g} Mpc/h"
        )
    return np.linspace(lo, hi, int(bins) + 1)


def _pooled(measures):
    """Crossing counts and lengths summed over several wedges."""
    return {k: sum(m[k] for m in measures) for k in measures[0]}


def _spread(values):
    """Error of the mean over wedges (n, ...): sample std / sqrt(n); NaN for one wedge."""
    values = np.asarray(values)
    if len(values) < 2:
        return np.full(values.shape[1:], np.nan)
    return np.nanstd(values, axis=0, ddof=1) / np.sqrt(len(values))


def ring_table(views, bins=5, filling_factors=RING_FILLING_FACTORS, distance_edges=None):
    """The rings, quantified: radial over tangential crossing rates per distance bin.

    Parameters
    ----------
    views : dict
        ``"redshift"`` and ``"real"`` -> lists of :class:`WedgeView`, paired in order (the
        same slab of the same galaxies), e.g. of :func:`ring_views` (several observers may be
        concatenated).
    bins : int
        Number of distance bins (:func:`default_ring_bins` of the first wedge).
    filling_factors : sequence of float
        Contours of the measure.
    distance_edges : array, optional
        The bins' edges instead, Mpc/h.

    Returns
    -------
    list of dict
        One row per bin and filling factor: ``distance_lo_mpch``, ``distance_hi_mpch``,
        ``distance_mpch`` (middle), ``filling_factor``, ``ratio_{redshift,real}`` (crossings
        per Mpc/h radially over tangentially, pooled over the wedges) and their ``_error``
        (the scatter of single wedges over sqrt(n), NaN for one), ``double_ratio`` (redshift
        over real, pooled) and ``double_ratio_error`` (from the paired per-wedge double ratios),
        ``n_wedges``.
    """
    if len(views["redshift"]) != len(views["real"]) or not views["real"]:
        raise BullseyeError("the rings need paired real and redshift-space wedges")
    edges = default_ring_bins(views["real"][0], bins) if distance_edges is None else distance_edges
    measures = {
        space: [ring_crossings(v, edges, filling_factors) for v in views[space]]
        for space in ("redshift", "real")
    }
    single = {space: np.array([crossing_ratio(m) for m in measures[space]]) for space in measures}
    ratio = {space: crossing_ratio(_pooled(measures[space])) for space in measures}
    double = single["redshift"] / single["real"]
    rows = []
    for b in range(len(edges) - 1):
        for k, phi in enumerate(filling_factors):
            rows.append(
                {
                    "distance_lo_mpch": float(edges[b]),
                    "distance_hi_mpch": float(edges[b + 1]),
                    "distance_mpch": float(0.5 * (edges[b] + edges[b + 1])),
                    "filling_factor": float(phi),
                    "ratio_redshift": float(ratio["redshift"][b, k]),
                    "ratio_redshift_error": float(_spread(single["redshift"])[b, k]),
                    "ratio_real": float(ratio["real"][b, k]),
                    "ratio_real_error": float(_spread(single["real"])[b, k]),
                    "double_ratio": float(ratio["redshift"][b, k] / ratio["real"][b, k]),
                    "double_ratio_error": float(_spread(double)[b, k]),
                    "n_wedges": len(views["real"]),
                    "r2_n_per_mpch_sr": _r2_n(views["real"][0], 0.5 * (edges[b] + edges[b + 1])),
                }
            )
    return rows


def _r2_n(view, r):
    """Galaxies per unit distance and solid angle, r^2 n(r) (per Mpc/h per sr), at r (Mpc/h)
    of the view's selection; NaN without one."""
    return float("nan") if view.selection is None else float(r**2 * view.selection(r))


def _selection_curve(ax, view):
    """r^2 n(r) of the rings' selection on a second axis, its peak marked."""
    far = float(view.grid.distance[view.grid.mask].max())
    r = np.linspace(far / 400, far, 400)
    curve = r**2 * view.selection(r)
    twin = ax.twinx()
    twin.plot(r, curve, color="tab:blue", lw=1.2, label="selection r^2 n(r)")
    twin.axvline(r[np.argmax(curve)], color="tab:blue", lw=0.8, ls=":")
    twin.set_ylabel("r^2 n(r) [galaxies per Mpc/h per sr]", color="tab:blue")
    twin.legend(fontsize=8, loc="lower right")


def _ring_curves(ax, rows, filling_factor, view=None):
    """The ratio curves under the maps: redshift, real and redshift over real."""
    sel = [r for r in rows if abs(r["filling_factor"] - filling_factor) < 1e-12]
    distance = np.array([r["distance_mpch"] for r in sel])
    for key, label, style in (
        ("ratio_redshift", "redshift space", {"color": SPACE_COLOURS["redshift"]}),
        ("ratio_real", "real space", {"color": SPACE_COLOURS["real"]}),
        ("double_ratio", "redshift / real", {"color": "k", "linestyle": "--"}),
    ):
        value = np.array([r[key] for r in sel])
        error = np.array([r[f"{key}_error"] for r in sel])
        ax.errorbar(distance, value, yerr=np.nan_to_num(error), capsize=3, label=label, **style)
    ax.axhline(1, color="0.5", lw=0.6)
    ax.set_xlabel("distance from the observer [Mpc/h]")
    ax.set_ylabel("crossings per Mpc/h, radial / tangential")
    ax.legend(fontsize=8)
    if view is not None and view.selection is not None:
        _selection_curve(ax, view)


def rings_figure(views, rows, filling_factor=RING_FILLING_FACTORS[0], seed=0):
    """The Bull's Eye rings: real and redshift space of one slab through the observer, and
    the crossing-rate ratio against distance under them.

    Parameters
    ----------
    views : dict
        ``"real"`` and ``"redshift"`` -> list of :class:`WedgeView` (the first is drawn).
    rows : list of dict
        :func:`ring_table` of the views.
    filling_factor : float
        The contours drawn and the curve shown (one of the table's filling factors).
    seed : int
        Seed of the subset of points drawn.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not any(abs(r["filling_factor"] - filling_factor) < 1e-12 for r in rows):
        raise BullseyeError(f"the ring table has no filling factor {filling_factor:g}")
    rng = np.random.default_rng(seed)
    fig = plt.figure(figsize=(11, 10.5))
    grid = fig.add_gridspec(2, 2, height_ratios=(2.2, 1))
    for col, space in enumerate(("real", "redshift")):
        ax = fig.add_subplot(grid[0, col])
        view = views[space][0]
        drawn, _ = _draw_wedge(ax, view, filling_factor, rng, SPACE_COLOURS[space])
        subset = f" ({drawn} drawn)" if drawn < len(view.points) else ""
        ax.set_title(f"{space} space: {len(view.points)} galaxies{subset}")
        ax.set_xlabel("v [Mpc/h]")
        ax.set_ylabel("u [Mpc/h]")
    _ring_curves(fig.add_subplot(grid[1, :]), rows, filling_factor, views["real"][0])
    first = views["real"][0]
    fig.suptitle(
        f"Bull's Eye rings (Praton, Melott & McKee 1997): a {first.grid.slab.thickness:.3g} "
        f"Mpc/h slab through the observer, sigma {first.smoothing_length:.3g} Mpc/h, grey "
        f"above phi = {filling_factor:g}; below, over {rows[0]['n_wedges']} slab(s)"
    )
    fig.tight_layout()
    return fig


def write_csv(path, rows):
    """Rows (dicts of one set of keys) as CSV, written atomically."""
    import csv

    from .._io import atomic_path

    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def write_rings(directory, views, rows, filling_factor=RING_FILLING_FACTORS[0]):
    """Write ``rings.png``, ``rings.pdf`` and the measure ``rings.csv`` into ``directory``;
    return the three paths."""
    from pathlib import Path

    directory = Path(directory)
    figure = rings_figure(views, rows, filling_factor)
    png, pdf = save_figure(figure, directory, "rings")
    return png, pdf, write_csv(directory / "rings.csv", rows)


# --- ratio curves ---------------------------------------------------------------------------


def ratio_medians(rows, space="redshift", median_error=None):
    """Median over slabs of the radial/transverse path ratios, per kind and filling factor.

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`bullseye.survey.statistics.slab_statistics` (``slab_statistics.csv``).
    space : str
        A label for the rows ("redshift", "real" for a real-space null, "null" for any other
        null such as randoms, "double" for the double ratio columns ``{kind}_double_ratio``).
    median_error : callable, optional
        values -> half-width of the 68% interval of their median (the survey's errors);
        without it the error column is NaN.

    Returns
    -------
    list of dict
        ``space``, ``kind``, ``filling_factor``, ``median``, ``slab_p16``, ``slab_p84`` (16th
        and 84th percentiles of single slabs: their spread, not an interval of the median, so
        not named lo68 / hi68 as the intervals of survey_ensemble.csv are), ``error`` and
        ``n_slabs`` (slabs with a finite ratio).
    """
    suffix = "double_ratio" if space == "double" else "ratio"
    out = []
    for kind in ("void", "structure"):
        column = f"{kind}_{suffix}"
        if not rows or column not in rows[0]:
            continue
        for phi in sorted({float(r["filling_factor"]) for r in rows}):
            values = np.array(
                [float(r[column]) for r in rows if float(r["filling_factor"]) == phi], float
            )
            values = values[np.isfinite(values)]
            if not len(values):
                continue
            lo, median, hi = np.percentile(values, [16, 50, 84])
            error = float(median_error(values)) if median_error is not None else np.nan
            out.append(
                {
                    "space": space,
                    "kind": kind,
                    "filling_factor": phi,
                    "median": float(median),
                    "slab_p16": float(lo),
                    "slab_p84": float(hi),
                    "error": error,
                    "n_slabs": len(values),
                }
            )
    return out


def ratio_curve_figure(medians):
    """Median path ratio (radial / transverse) against filling factor, void and structure
    paths, redshift space and its null: the survey's Fig. 5.

    Parameters
    ----------
    medians : list of dict
        Rows of :func:`ratio_medians` (any spaces).
    """
    kinds = [k for k in ("void", "structure") if any(m["kind"] == k for m in medians)]
    if not kinds:
        raise BullseyeError("no path ratios to draw")
    fig, axes = plt.subplots(1, len(kinds), figsize=(5.5 * len(kinds), 4.2), squeeze=False)
    styles = {"redshift": SPACE_COLOURS["redshift"], "real": SPACE_COLOURS["real"]}
    styles["null"] = SPACE_COLOURS["real"]
    for ax, kind in zip(axes[0], kinds, strict=True):
        for n, space in enumerate(dict.fromkeys(m["space"] for m in medians)):
            sel = [m for m in medians if (m["kind"], m["space"]) == (kind, space)]
            if not sel:
                continue
            phi = np.array([m["filling_factor"] for m in sel])
            median = np.array([m["median"] for m in sel])
            colour = styles.get(space, f"C{n}")
            label = SPACE_LABELS.get(space, space)
            spread = [m["slab_p16"] for m in sel], [m["slab_p84"] for m in sel]
            ax.fill_between(phi, *spread, color=colour, alpha=0.12)
            error = np.array([m["error"] for m in sel])
            ax.errorbar(
                phi, median, yerr=np.nan_to_num(error), color=colour, capsize=2, label=label
            )
        ax.axhline(1, color="0.5", lw=0.6)
        ax.set_xlabel("filling factor phi (fraction of the wedge's cells above)")
        ax.set_ylabel(f"median {kind} path ratio, radial / transverse")
        ax.set_title(f"{kind} paths")
        ax.legend(fontsize=8)
    errors = any(np.isfinite(m["error"]) for m in medians)
    fig.suptitle(
        "Median over slabs; bands: 68% of single slabs"
        + ("; bars: the error of the median" if errors else "")
    )
    fig.tight_layout()
    return fig
