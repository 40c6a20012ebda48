"""The bias-sensitivity study (docs/bias.md; issue 13 part 4): does the paper's claim hold?

Thomas et al. (2003, sec. 2.1 and Table 1) find the void path ratio at phi = 0.1
hardly changed by bias (P = 0.1118 for high against high biased, b = 1.8) and
propose it as an Omega_0 statistic. This module measures how far bias moves it,
in units of Omega_m, from the per-slice table of a run that holds tagged subsets
of one simulated model (:class:`Variant`) and a high and a low Omega_m model at
each slicing setting (:class:`Reference`).

The independent unit is the realization (docs/science.md section 6). Each
realization's median over its redshift-space slices (all lines of sight) is taken
per model; a shift is the mean over realizations of a variant's median minus its
parent's (paired: the same particles), and high minus low of a reference (paired
by realization when the two share seeds, otherwise the difference of the two
ensembles' means). Every error comes from the realizations: m >= 5, a bootstrap
over realizations with one seeded draw of resampled indices used for every
quantity at once (so that correlated quantities stay correlated); 2 <= m < 5,
s / sqrt(m) with Student-t intervals; m = 1, none and no verdict.

The verdict rule (docs/bias.md): the void-ratio shift at phi = 0.1, interpolated
piecewise linearly in b through (1, 0) and a kernel's variants (mean b, mean
shift) to the paper's b = 1.8 (extrapolated from the last two points when 1.8
lies outside them, and flagged), is turned into an Omega_m shift with the
high-minus-low slope, Delta Omega_m = shift(1.8) / [(mean high - low) /
(Omega_high - Omega_low)]. The claim holds if |Delta Omega_m| + 2 sigma < 0.1,
fails if |Delta Omega_m| - 2 sigma > 0.1, and is undetermined otherwise, or when
the slope is not 2 sigma away from zero.
"""

import math
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from ..stats.realizations import BOOTSTRAP_MIN_REALIZATIONS
from .bias_shifts import (
    DEFAULT_SLICING,
    N_RESAMPLES,
    PHIS,
    SEED,
    PairedShifts,
    Reference,
    Variant,
    finite_mean,
    paired_shifts,
    resampled_shift,
    shift_error,
    shift_p_values,
    slicing_key,
    two_sigma_factor,
    welch_error,
)
from .table_formats import write_table

__all__ = [
    "PHIS",
    "PairedShifts",
    "Reference",
    "Variant",
    "group_verdict",
    "paired_shifts",
    "sensitivity_rows",
    "shift_at_bias",
    "verdict_sentence",
    "verdicts",
    "write_bias_study",
]

#: Filling factor and b of the verdict: the paper's Table 1 phi and its tagged model's b.
VERDICT_PHI = 0.1
PAPER_BIAS = 1.8
#: The kernel of the per-slicing verdicts when several are present (the paper's CIC).
DEFAULT_KERNEL = "cic"
#: |Delta Omega_m| below which the paper's claim "holds" (at 2 sigma).
OMEGA_TOLERANCE = 0.1
SENSITIVITY_COLUMNS = (
    "comparison",
    "model",
    "reference_model",
    "paired",
    "kernel",
    "nu",
    "b_mean",
    "b_error",
    "smoothing_fraction",
    "thickness_cells",
    "statistic",
    "phi",
    "shift",
    "error",
    "error_method",
    "p_value",
    "p_floor",
    "p_t",
    "m",
    "m_reference",
)

VERDICT_COLUMNS = (
    "scope",
    "kernel",
    "smoothing_fraction",
    "thickness_cells",
    "models",
    "b_values",
    "high_model",
    "low_model",
    "paired",
    "shift_at_b",
    "shift_error",
    "extrapolated",
    "slope",
    "slope_error",
    "delta_omega_m",
    "delta_omega_m_error",
    "two_sigma_factor",
    "error_method",
    "m",
    "verdict",
    "note",
)


def _b_on(b_values, model, labels):
    """The measured b of ``model`` per realization on ``labels`` (NaN where not given)."""
    given = b_values.get(model, {})
    return np.array([float(given.get(r, math.nan)) for r in labels.tolist()])


