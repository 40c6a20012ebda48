"""The figure of the bias-sensitivity study (docs/bias.md; issue 13 part 4).

Median void and structure path ratio (line of sight / transverse) against the
filling factor phi in redshift space, per model of the study: one panel per
tagging kernel at the default slicing (a line per nu, with the unbiased parent
and the low Omega_m model), and one panel of the slicing settings (unbiased
high, its tagged variant and low at each smoothing fraction and thickness). The
bars are realization-level errors of the ensemble median
(:func:`bullseye.stats.realizations.realization_error`: the bootstrap over whole
realizations for m >= 5, Student-t 68% intervals for 2 <= m < 5, none for m = 1).
"""

import numpy as np

from ..stats.realizations import realization_error
from .bias_shifts import DEFAULT_SLICING, slicing_key
from .bias_study import verdict_groups
from .figures import save
from .samples import select

#: The two path ratios drawn, as (column, row title).
_RATIOS = (("void_ratio", "void paths"), ("structure_ratio", "structure paths"))
#: Line styles: the unbiased parent, the tagged variants, the low model.
_PARENT = {"color": "black", "linestyle": "-"}
_LOW = {"color": "tab:green", "linestyle": (0, (8, 3))}
#: Colours of the tagged variants by increasing nu (none is the low model's green).
_NU_COLORS = ("tab:blue", "tab:orange", "tab:red", "tab:purple", "tab:brown", "tab:pink")


def ratio_curve(results, model, statistic, space="redshift", n_resamples=500, seed=0):
    """A model's ensemble median of one ratio against phi, with realization-level errors.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    model, statistic, space : str
    n_resamples, seed : int
        Of the bootstrap over realizations (m >= 5).

    Returns
    -------
    phi, median, lo68, hi68 : numpy.ndarray
        Filling factors (dimensionless) with a value, the median over slices of the
        ratio (dimensionless) and the 68% interval of that median (NaN for one realization).
    """
    rows = select(results, model=model, space=space)
    phis = np.unique(results["filling_factor"][rows].astype(np.float64))
    curve = []
    for phi in phis:
        mask = rows & select(results, filling_factor=float(phi))
        values = results[statistic][mask].astype(np.float64)
        if not np.isfinite(values).any():
            continue
        e = realization_error(values, results["realization"][mask], n_resamples, seed)
        curve.append((phi, e["median"], e["lo68"], e["hi68"]))
    if not curve:
        return tuple(np.empty(0) for _ in range(4))
    return tuple(np.array(column) for column in zip(*curve, strict=True))


def _draw(ax, results, model, statistic, label, style, offset=0.0):
    phi, median, lo, hi = ratio_curve(results, model, statistic)
    if not phi.size:
        return
    yerr = None
    if np.isfinite(lo).any():
        yerr = np.vstack([median - lo, hi - median])
    ax.errorbar(phi + offset, median, yerr=yerr, capsize=2, elinewidth=0.7, label=label, **style)


def _kernel_panel(ax, results, group, low, statistic):
    """One kernel at the default slicing: its parent, a line per nu, the low model."""
    _draw(ax, results, group[0].parent, statistic, f"{group[0].parent} (unbiased)", _PARENT)
    for i, v in enumerate(sorted(group, key=lambda v: (v.nu is None, v.nu))):
        style = {"color": _NU_COLORS[i % len(_NU_COLORS)], "linestyle": "-."}
        _draw(ax, results, v.name, statistic, f"nu = {v.nu:g}", style, 0.002 * (i + 1))
    if low is not None:
        _draw(ax, results, low, statistic, f"{low} (low Omega_m)", _LOW, -0.002)
    ax.set_title(f"{group[0].kernel} tagging")


def _slicing_panel(ax, results, groups, references, statistic):
    """Each slicing setting: unbiased high (solid), its tagged variants of the per-slicing
    verdicts (dash-dot), low (dotted)."""
    for i, reference in enumerate(references):
        color = f"C{i}"
        sf, thickness = reference.slicing
        label = f"f = {sf:g}, {thickness} cell{'s' if thickness != 1 else ''}"
        # Offset a little per setting, so that equal curves do not hide each other's bars.
        offset = 0.002 * (i - (len(references) - 1) / 2)
        style = {"color": color, "linestyle": "-"}
        _draw(ax, results, reference.high, statistic, label, style, offset)
        for v in groups.get(reference.slicing, ()):
            _draw(ax, results, v.name, statistic, None, style | {"linestyle": "-."}, offset)
        _draw(ax, results, reference.low, statistic, None, style | {"linestyle": ":"}, offset)
    ax.set_title("slicing: high (solid), tagged (dash-dot), low (dotted)")


def bias_figure(results, variants, references, default_slicing=DEFAULT_SLICING):
    """Median void and structure ratio against phi per variant, in redshift space.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    variants : sequence of bullseye.study.bias_study.Variant
    references : sequence of bullseye.study.bias_study.Reference
    default_slicing : (float, int)
        The (smoothing fraction, thickness in cells) of the per-kernel panels.

    Returns
    -------
    matplotlib.figure.Figure
        Rows: void paths, structure paths; columns: one per kernel, then the slicing settings.
    """
    import matplotlib.pyplot as plt

    default = slicing_key(*default_slicing)
    tagged = [v for v in variants if v.parent is not None]
    kernels = list(dict.fromkeys(v.kernel for v in tagged if v.slicing == default))
    low = next((r.low for r in references if r.slicing == default), None)
    per_slicing = {
        slicing: group
        for scope, _, slicing, group in verdict_groups(variants, default_slicing)
        if scope == "slicing"
    }
    ncols = len(kernels) + 1
    fig, axes = plt.subplots(
        2, ncols, figsize=(4.2 * ncols, 7.5), sharex=True, sharey="row", squeeze=False
    )
    for row, (statistic, title) in enumerate(_RATIOS):
        for col, kernel in enumerate(kernels):
            group = [v for v in tagged if v.slicing == default and v.kernel == kernel]
            _kernel_panel(axes[row, col], results, group, low, statistic)
        _slicing_panel(axes[row, -1], results, per_slicing, references, statistic)
        axes[row, 0].set_ylabel(f"{title}: median ratio L / T")
        for ax in axes[row]:
            ax.axhline(1, color="0.5", lw=0.6)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("filling factor phi")
    fig.suptitle(
        "Bias sensitivity, redshift space: median ratio of mean path lengths " + _bars_text(results)
    )
    fig.tight_layout()
    return fig


def _bars_text(results):
    """What the bars are: realization-level errors, or none with one realization a model
    (:func:`~bullseye.stats.realizations.realization_error` has none at m = 1)."""
    runs = {}
    for model, realization in zip(results["model"], results["realization"], strict=True):
        runs.setdefault(str(model), set()).add(int(realization))
    if max((len(r) for r in runs.values()), default=0) < 2:
        return "(one realization: no realization-level error of the median, so no bars)"
    return "(bars: realization-level error of the median)"


def write_bias_figure(directory, results, variants, references, default_slicing=DEFAULT_SLICING):
    """Write ``bias_sensitivity.png`` and ``.pdf`` in ``directory``; return both paths."""
    fig = bias_figure(results, variants, references, default_slicing)
    return save(fig, directory, "bias_sensitivity")
