"""Figures of the estimator: the posterior, the calibration curves, the coverage.

- :func:`posterior_figure`: marginal posteriors of f, f sigma8, Omega_m and b, a row per
  data set, one line per statistic set.
- :func:`calibration_figure`: the calibration's node means of a few summaries against
  Omega_m (one line per bias level, at the sigma8 nearest the data's), the emulator
  through them, and each data set's value as a band.
- :func:`coverage_figure`: the held-out coverage of the intervals against their
  nominal level, with the binomial 95% band of a calibrated estimator.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, as study/figures.py; pyplot itself is imported late

import numpy as np  # noqa: E402

from .._errors import BullseyeError  # noqa: E402
from .._io import atomic_path  # noqa: E402
from .marginals import marginal_density  # noqa: E402

#: Labels of the summarised quantities.
LABELS = {"f": "f", "f_sigma8": "f sigma8", "omega_m": "Omega_m", "b": "b"}
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "black")


def posterior_figure(data_sets, background="flat"):
    """Marginal posteriors of every data set: a panel per quantity, a band per data set.

    Each marginal is the grid posterior's density carried onto the quantity by a change
    of variables (:func:`bullseye.inference.marginals.marginal_density`), not a histogram
    of grid points, which saw-tooths; drawn by :func:`band_figure` (dotted: b held at its
    known value).

    Parameters
    ----------
    data_sets : list of (str, dict, dict or None)
        Per data set: its label; row label -> (GridPosterior, quantity -> array on its
        grid), as returned by :func:`bullseye.inference.posterior.posterior_summary` with
        ``full=True``; and quantity -> true value (a dashed line; None: unknown).
    background : str
        ``flat`` or ``open``: the calibration's, how f follows from Omega_m.
    """
    bands = []
    for label, posteriors, truth in data_sets:
        curves = {
            quantity: [
                (row, *marginal_density(posterior, quantity, background))
                for row, (posterior, _) in posteriors.items()
            ]
            for quantity in LABELS
        }
        bands.append((label, curves, truth))
    return band_figure(bands, LABELS, "posterior densities (dashed: the truth)")


def band_figure(bands, panels, title):
    """Marginal densities of several data sets: a panel per quantity, a band per data set.

    The data sets are stacked bands of one panel per quantity (top: the first), each
    band's densities scaled together to its height, so the statistic sets of a data set
    compare as in a panel of their own. Four panels for any number of data sets, each
    panel's lines one collection, laid out by fixed margins: drawing is most of
    ``bullseye estimate``'s figures' time, and axes, ticks and artists most of a
    drawing's (docs/benchmarks.md).

    Parameters
    ----------
    bands : list of (str, dict, dict or None)
        Per data set: its label; quantity -> list of (row label, x, density) (the
        quantity's units and their inverse; an x of one point is a value held fixed,
        drawn dotted); quantity -> true value (dashed; None: unknown).
    panels : dict of str to str
        The quantities drawn, in order, and their axis labels.
    title : str
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    n_bands = max(1, len(bands))
    fig, axes = plt.subplots(1, len(panels), figsize=(13.0, 1.9 * n_bands + 0.7), squeeze=False)
    axes = axes[0]
    height = _BAND_HEIGHT
    legend = {}  # row label -> its line's colour and style in the last panel's
    for ax, quantity in zip(axes, panels, strict=True):
        # every line of a panel in one collection: a line each is most of its drawing
        lines = []  # (points, colour, style, width)
        for k, (_, curves, truth) in enumerate(bands):
            base = n_bands - 1 - k  # the first data set on top
            drawn = list(zip(_COLORS, curves.get(quantity, []), strict=False))
            finite = [d.max() for _, (_, x, d) in drawn if np.size(x) > 1]
            scale = height / max(finite) if finite and max(finite) > 0 else 1.0
            for color, (row, x, density) in drawn:
                x = np.atleast_1d(x)
                if x.size == 1:  # held fixed (b known)
                    style, points = ":", [(x[0], base), (x[0], base + height)]
                else:
                    style, points = "-", np.column_stack([x, base + density * scale])
                lines.append((points, color, style, 1.5))
                if ax is axes[-1]:
                    legend.setdefault(row, (color, style))
            at = (truth or {}).get(quantity)
            if at is not None and np.isfinite(at):
                lines.append(([(at, base), (at, base + height)], "grey", "--", 1.0))
        if lines:
            segments, colors, styles, widths = zip(*lines, strict=True)
            # styles as a list: matplotlib reads a tuple of two as one dash pattern
            # (offset, sequence) and fails on ("-", "--")
            ax.add_collection(
                LineCollection(segments, colors=colors, linestyles=list(styles), linewidths=widths)
            )
            ax.autoscale_view()
        if n_bands > 1:  # the bands' separators, across the panel
            separators = np.arange(1, n_bands) - 0.03
            ax.hlines(separators, 0, 1, transform=ax.get_yaxis_transform(), color="0.8", lw=0.8)
        ax.set_xlabel(panels[quantity])
        ax.set_ylim(-0.03, n_bands - 1 + height + 0.05)
        ax.set_yticks([])
    labels = [label for label, _, _ in bands]
    axes[0].set_yticks([n_bands - 1 - k + height / 2 for k in range(len(labels))], labels)
    axes[0].tick_params(axis="y", length=0, labelsize=9, labelrotation=90)
    handles = [Line2D([], [], color=c, linestyle=style) for c, style in legend.values()]
    axes[-1].legend(
        handles, legend, fontsize=7, frameon=False, loc="upper left", bbox_to_anchor=(1.0, 1.0)
    )
    fig.suptitle(title, fontsize=9)
    fig.subplots_adjust(left=0.04, right=0.88, bottom=0.55 / fig.get_figheight(), wspace=0.08)
    fig.subplots_adjust(top=1 - 0.35 / fig.get_figheight())
    return fig