def _b_summary(b, shifts):
    """(mean b, its realization-level error) over the realizations where b is given."""
    finite = b[np.isfinite(b)]
    if finite.size == 0:
        return math.nan, math.nan
    if finite.size == 1:
        return float(finite[0]), math.nan
    if finite.size >= BOOTSTRAP_MIN_REALIZATIONS:
        return float(finite.mean()), float(np.nanstd(finite_mean(b[shifts.draw], axis=1), ddof=1))
    return float(finite.mean()), float(np.std(finite, ddof=1) / math.sqrt(finite.size))


def sensitivity_rows(
    results,
    variants,
    b_values,
    references,
    space="redshift",
    n_resamples=N_RESAMPLES,
    seed=SEED,
    shifts=None,
):
    """Rows of ``tables/bias_sensitivity.csv``: one per comparison, statistic and phi.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    variants : sequence of Variant
    b_values : mapping
        Tagged model -> {realization: measured b = sigma8(tagged) / sigma8(all)}
        (dimensionless, per realization).
    references : sequence of Reference
    space : str
    n_resamples, seed : int
        The joint bootstrap draw (:func:`paired_shifts`).
    shifts : PairedShifts, optional
        Precomputed by :func:`paired_shifts` with the same arguments.

    Returns
    -------
    list of dict
        Columns :data:`SENSITIVITY_COLUMNS`: ``comparison`` (``biased_minus_unbiased``:
        a tagged ``model`` minus its unbiased parent, ``reference_model``;
        ``high_minus_low``), ``paired``, ``kernel``, ``nu`` (units of the tagging
        field's rms), ``b_mean`` and ``b_error`` (the mean measured b over realizations
        and its realization-level error, dimensionless), ``smoothing_fraction``
        (lambda / r0), ``thickness_cells``, ``statistic``, ``phi`` (filling factor;
        empty for delta_phi), ``shift`` (mean over realizations of the difference of
        realization medians, in the statistic's units: the ratios are dimensionless,
        delta_phi a difference of filling factors), ``error`` (one sigma, same units)
        and ``error_method`` (:func:`shift_error`), ``p_value``, ``p_floor``, ``p_t``
        (:func:`shift_p_values`), ``m`` and ``m_reference`` (realizations counted).
    """
    if shifts is None:
        shifts = paired_shifts(results, variants, references, space, n_resamples, seed)
    by_name = {v.name: v for v in variants}
    by_pair = {(r.high, r.low): r for r in references}
    described = {}
    for v in by_name.values():
        if v.parent is not None:
            b_mean, b_error = _b_summary(_b_on(b_values, v.name, shifts.labels), shifts)
            described[v.name] = (v.kernel, v.nu, b_mean, b_error, v.slicing)
    rows = []
    for s in shifts.shifts:
        if s.comparison == "biased_minus_unbiased":
            kernel, nu, b_mean, b_error, slicing = described[s.model]
        else:
            kernel, nu, b_mean, b_error = None, None, math.nan, math.nan
            slicing = by_pair[(s.model, s.reference_model)].slicing
        error = shift_error(s, shifts)
        rows.append(
            {
                "comparison": s.comparison,
                "model": s.model,
                "reference_model": s.reference_model,
                "paired": s.paired,
                "kernel": kernel,
                "nu": nu,
                "b_mean": b_mean,
                "b_error": b_error,
                "smoothing_fraction": slicing[0],
                "thickness_cells": slicing[1],
                "statistic": s.statistic,
                "phi": None if math.isnan(s.phi) else s.phi,
                **{k: error[k] for k in ("shift", "error", "error_method")},
                **shift_p_values(s),
                "m": error["m"],
                "m_reference": error["m_reference"],
            }
        )
    return rows


def shift_at_bias(b, shift, target=PAPER_BIAS):
    """The shift at b = ``target``, piecewise linear in b through (1, 0) and the points.

    Parameters
    ----------
    b, shift : array_like
        Mean measured b (dimensionless) and mean shift of each variant (units of the
        statistic); pairs with a NaN are left out.
    target : float
        The b to evaluate at (the paper's 1.8).

    Returns
    -------
    value : float
        The interpolated shift; beyond the points, the straight line through the two
        points nearest ``target`` (NaN with fewer than two points, or two at one b).
    extrapolated : bool
        True when ``target`` lies outside the points' range of b.
    """
    b = np.concatenate([[1.0], np.asarray(b, dtype=np.float64)])
    s = np.concatenate([[0.0], np.asarray(shift, dtype=np.float64)])
    keep = np.isfinite(b) & np.isfinite(s)
    b, s = b[keep], s[keep]
    order = np.argsort(b, kind="stable")
    b, s = b[order], s[order]
    if b.size < 2:
        return math.nan, False
    if b[0] <= target <= b[-1]:
        return float(np.interp(target, b, s)), False
    i, j = (-2, -1) if target > b[-1] else (0, 1)
    if b[j] == b[i]:
        return math.nan, True
    return float(s[j] + (s[j] - s[i]) / (b[j] - b[i]) * (target - b[j])), True


