"""The paper's Figures 2-5 and a delta_phi figure, as PNG and PDF (matplotlib, Agg).

Each ``*_figure`` function takes plain arrays or table rows and returns a
matplotlib Figure, so it can be called from a notebook; :func:`make_figures`
reads a run directory's files and writes them all.

Figures of Thomas et al. (2003): 2, redshift-space point maps of one slice at
the density of L* galaxies; 3, contours of one smoothed slice at phi = 0.15,
real and redshift space, three models; 4, example structure and void paths;
5, median path ratio against phi (void/structure x redshift/real), 68% bars.
Fig. 5 has a row of panels per per-filling-factor statistic of
:mod:`bullseye.stats.registry`, and every per-slice statistic (delta_phi) gets
a histogram figure of its own, so a registered statistic is drawn without a
change here.
"""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .._outputs import save_figure as save  # noqa: E402
from ..stats import registry  # noqa: E402
from .paper import MEANINGFUL_FILLING_FACTOR, MODEL_NAMES, pretty_model  # noqa: E402

#: Line styles of the paper's Fig. 5: solid high, dash-dot high (biased), long dash low.
STYLES = {
    "high": {"color": "tab:blue", "linestyle": "-"},
    "high_biased": {"color": "tab:red", "linestyle": "-."},
    "low": {"color": "tab:green", "linestyle": (0, (8, 3))},
}


def _style(model, i=0):
    return STYLES.get(model, {"color": f"C{i + 3}", "linestyle": ":"})


def _los_vertical(slice2d, line_of_sight_array_axis):
    """The slice as an image array with the line of sight along the image's y axis (rows),
    vertical as in the paper's figures."""
    return slice2d if line_of_sight_array_axis == 0 else slice2d.T


def point_map_figure(points):
    """Paper Fig. 2: redshift-space particles of one slice, subsampled to L* density.

    Parameters
    ----------
    points : dict
        model -> (positions (n, 2) Mpc/h with the line of sight first, box_size Mpc/h,
        slice thickness Mpc/h).
    """
    models = list(points)
    fig, axes = plt.subplots(1, len(models), figsize=(4.2 * len(models), 4.4), squeeze=False)
    for ax, model in zip(axes[0], models, strict=True):
        position, box, cell = points[model]
        ax.scatter(position[:, 1], position[:, 0], s=1.5, color="k", linewidths=0)
        ax.set(xlim=(0, box), ylim=(0, box), aspect="equal")
        ax.set_xlabel("y [Mpc/h]")
        ax.set_ylabel("line of sight x [Mpc/h]")
        ax.set_title(f"{pretty_model(model)} ({len(position)} points)")
    fig.suptitle(
        f"Redshift-space slice, {cell:.3g} Mpc/h thick, at L* density (mean separation 3 Mpc/h)"
    )
    return fig


def contour_figure(slices, filling_factor=0.15):
    """Paper Fig. 3: one smoothed slice, regions above the threshold for ``filling_factor``.

    Parameters
    ----------
    slices : dict
        (model, space) -> (slice2d, line_of_sight_array_axis, cell_size Mpc/h).
    """
    from ..stats.thresholds import filling_factor_threshold

    models = list(dict.fromkeys(m for m, _ in slices))
    spaces = [s for s in ("real", "redshift") if any((m, s) in slices for m in models)]
    fig, axes = plt.subplots(
        len(spaces),
        len(models),
        figsize=(4 * len(models), 4.3 * len(spaces)),
        squeeze=False,
        layout="constrained",  # keeps each row's titles clear of the x labels above
    )
    for row, space in enumerate(spaces):
        for col, model in enumerate(models):
            ax = axes[row, col]
            if (model, space) not in slices:
                ax.set_visible(False)
                continue
            slice2d, los, cell = slices[model, space]
            image = _los_vertical(np.asarray(slice2d, dtype=np.float64), los)
            threshold = filling_factor_threshold(image, filling_factor)
            extent = image.shape[1] * cell
            coords = (np.arange(image.shape[1]) + 0.5) * cell
            ax.contourf(
                coords, coords, image, levels=[threshold, np.inf], colors=["0.25"], origin="lower"
            )
            ax.contour(coords, coords, image, levels=[threshold], colors="k", linewidths=0.5)
            ax.set(xlim=(0, extent), ylim=(0, extent), aspect="equal")
            ax.set_xlabel("transverse [Mpc/h]")
            ax.set_ylabel("line of sight [Mpc/h]")
            ax.set_title(f"{pretty_model(model)}, {space} space")
    fig.suptitle(f"Smoothed slice, regions above the threshold for phi = {filling_factor}")
    return fig