#: Height of a data set's band in the posterior figure, in units of the band spacing.
_BAND_HEIGHT = 0.9


def calibration_figure(model, node_params, node_means, node_errors, data_sets, sigma8):
    """Calibration curves of the summaries with every data set's value on them.

    Parameters
    ----------
    model : CalibratedModel
    node_params : (n, 3) array
        Omega_m, sigma8, mean b of the nodes.
    node_means, node_errors : (n, d) arrays
        Node means and their standard errors.
    data_sets : list of (str, (d,) array, (d,) array)
        Per data set: its label, summary vector and 1-sigma error (NaN where not
        measured), drawn as a band in the data set's colour.
    sigma8 : float
        The sigma8 whose nodes are drawn (the nearest on the grid is used).
    """
    import matplotlib.pyplot as plt

    names = list(model.names)
    shown = [
        i for i, n in enumerate(names) if n.endswith("0.1") or n in ("delta_phi", "kaiser_beta")
    ]
    shown = shown or list(range(min(4, len(names))))
    s8_values = np.unique(node_params[:, 1])
    s8 = s8_values[np.argmin(np.abs(s8_values - sigma8))]
    on = np.abs(node_params[:, 1] - s8) < 1e-9
    fig, axes = plt.subplots(1, len(shown), figsize=(3.4 * len(shown), 3.2), squeeze=False)
    axes = axes[0]
    levels = _bias_levels(node_params[on])
    om = np.linspace(model.ranges["omega_m"][0], model.ranges["omega_m"][1], 60)
    # the emulator along Omega_m at each level's mean b: one call for every level and panel
    nodes, curves = node_params[on], {}
    if levels:
        b_of = [np.full_like(om, nodes[rows, 2].mean()) for rows in levels.values()]
        grid = np.concatenate([np.column_stack([om, np.full_like(om, s8), b]) for b in b_of])
        mean, _ = model.emulator.predict(grid)
        curves = dict(zip(levels, np.split(mean, len(levels)), strict=True))
    for ax, j in zip(axes, shown, strict=True):
        for color, (label, rows) in zip(_COLORS, levels.items(), strict=False):
            p = node_params[on][rows]
            order = np.argsort(p[:, 0])
            ax.errorbar(
                p[order, 0],
                node_means[on][rows][order, j],
                node_errors[on][rows][order, j],
                fmt="o",
                ms=3,
                color=color,
                label=label,
            )
            ax.plot(om, curves[label][:, j], color=color, linewidth=1)
        for k, (label, data, error) in enumerate(data_sets):
            if np.isfinite(data[j]):
                shade = _DATA_SHADES[k % len(_DATA_SHADES)]
                ax.axhspan(data[j] - error[j], data[j] + error[j], color=shade, alpha=0.25)
                ax.axhline(data[j], color=shade, linewidth=1, label=f"data: {label}")
        ax.set_xlabel("Omega_m")
        ax.set_title(names[j], fontsize=9)
    # beside the last panel: inside the first, it covered nodes at high summaries
    axes[-1].legend(
        fontsize=7,
        frameon=False,
        title=f"sigma8 = {s8:g}",
        title_fontsize=7,
        loc="upper left",
        bbox_to_anchor=(1.0, 1.0),
    )
    fig.subplots_adjust(left=0.05, right=0.88, bottom=0.16, top=0.9, wspace=0.25)
    return fig