def _bootstrap_spread(points_b, points_d, reference, shifts, lever):
    """One-sigma errors of shift(1.8), the slope and Delta Omega_m over the joint draw."""
    resampled_b = finite_mean(points_b[:, shifts.draw], axis=2)
    resampled_d = finite_mean(points_d[:, shifts.draw], axis=2)
    at_b = np.array(
        [shift_at_bias(resampled_b[:, j], resampled_d[:, j])[0] for j in range(len(shifts.draw))]
    )
    slope = resampled_shift(reference, shifts) / lever
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = at_b / slope
    return tuple(float(np.nanstd(x, ddof=1)) for x in (at_b, slope, delta))


def _student_spread(points_b, points_d, reference, at_b, slope, lever):
    """One-sigma errors of shift(1.8), the slope and Delta Omega_m, and the degrees of
    freedom, from the per-realization values (2 <= m < 5) by first-order propagation.

    Per realization r present in every variant: S_r (its own b and shifts interpolated
    to 1.8) and c_r (high minus low paired, else the high median); Delta Omega_m =
    S / k is linearised, g_r = S_r / k - S c_r / (lever k^2), and its variance is
    var(g) / n, plus S^2 var(low) / (m_low lever^2 k^4) for an unpaired low ensemble
    (Welch-Satterthwaite degrees of freedom).
    """
    c = reference.per_realization() if reference.paired else reference.a
    common = np.all(np.isfinite(points_b), axis=0) & np.all(np.isfinite(points_d), axis=0)
    common &= np.isfinite(c)
    n = int(common.sum())
    if n < 2:
        return math.nan, math.nan, math.nan, math.nan, math.nan
    s_r = np.array(
        [shift_at_bias(points_b[:, r], points_d[:, r])[0] for r in np.flatnonzero(common)]
    )
    c_r = c[common]
    sigma_at_b = float(np.std(s_r, ddof=1) / math.sqrt(n))
    g = s_r / slope - at_b * c_r / (lever * slope**2)
    var_g = float(np.var(g, ddof=1) / n)
    if reference.paired:
        sigma_slope = float(np.std(c_r, ddof=1) / math.sqrt(n) / abs(lever))
        return sigma_at_b, sigma_slope, math.sqrt(var_g), n - 1, n - 1
    low = reference.b[np.isfinite(reference.b)]
    if low.size < 2:
        return sigma_at_b, math.nan, math.nan, math.nan, math.nan
    high = reference.a[np.isfinite(reference.a)]
    sigma_c, dof_slope = welch_error(high, low)
    var_low = float((at_b / (lever * slope**2)) ** 2 * np.var(low, ddof=1) / low.size)
    dof = (var_g + var_low) ** 2 / (var_g**2 / (n - 1) + var_low**2 / (low.size - 1))
    return sigma_at_b, sigma_c / abs(lever), math.sqrt(var_g + var_low), dof, dof_slope


def _rule(delta, delta_half, slope, slope_half, m):
    """The verdict and why (issue 13 part 4): see :func:`group_verdict`."""
    if m == 0:
        return "no verdict (no realization)", "no realization has the void ratio at phi = 0.1"
    if m == 1:
        return "no verdict (one realization)", "one realization: paper-style numbers, no error"
    if not all(math.isfinite(x) for x in (delta, delta_half, slope, slope_half)):
        return "undetermined", "no error could be computed"
    if abs(slope) - slope_half <= 0:
        return "undetermined", "the high-minus-low slope is not 2 sigma away from 0"
    if abs(delta) + delta_half < OMEGA_TOLERANCE:
        return "holds", f"|Delta Omega_m| + 2 sigma < {OMEGA_TOLERANCE}"
    if abs(delta) - delta_half > OMEGA_TOLERANCE:
        return "fails", f"|Delta Omega_m| - 2 sigma > {OMEGA_TOLERANCE}"
    return "undetermined", f"the 2 sigma interval of |Delta Omega_m| contains {OMEGA_TOLERANCE}"