def _runs(line, threshold):
    """(start, stop, above) runs of cells on one periodic line (a picture, not the statistic)."""
    above = line > threshold
    edges = np.flatnonzero(above != np.roll(above, 1))
    if not len(edges):
        return [(0, len(line), bool(above[0]))]
    runs = []
    for i, start in enumerate(edges):
        stop = edges[(i + 1) % len(edges)]
        if stop <= start:
            stop += len(line)
        runs.append((int(start), int(stop), bool(above[start])))
    return runs


def path_example_figure(slice2d, line_of_sight_array_axis, cell_size, filling_factor=0.15):
    """Paper Fig. 4: structure (above threshold) and void paths along a few lines.

    Shown along a few columns (line of sight, vertical) and rows (transverse) of one slice;
    the statistic itself interpolates the crossings (:mod:`bullseye.stats.paths`).
    """
    from ..stats.thresholds import filling_factor_threshold

    image = _los_vertical(np.asarray(slice2d, dtype=np.float64), line_of_sight_array_axis)
    threshold = filling_factor_threshold(image, filling_factor)
    n = image.shape[0]
    extent = n * cell_size
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.imshow(
        image > threshold,
        origin="lower",
        extent=(0, extent, 0, extent),
        cmap="Greys",
        vmin=0,
        vmax=2.5,
        interpolation="nearest",
    )
    step = max(1, n // 6)
    colours = {True: "tab:red", False: "tab:blue"}
    for k in range(step // 2, n, step):
        for start, stop, above in _runs(image[k], threshold):
            for a, b in ((start, min(stop, n)), (0, stop - n)):
                if b > a:
                    y = (k + 0.5) * cell_size
                    ax.plot([a * cell_size, b * cell_size], [y, y], color=colours[above], lw=1)
        for start, stop, above in _runs(image[:, k], threshold):
            for a, b in ((start, min(stop, n)), (0, stop - n)):
                if b > a:
                    x = (k + 0.5) * cell_size
                    ax.plot([x, x], [a * cell_size, b * cell_size], color=colours[above], lw=2)
    ax.plot([], [], color="tab:red", lw=2, label="structure paths")
    ax.plot([], [], color="tab:blue", lw=2, label="void paths")
    # beside the map, not on it: any corner of the slice may hold structure
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax.set_xlabel("transverse [Mpc/h] (thin: transverse paths)")
    ax.set_ylabel("line of sight [Mpc/h] (thick: line-of-sight paths)")
    ax.set_title(f"Paths at phi = {filling_factor} (grey: above the threshold)")
    return fig


def _median_panel(ax, rows, models, statistic, space):
    """One panel of Fig. 5: each model's median of ``statistic`` in ``space`` against phi.

    Thick bars: the realization-level 68% interval of the median (none with one
    realization); thin bars: the paper's interval / sqrt(n); band: 68% of single
    slices. The bars are offset a little per model so that they do not hide each other.
    """
    for m, model in enumerate(models):
        sel = [
            r for r in rows if (r["kind"], r["space"], r["model"]) == (statistic.kind, space, model)
        ]
        if not sel:
            continue
        phi = np.array([r["phi"] for r in sel])
        median = np.array([r["median"] for r in sel])
        style = _style(model, m)
        ax.fill_between(
            phi,
            [r["lo68"] for r in sel],
            [r["hi68"] for r in sel],
            color=style["color"],
            alpha=0.12,
            linewidth=0,
        )
        ax.plot(phi, median, label=pretty_model(model), **style)
        shift = 0.004 * (m - (len(models) - 1) / 2)
        paper_error = np.array([r["median_error"] for r in sel])
        ax.errorbar(
            phi + shift,
            median,
            yerr=paper_error,
            fmt="none",
            ecolor=style["color"],
            elinewidth=0.5,
            capsize=0,
        )
        lo = np.array([r["lo68_realizations"] for r in sel], dtype=np.float64)
        hi = np.array([r["hi68_realizations"] for r in sel], dtype=np.float64)
        ok = np.isfinite(lo) & np.isfinite(hi)
        if ok.any():
            ax.errorbar(
                phi[ok] + 2 * shift,
                median[ok],
                yerr=[median[ok] - lo[ok], hi[ok] - median[ok]],
                fmt="none",
                ecolor=style["color"],
                elinewidth=1.5,
                capsize=2,
            )
    ax.axhline(1, color="0.5", lw=0.6)
    ax.axvline(MEANINGFUL_FILLING_FACTOR, color="0.4", lw=0.8, ls=":")
    ax.set_title(f"{statistic.label}, {space} space")
    ax.set_ylabel(f"median {statistic.symbol}")


def path_ratio_figure(rows):
    """Paper Fig. 5: median ratio of mean path lengths (line of sight / transverse) against phi.

    One row of panels per per-filling-factor statistic of the registry that has
    rows (void paths, structure paths), redshift space left, real space right.

    Parameters
    ----------
    rows : list of dict
        Rows of ``tables/path_ratio_medians.csv``.
    """
    kinds = {r["kind"] for r in rows}
    statistics = [s for s in registry.per_filling_factor() if s.kind in kinds]
    fig, axes = plt.subplots(
        len(statistics), 2, figsize=(10, 4 * len(statistics)), sharex=True, squeeze=False
    )
    models = list(dict.fromkeys(r["model"] for r in rows))
    for i, statistic in enumerate(statistics):
        for j, space in enumerate(("redshift", "real")):
            _median_panel(axes[i, j], rows, models, statistic, space)
    for ax in axes[-1]:
        ax.set_xlabel("filling factor phi (fraction of cells above threshold)")
    axes[0, 0].legend()
    fig.suptitle(
        "Median ratio of mean path lengths: thick bars realization-level 68% of the median, "
        "thin bars the paper's, bands 68% of single slices"
    )
    fig.tight_layout()
    return fig


def per_slice_figure(results, statistic="delta_phi"):
    """Distributions over slices of a per-slice statistic, per model, real and redshift space.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    statistic : str
        A per-slice statistic of the registry (default delta_phi = phi_L - phi_T).
    """
    entry = registry.get(statistic)
    models = list(dict.fromkeys(results["model"].tolist()))
    first = np.min(results["filling_factor"])
    one = np.abs(results["filling_factor"] - first) < 1e-12
    fig, axes = plt.subplots(1, len(models), figsize=(4.2 * len(models), 3.8), squeeze=False)
    values_all = results[entry.name][one]
    finite = values_all[np.isfinite(values_all)]
    lim = max(0.05, float(np.max(np.abs(finite)))) if len(finite) else 0.1
    bins = np.linspace(-lim, lim, 31)
    for ax, model in zip(axes[0], models, strict=True):
        for space, colour in (("real", "0.5"), ("redshift", "tab:red")):
            mask = one & (results["model"] == model) & (results["space"] == space)
            values = results[entry.name][mask]
            values = values[np.isfinite(values)]
            if len(values):
                ax.hist(
                    values,
                    bins=bins,
                    histtype="step",
                    color=colour,
                    lw=1.5,
                    label=f"{space} (median {np.median(values):+.3f})",
                )
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlabel(entry.symbol)
        ax.set_ylabel("slices")
        ax.set_title(pretty_model(model))
        ax.legend(fontsize=8, loc="upper left")  # the distributions peak near 0
    fig.suptitle(f"{entry.label} per slice")
    fig.tight_layout()
    return fig


def delta_phi_figure(results):
    """Distributions of delta_phi = phi_L - phi_T per model, real and redshift space."""
    return per_slice_figure(results, "delta_phi")


#: Fig. 3's line of sight: real and redshift space of axis x both take the planes of
#: constant z, so the two rows of panels show the same plane (docs/science.md sec. 3).
CONTOUR_AXIS = "x"


def _contour_slices(slice_files):
    """Fig. 3's slices, (model, space) -> (slice2d, los array axis, cell Mpc/h), and a caption
    part naming the plane; with the files they come from.

    The sets of line of sight x (else the first axis there is) of the first
    realization; in each, the slice on the first plane of the first set, where every
    set has it (then real and redshift space show the same plane), else each set's
    first slice.
    """
    from ..fields.slices import read_slices

    axes = sorted({k[2] for k in slice_files})
    axis = CONTOUR_AXIS if CONTOUR_AXIS in axes else axes[0]
    first = min(k[3] for k in slice_files if k[2] == axis)
    chosen = {(m, s): p for (m, s, a, r), p in slice_files.items() if a == axis and r == first}
    sets = {key: read_slices(path) for key, path in chosen.items()}
    one = next(iter(sets.values()))
    plane = (one.plane_axis, int(one.plane_index[0]))
    where = {
        key: np.flatnonzero((s.plane_axis == plane[0]) & (np.asarray(s.plane_index) == plane[1]))
        for key, s in sets.items()
    }
    shared = all(len(w) for w in where.values())
    slices = {
        key: (s.slices[where[key][0] if shared else 0], s.line_of_sight_array_axis, s.cell_size)
        for key, s in sets.items()
    }
    text = (
        f"the same plane in every panel ({plane[0]} = {plane[1]} cells)"
        if shared
        else "the first slice of each set (the planes differ between panels)"
    )
    return slices, f"line of sight {axis}, realization {first}, {text}", chosen


#: Most models a figure of the paper draws (one panel or line each): a study of many
#: models (docs/bias.md has 29) shows the paper's models first, then the others in order.
MAX_FIGURE_MODELS = 6


def figure_models(models):
    """The models the paper's figures show: the paper's (high, high_biased, low) that are
    present, then the others in the study's order, at most :data:`MAX_FIGURE_MODELS`."""
    models = list(dict.fromkeys(models))
    ordered = [m for m in models if m in MODEL_NAMES] + [m for m in models if m not in MODEL_NAMES]
    return ordered[:MAX_FIGURE_MODELS]


def _only(shown, results, path_rows, slice_files, point_files):
    """The figures' inputs restricted to the models in ``shown``."""
    keep = np.isin(results["model"], shown)
    results = {k: v[keep] for k, v in results.items()}
    path_rows = [r for r in path_rows if r["model"] in shown]
    slice_files = {k: v for k, v in slice_files.items() if k[0] in shown}
    point_files = {m: point_files[m] for m in shown if m in point_files}
    return results, path_rows, slice_files, point_files


def make_figures(directory, results, path_rows, slice_files, point_files, filling_factor=0.15):
    """Write every figure of a run into ``directory``.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    path_rows : list of dict
        Rows of the path-ratio medians table.
    slice_files : dict
        (model, space, axis, realization) -> slice-set file.
    point_files : dict
        model -> point-map file of the ``points`` task.

    Returns
    -------
    dict
        name -> (png path, pdf path, caption, source files). Only the models of
        :func:`figure_models` are drawn.
    """
    shown = figure_models(results["model"].tolist())
    results, path_rows, slice_files, point_files = _only(
        shown, results, path_rows, slice_files, point_files
    )
    made = {}
    if point_files:
        points = {}
        for model, path in point_files.items():
            with np.load(path) as f:
                points[model] = (f["position"], float(f["box_size"]), float(f["cell_size"]))
        caption = (
            "Fig. 2: particles of one redshift-space slice (line of sight x), a random subset "
            "at the density of L* galaxies, n = 0.037 h^3/Mpc^3."
        )
        made["fig2_point_maps"] = (
            *save(point_map_figure(points), directory, "fig2_point_maps"),
            caption,
            list(point_files.values()),
        )
    if slice_files:
        slices, where, chosen = _contour_slices(slice_files)
        caption = (
            f"Fig. 3: one smoothed slice ({where}), regions above the threshold "
            f"that leaves phi = {filling_factor} of the cells above it."
        )
        made["fig3_contours"] = (
            *save(contour_figure(slices, filling_factor), directory, "fig3_contours"),
            caption,
            list(chosen.values()),
        )
        key = next((k for k in (("high", "redshift"),) if k in slices), next(iter(slices)))
        caption = (
            f"Fig. 4: structure (red) and void (blue) paths along lines of one {key[1]}-space "
            f"slice of model {pretty_model(key[0])} at phi = {filling_factor}."
        )
        made["fig4_paths"] = (
            *save(path_example_figure(*slices[key], filling_factor), directory, "fig4_paths"),
            caption,
            [chosen[key]],
        )
    if path_rows:
        caption = (
            "Fig. 5: median over slices of the ratio of mean path lengths (line of sight / "
            "transverse) against filling factor; thick bars: the 68% interval of the median "
            "from the scatter between realizations (bootstrap over realizations for m >= 5, "
            "Student t for 2 <= m < 5; none for one realization); thin bars: the paper's "
            "error, the 68% interval of single slices over sqrt(n) (optimistic); bands: 68% of "
            "single slices. Only phi > 0.03 (dotted line) is meaningful."
        )
        made["fig5_path_ratios"] = (
            *save(path_ratio_figure(path_rows), directory, "fig5_path_ratios"),
            caption,
            [],
        )
    for statistic in registry.per_slice():
        caption = f"{statistic.label} per slice, real and redshift space, per model."
        figure = per_slice_figure(results, statistic.name)
        made[statistic.name] = (*save(figure, directory, statistic.name), caption, [])
    return made