#: Colours of the data sets' bands in the calibration figure (none of the bias levels').
_DATA_SHADES = ("0.35", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")


def _bias_levels(params):
    """Rows of the nodes grouped by bias level: unbiased, then each tag by rising b."""
    levels = {}
    unbiased = np.abs(params[:, 2] - 1.0) < 1e-9
    if unbiased.any():
        levels["b = 1"] = np.flatnonzero(unbiased)
    rest = np.flatnonzero(~unbiased)
    if len(rest):
        # A node's tags are in nu order; the k-th tag of every node is one level.
        per_node = max(1, round(len(rest) / max(1, unbiased.sum())))
        order = rest.reshape(-1, per_node) if len(rest) % per_node == 0 else rest[:, None]
        for k in range(order.shape[1]):
            rows = order[:, k]
            levels[f"b ~ {params[rows, 2].mean():.2f}"] = rows
    return levels


def coverage_figure(coverage):
    """Held-out coverage against nominal level.

    Parameters
    ----------
    coverage : dict
        quantity -> (levels (k,), covered fractions (k,), number of boxes n).
    """
    import matplotlib.pyplot as plt
    from scipy import stats as scipy_stats

    fig, ax = plt.subplots(figsize=(4.2, 4.0))
    levels = np.linspace(0.01, 0.99, 99)
    n = max(v[2] for v in coverage.values())
    lo = scipy_stats.binom.ppf(0.025, n, levels) / n
    hi = scipy_stats.binom.ppf(0.975, n, levels) / n
    ax.fill_between(levels, lo, hi, color="grey", alpha=0.25, label=f"95% band, n = {n}")
    ax.plot([0, 1], [0, 1], color="grey", linewidth=1)
    for color, (quantity, (nominal, covered, _)) in zip(_COLORS, coverage.items(), strict=False):
        ax.plot(nominal, covered, "o-", ms=3, color=color, label=LABELS.get(quantity, quantity))
    ax.set_xlabel("nominal interval level")
    ax.set_ylabel("fraction of held-out boxes covered")
    ax.legend(fontsize=7, frameon=False)
    fig.tight_layout()
    return fig


def write_figure(fig, directory, name, dpi=110, formats=("png", "pdf")):
    """``name``.png and/or .pdf in ``directory`` (atomic, in ``formats``' order); returns
    the paths. Laid out already, so not cropped again (half the drawing of a save); the
    PNG at ``dpi`` (110: a screen's, for the report; the PDF is the print copy), which
    halves its pixels against the study's 150 dpi and with them most of its drawing. The
    PDF carries no creation date, so the same figure gives the same bytes."""
    import matplotlib.pyplot as plt

    unknown = [f for f in formats if f not in ("png", "pdf")]
    if unknown or not formats:
        raise BullseyeError(f"figure formats must be png and/or pdf, got {list(formats)}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in formats:
        extra = {"metadata": {"CreationDate": None}}
        if ext == "png":  # zlib's fastest level: half its time, files a tenth larger
            extra = {"dpi": dpi, "pil_kwargs": {"compress_level": 1}}
        path = directory / f"{name}.{ext}"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=ext, **extra)
        paths.append(path)
    plt.close(fig)
    return paths