def _points(group, shifts, b_values):
    """(V, L) measured b and void-ratio shifts at phi = 0.1 of the variants, per realization."""
    d = np.array(
        [
            shifts.find(
                "biased_minus_unbiased", v.name, v.parent, "void_ratio", VERDICT_PHI
            ).per_realization()
            for v in group
        ]
    )
    b = np.array([_b_on(b_values, v.name, shifts.labels) for v in group])
    b[~np.isfinite(d)] = math.nan
    for v, row, row_d in zip(group, b, d, strict=True):
        if np.isfinite(row_d).any() and not np.isfinite(row).any():
            raise BullseyeError(f"no measured b for the tagged model {v.name!r}")
    return b, d


def group_verdict(group, reference, shifts, b_values):
    """The verdict for one set of tagged variants against one reference.

    Parameters
    ----------
    group : sequence of Variant
        Tagged variants of one slicing setting (the points of the interpolation).
    reference : Reference
        High and low models of that slicing.
    shifts : PairedShifts
    b_values : mapping
        Tagged model -> {realization: measured b}.

    Returns
    -------
    dict
        ``b_values`` (the mean b of each variant, in order of b), ``shift_at_b`` (the
        void-ratio shift at phi = 0.1 at b = 1.8, dimensionless) and ``shift_error``,
        ``extrapolated``, ``slope`` ((mean high - low void ratio at phi = 0.1) /
        (Omega_high - Omega_low), per unit Omega_m) and ``slope_error``,
        ``delta_omega_m`` (shift_at_b / slope) and ``delta_omega_m_error`` (one sigma:
        the joint bootstrap for m >= 5, first-order propagation of the per-realization
        values for 2 <= m < 5), ``two_sigma_factor`` (:func:`two_sigma_factor`),
        ``error_method``, ``m`` (fewest realizations of any ingredient), ``verdict``
        (``holds``: |dOm| + 2 sigma < 0.1; ``fails``: |dOm| - 2 sigma > 0.1;
        ``undetermined``, also when the slope is within 2 sigma of 0; ``no verdict (one
        realization)`` at m = 1) and ``note`` (why).
    """
    b, d = _points(group, shifts, b_values)
    ref = shifts.find("high_minus_low", reference.high, reference.low, "void_ratio", VERDICT_PHI)
    lever = reference.omega_high - reference.omega_low
    mean_b, mean_d = finite_mean(b, axis=1), finite_mean(d, axis=1)
    at_b, extrapolated = shift_at_bias(mean_b, mean_d)
    slope = shift_error(ref, shifts)["shift"] / lever
    delta = at_b / slope if slope != 0 else math.nan
    m = min([int(np.count_nonzero(np.isfinite(row))) for row in d] + list(ref.counts()))
    errors = (math.nan,) * 3
    method, factor, slope_factor = "none", math.nan, math.nan
    if 2 <= m < BOOTSTRAP_MIN_REALIZATIONS:
        *errors, dof, dof_slope = _student_spread(b, d, ref, at_b, slope, lever)
        method = "student_t"
        factor, slope_factor = (two_sigma_factor(method, x) for x in (dof, dof_slope))
    elif m >= BOOTSTRAP_MIN_REALIZATIONS:
        errors, method, factor, slope_factor = (
            _bootstrap_spread(b, d, ref, shifts, lever),
            "bootstrap",
            2.0,
            2.0,
        )
    verdict, note = _rule(delta, factor * errors[2], slope, slope_factor * errors[1], m)
    return {
        "b_values": sorted(float(x) for x in mean_b),
        "shift_at_b": at_b,
        "shift_error": errors[0],
        "extrapolated": extrapolated,
        "slope": slope,
        "slope_error": errors[1],
        "delta_omega_m": delta,
        "delta_omega_m_error": errors[2],
        "two_sigma_factor": factor,
        "error_method": method,
        "m": m,
        "verdict": verdict,
        "note": note,
    }


