"""Figures of the estimator: the posterior, the calibration curves, the coverage.

- :func:`posterior_figure`: marginal posteriors of f, f sigma8, Omega_m and b of one
  data set, one line per statistic set.
- :func:`calibration_figure`: the calibration's node means of a few summaries against
  Omega_m (one line per bias level, at the sigma8 nearest the data's), the emulator
  through them, and the data's value as a band.
- :func:`coverage_figure`: the held-out coverage of the intervals against their
  nominal level, with the binomial 95% band of a calibrated estimator.
"""

import numpy as np
from scipy import stats as scipy_stats

from ..study.figures import save

#: Labels of the summarised quantities.
LABELS = {"f": "f", "f_sigma8": r"f $\sigma_8$", "omega_m": r"$\Omega_m$", "b": "b"}
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "black")


def posterior_figure(posteriors, truth=None, background="flat", title=""):
    """Marginal posteriors of one data set.

    Each marginal is the grid posterior's density carried onto the quantity by a change
    of variables (:func:`bullseye.inference.marginals.marginal_density`), not a histogram
    of grid points, which saw-tooths.

    Parameters
    ----------
    posteriors : dict
        Row label -> (GridPosterior, quantity -> array on its grid), as returned by
        :func:`bullseye.inference.posterior.posterior_summary` with ``full=True``.
    truth : dict or None
        quantity -> true value (drawn as a vertical line; None: unknown).
    background : str
        ``flat`` or ``open``: the calibration's, how f follows from Omega_m.
    title : str
    """
    import matplotlib.pyplot as plt

    from .marginals import marginal_density

    fig, axes = plt.subplots(1, len(LABELS), figsize=(3.2 * len(LABELS), 3.0))
    for ax, (quantity, label) in zip(axes, LABELS.items(), strict=True):
        for color, (row, (posterior, _)) in zip(_COLORS, posteriors.items(), strict=False):
            x, density = marginal_density(posterior, quantity, background)
            if x.size == 1:  # held fixed (b known)
                ax.axvline(x[0], color=color, linestyle=":", label=row)
                continue
            ax.plot(x, density, color=color, label=row)
        if truth and truth.get(quantity) is not None:
            ax.axvline(truth[quantity], color="grey", linestyle="--", linewidth=1)
        ax.set_xlabel(label)
        ax.set_yticks([])
    axes[0].set_ylabel("posterior density")
    # outside the last panel: inside it, it covered the b marginals
    axes[-1].legend(fontsize=7, frameon=False, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig


def calibration_figure(model, node_params, node_means, node_errors, data, data_error, sigma8):
    """Calibration curves of the summaries with the data point on them.

    Parameters
    ----------
    model : CalibratedModel
    node_params : (n, 3) array
        Omega_m, sigma8, mean b of the nodes.
    node_means, node_errors : (n, d) arrays
        Node means and their standard errors.
    data, data_error : (d,) arrays
        The data's summary vector and its 1-sigma error (NaN where not measured).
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
    fig, axes = plt.subplots(1, len(shown), figsize=(3.4 * len(shown), 3.0))
    axes = np.atleast_1d(axes)
    levels = _bias_levels(node_params[on])
    om = np.linspace(model.ranges["omega_m"][0], model.ranges["omega_m"][1], 60)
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
            grid = np.column_stack([om, np.full_like(om, s8), np.full_like(om, p[:, 2].mean())])
            mean, _ = model.emulator.predict(grid)
            ax.plot(om, mean[:, j], color=color, linewidth=1)
        if np.isfinite(data[j]):
            ax.axhspan(data[j] - data_error[j], data[j] + data_error[j], color="grey", alpha=0.3)
            ax.axhline(data[j], color="grey", linewidth=1)
        ax.set_xlabel(r"$\Omega_m$")
        ax.set_title(names[j], fontsize=9)
    axes[0].legend(fontsize=7, frameon=False, title=rf"$\sigma_8$ = {s8:g}", title_fontsize=7)
    fig.tight_layout()
    return fig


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


def write_figure(fig, directory, name):
    """``name``.png and .pdf in ``directory`` (atomic); returns the paths. Laid out by
    ``tight_layout`` already, so not cropped again (half the drawing of a save)."""
    return save(fig, directory, name, tight=False)