def verdict_groups(variants, default_slicing=DEFAULT_SLICING):
    """The sets of tagged variants that get a verdict.

    Parameters
    ----------
    variants : sequence of Variant
        Those without a parent (unbiased) are left out.
    default_slicing : (float, int)
        (smoothing fraction, thickness in cells) of the per-kernel verdicts.

    Returns
    -------
    list of tuple
        ``(scope, kernel, slicing, variants)``: first one per kernel at the default
        slicing (``scope = "kernel"``), then one per slicing setting (``"slicing"``) over
        the (kernel, nu) present at every setting (or, when none is, whatever is present
        there), of one kernel (:data:`DEFAULT_KERNEL` when present), so that the
        settings are compared on the same variants.
    """
    tagged = [v for v in variants if v.parent is not None]
    default = slicing_key(*default_slicing)
    groups = []
    for kernel in dict.fromkeys(v.kernel for v in tagged if v.slicing == default):
        group = [v for v in tagged if v.slicing == default and v.kernel == kernel]
        groups.append(("kernel", str(kernel), default, group))
    slicings = list(dict.fromkeys(v.slicing for v in tagged))
    present = [{(v.kernel, v.nu) for v in tagged if v.slicing == s} for s in slicings]
    common = set.intersection(*present) if present else set()
    for slicing in slicings:
        group = [v for v in tagged if v.slicing == slicing and (v.kernel, v.nu) in common]
        # No variant common to every setting: whatever tagged variant is present there.
        group = group or [v for v in tagged if v.slicing == slicing]
        # One kernel per interpolation in b: the default kernel when it is there.
        kernels = list(dict.fromkeys(v.kernel for v in group))
        kernel = DEFAULT_KERNEL if DEFAULT_KERNEL in kernels else kernels[0]
        groups.append(("slicing", str(kernel), slicing, [v for v in group if v.kernel == kernel]))
    return groups


def verdicts(
    results,
    variants,
    b_values,
    references,
    default_slicing=DEFAULT_SLICING,
    space="redshift",
    n_resamples=N_RESAMPLES,
    seed=SEED,
    shifts=None,
):
    """The verdicts on the paper's claim: one per kernel (at the default slicing) and one
    per slicing setting (for the tagged variants present at every setting).

    Parameters are those of :func:`sensitivity_rows`, and ``default_slicing``, the
    (smoothing fraction, thickness in cells) of the per-kernel verdicts.

    Returns
    -------
    list of dict
        Columns :data:`VERDICT_COLUMNS`: ``scope`` (``kernel`` or ``slicing``),
        ``kernel``, ``smoothing_fraction``, ``thickness_cells``, ``models`` and
        ``b_values`` (the variants used and their mean b, ``;``-separated),
        ``high_model``, ``low_model``, ``paired``, and the numbers of
        :func:`group_verdict` (``shift_at_b`` is the shift at b = 1.8). A slicing without
        a reference has the verdict ``no verdict (no high and low models at this slicing)``.
    """
    if shifts is None:
        shifts = paired_shifts(results, variants, references, space, n_resamples, seed)
    references = {r.slicing: r for r in references}
    rows = []
    for scope, kernel, slicing, group in verdict_groups(variants, default_slicing):
        row = {
            "scope": scope,
            "kernel": kernel,
            "smoothing_fraction": slicing[0],
            "thickness_cells": slicing[1],
            "models": ";".join(v.name for v in group),
        }
        reference = references.get(slicing)
        if reference is None:
            rows.append(_no_reference(row))
            continue
        numbers = group_verdict(group, reference, shifts, b_values)
        numbers["b_values"] = ";".join(f"{b:.4g}" for b in numbers["b_values"])
        rows.append(
            {
                **row,
                "high_model": reference.high,
                "low_model": reference.low,
                "paired": reference.paired,
                **numbers,
            }
        )
    return rows


def _no_reference(row):
    out = {c: None for c in VERDICT_COLUMNS} | row
    out["verdict"] = "no verdict (no high and low models at this slicing)"
    out["note"] = "the Omega_m slope needs a high and a low model at the same slicing"
    return out


def _number(value, error):
    if not math.isfinite(error):
        return f"{value:.3g}"
    return f"{value:.3g} +- {error:.2g}"


def verdict_sentence(v):
    """The verdict of one row of :func:`verdicts` in plain words, with its numbers.

    For the report and docs/bias.md: the kernel and slicing, the void-ratio shift at
    phi = 0.1 at b = 1.8 (and whether it was extrapolated), the high-minus-low slope,
    Delta Omega_m with its error and 2 sigma half-width, and the verdict with its reason.
    """
    thickness = v["thickness_cells"]
    where = (
        f"{v['kernel']} tagging, smoothing fraction {v['smoothing_fraction']:g}, "
        f"slices {thickness} cell{'s' if thickness != 1 else ''} thick"
    )
    if v.get("high_model") is None:
        return f"{where}: {v['verdict']}."
    extrapolated = " (extrapolated beyond the measured b)" if v["extrapolated"] else ""
    numbers = (
        f"bias moves the median void ratio at phi = 0.1 by "
        f"{_number(v['shift_at_b'], v['shift_error'])} between b = 1 and b = {PAPER_BIAS}"
        f"{extrapolated}, from b = {v['b_values'].replace(';', ', ')}; the high-minus-low "
        f"slope is {_number(v['slope'], v['slope_error'])} per unit Omega_m, so Delta Omega_m "
        f"= {_number(v['delta_omega_m'], v['delta_omega_m_error'])}"
    )
    if v["verdict"].startswith("no verdict"):
        return f"{where}: {v['verdict']}; the paper-style numbers alone: {numbers}."
    half = v["two_sigma_factor"] * v["delta_omega_m_error"]
    method = {"bootstrap": "bootstrap over", "student_t": "Student t over"}[v["error_method"]]
    spread = f"; 2 sigma = {half:.2g}" if math.isfinite(half) else ""
    words = {
        "holds": f"holds: |Delta Omega_m| < {OMEGA_TOLERANCE} at 2 sigma",
        "fails": f"fails: |Delta Omega_m| > {OMEGA_TOLERANCE} at 2 sigma",
    }.get(v["verdict"], f"is undetermined: {v['note']}")
    return (
        f"{where}: {numbers} ({method} {v['m']} realizations{spread}). "
        f"The paper's claim that bias hardly moves the void ratio {words}."
    )


def write_bias_study(
    run_dir,
    results,
    variants,
    b_values,
    references,
    default_slicing=DEFAULT_SLICING,
    n_resamples=N_RESAMPLES,
    seed=SEED,
):
    """Write the bias-sensitivity tables and figure of a run.

    ``tables/bias_sensitivity.{csv,md,tex}`` (:func:`sensitivity_rows`),
    ``tables/bias_verdicts.{csv,md,tex}`` (:func:`verdicts`) and
    ``figures/bias_sensitivity.{png,pdf}`` (:mod:`bullseye.study.bias_figures`),
    each atomically. Parameters are those of :func:`verdicts`.

    Returns
    -------
    dict
        ``tables`` and ``figures`` (the paths written), ``rows`` and ``verdicts`` (the
        tables' rows), ``sentences`` (:func:`verdict_sentence` of each verdict).
    """
    from .bias_figures import write_bias_figure

    run_dir = Path(run_dir)
    (run_dir / "tables").mkdir(parents=True, exist_ok=True)
    shifts = paired_shifts(results, variants, references, "redshift", n_resamples, seed)
    rows = sensitivity_rows(results, variants, b_values, references, shifts=shifts)
    found = verdicts(results, variants, b_values, references, default_slicing, shifts=shifts)
    tables = write_table(
        run_dir / "tables",
        "bias_sensitivity",
        SENSITIVITY_COLUMNS,
        rows,
        "Bias sensitivity (redshift space): mean over realizations of the difference of "
        "realization medians, biased minus unbiased and high minus low, with "
        "realization-level errors and P",
    )
    tables += write_table(
        run_dir / "tables",
        "bias_verdicts",
        VERDICT_COLUMNS,
        found,
        f"Does bias move the void ratio at phi = {VERDICT_PHI} by less than "
        f"Delta Omega_m = {OMEGA_TOLERANCE} at b = {PAPER_BIAS}? (docs/bias.md)",
    )
    figures = write_bias_figure(run_dir / "figures", results, variants, references, default_slicing)
    return {
        "tables": tables,
        "figures": figures,
        "rows": rows,
        "verdicts": found,
        "sentences": [verdict_sentence(v) for v in found],
    }
