"""The tracer-density and galaxy-bias studies of issue 25 (docs/tracers.md), on a run's outputs.

Two questions, asked of one run directory (``examples/density_study.toml``):

- **How far down in n_g does the statistic carry information?** For each tracer density,
  a high and a low Omega_m model of the same tracers (:class:`DensityPair`): the
  realization medians of the void and structure ratios (docs/science.md sec. 6), their
  scatter over realizations, and the high-minus-low lever arm. The rule: a density
  carries information while the lever arm exceeds twice the scatter of one box's median
  (``one_box_sigma``), i.e. while one box tells Omega_m = 1 from 0.34 at 2 sigma.
- **Does the occupation model move the answer?** HOD variants of the high model against
  its fiducial galaxies at the same n_g (paired: the same halos), over the fiducial's
  high-minus-low lever arm: a shift of Omega_m, with the verdict rule of docs/bias.md
  (holds if |Delta Omega_m| + 2 sigma < 0.1, fails if |Delta Omega_m| - 2 sigma > 0.1,
  undetermined otherwise). The same for the linear Kaiser f = beta b_cross of the
  multipoles stage (beta from P2/P0 at k <= 0.1 h/Mpc, Kaiser 1987; b_cross = P_tm / P_mm),
  the P0 + P2 comparator.

Errors are realization-level, as in :mod:`bullseye.study.bias_shifts`: m >= 5, the
bootstrap over realizations with one joint draw; 2 <= m < 5, first-order propagation of
the per-realization values with Student-t "2 sigma" factors; m = 1, none.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..stats.realizations import BOOTSTRAP_MIN_REALIZATIONS
from .bias_shifts import (
    N_RESAMPLES,
    SEED,
    Reference,
    Variant,
    finite_mean,
    model_medians,
    paired_shifts,
    two_sigma_factor,
)
from .bias_study import _rule

#: The statistics of the density table: the two path ratios (dimensionless).
RATIOS = ("void_ratio", "structure_ratio")
#: Upper end of the P2/P0 shells of the Kaiser beta, h/Mpc (that of inference/kaiser.py).
BETA_K_MAX = 0.1
#: The numbers of an :func:`omega_shift` row (NaN when there is no realization).
_OMEGA_KEYS = (
    "shift",
    "shift_error",
    "slope",
    "slope_error",
    "delta_omega_m",
    "delta_omega_m_error",
    "two_sigma_factor",
)
#: A density carries information while |lever arm| > this many one-box sigmas.
INFORMATION_SIGMAS = 2.0

DENSITY_COLUMNS = (
    "label",
    "high_model",
    "low_model",
    "statistic",
    "phi",
    "high_median",
    "low_median",
    "high_scatter",
    "low_scatter",
    "one_box_sigma",
    "lever_arm",
    "lever_arm_error",
    "lever_over_error",
    "lever_over_one_box",
    "omega_m_one_box",
    "carries_information",
    "m",
)

SHIFT_COLUMNS = (
    "variant",
    "fiducial",
    "high_model",
    "low_model",
    "statistic",
    "phi",
    "shift",
    "shift_error",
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


@dataclass(frozen=True)
class DensityPair:
    """A high and a low Omega_m model of the same tracers at one density.

    Attributes
    ----------
    label : str
        What the tracers are (e.g. ``particles n_g = 1e-3``).
    high, low : str
        Model labels in the per-slice table (same seed group: paired by realization).
    omega_high, omega_low : float
        Their Omega_m today (dimensionless).
    """

    label: str
    high: str
    low: str
    omega_high: float
    omega_low: float


def _on_axis(medians, labels):
    return np.array([medians.get(r, math.nan) for r in labels])


def density_rows(results, pairs, space="redshift"):
    """Rows of the density table: one per pair, ratio and filling factor.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table (:func:`bullseye.study.collect.slice_results`).
    pairs : sequence of DensityPair
    space : str

    Returns
    -------
    list of dict
        Columns :data:`DENSITY_COLUMNS`: the mean over realizations of each model's median
        (``high_median``, ``low_median``, dimensionless) and its scatter over realizations
        (``high_scatter``, ``low_scatter``: standard deviation, ddof = 1, of one box's
        median); ``one_box_sigma`` = sqrt((high_scatter^2 + low_scatter^2) / 2);
        ``lever_arm`` = mean over realizations of high minus low (paired) and its error
        (standard deviation of the differences / sqrt(m)); ``lever_over_error``,
        ``lever_over_one_box``; ``omega_m_one_box`` = one_box_sigma / |lever_arm| x
        (Omega_high - Omega_low), the Omega_m resolution of one box; ``carries_information``
        (|lever_arm| > :data:`INFORMATION_SIGMAS` one_box_sigma); ``m`` (realizations with
        both).
    """
    rows = []
    for pair in pairs:
        high, low = (
            model_medians(results, pair.high, space),
            model_medians(results, pair.low, space),
        )
        for key in high:
            statistic, phi = key
            if statistic not in RATIOS:
                continue
            labels = sorted(set(high[key]) & set(low[key]))
            a, b = _on_axis(high[key], labels), _on_axis(low[key], labels)
            rows.append(_density_row(pair, statistic, phi, a, b))
    return rows


def _density_row(pair, statistic, phi, a, b):
    """One row of :func:`density_rows` from the paired realization medians a (high), b (low)."""
    m = a.size
    scatter = [float(np.std(x, ddof=1)) if m >= 2 else math.nan for x in (a, b)]
    one_box = math.sqrt((scatter[0] ** 2 + scatter[1] ** 2) / 2)
    d = a - b
    lever = float(d.mean()) if m else math.nan
    error = float(np.std(d, ddof=1) / math.sqrt(m)) if m >= 2 else math.nan
    with np.errstate(divide="ignore", invalid="ignore"):
        over_error = lever / error if error else math.nan
        over_one = lever / one_box if one_box else math.nan
        omega_one = one_box / abs(lever) * (pair.omega_high - pair.omega_low) if lever else math.nan
    return {
        "label": pair.label,
        "high_model": pair.high,
        "low_model": pair.low,
        "statistic": statistic,
        "phi": phi,
        "high_median": float(a.mean()) if m else math.nan,
        "low_median": float(b.mean()) if m else math.nan,
        "high_scatter": scatter[0],
        "low_scatter": scatter[1],
        "one_box_sigma": one_box,
        "lever_arm": lever,
        "lever_arm_error": error,
        "lever_over_error": over_error,
        "lever_over_one_box": over_one,
        "omega_m_one_box": omega_one,
        "carries_information": bool(abs(over_one) > INFORMATION_SIGMAS),
        "m": m,
    }


def omega_shift(shift, lever, omega_lever, draw=None):
    """Delta Omega_m = mean(shift) / slope, slope = mean(lever) / omega_lever, with errors.

    Parameters
    ----------
    shift, lever : (m,) array
        Per realization (one axis, NaN where missing): a variant minus its fiducial, and
        the fiducial's high minus low, in the statistic's units.
    omega_lever : float
        Omega_high - Omega_low.
    draw : (n_resamples, m) int array, optional
        The joint bootstrap draw of realization indices (used for m >= 5).

    Returns
    -------
    dict
        ``shift``, ``shift_error``, ``slope`` (per unit Omega_m), ``slope_error``,
        ``delta_omega_m``, ``delta_omega_m_error`` (one sigma: the bootstrap's standard
        deviation for m >= 5 with a draw; else first-order propagation, g_r = s_r / k -
        S c_r / (omega_lever k^2), sigma = std(g) / sqrt(m)), ``two_sigma_factor`` (2 for
        the bootstrap, the Student-t quantile with m - 1 degrees of freedom otherwise),
        ``error_method``, ``m`` (realizations with both values).
    """
    shift, lever = np.asarray(shift, dtype=np.float64), np.asarray(lever, dtype=np.float64)
    keep = np.isfinite(shift) & np.isfinite(lever)
    s, c, m = shift[keep], lever[keep], int(keep.sum())
    if m == 0:
        return {**dict.fromkeys(_OMEGA_KEYS, math.nan), "error_method": "none", "m": 0}
    mean_s, slope = float(s.mean()), float(c.mean()) / omega_lever
    delta = mean_s / slope if slope else math.nan
    errors, method, factor = (math.nan,) * 3, "none", math.nan
    if m >= BOOTSTRAP_MIN_REALIZATIONS and draw is not None:
        # every resample recomputes both means, so the ratio keeps their correlation
        rs = finite_mean(np.where(keep, shift, np.nan)[draw], axis=1)
        rc = finite_mean(np.where(keep, lever, np.nan)[draw], axis=1) / omega_lever
        with np.errstate(divide="ignore", invalid="ignore"):
            errors = tuple(float(np.nanstd(x, ddof=1)) for x in (rs, rc, rs / rc))
        method, factor = "bootstrap", 2.0
    elif m >= 2:
        g = s / slope - mean_s * c / (omega_lever * slope**2)
        errors = tuple(float(np.std(x, ddof=1) / math.sqrt(m)) for x in (s, c / omega_lever, g))
        method, factor = "student_t", two_sigma_factor("student_t", m - 1)
    return {
        "shift": mean_s,
        "shift_error": errors[0],
        "slope": slope,
        "slope_error": errors[1],
        "delta_omega_m": delta,
        "delta_omega_m_error": errors[2],
        "two_sigma_factor": factor,
        "error_method": method,
        "m": m,
    }


def omega_verdict(row):
    """(verdict, why) of an :func:`omega_shift` row by the rule of docs/bias.md."""
    factor = row["two_sigma_factor"]
    return _rule(
        row["delta_omega_m"],
        factor * row["delta_omega_m_error"],
        row["slope"],
        factor * row["slope_error"],
        row["m"],
    )


def galaxy_shift_rows(results, variants, references, space="redshift", seed=SEED):
    """Rows of the galaxy-bias table: each HOD variant against its fiducial, per statistic.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    variants : sequence of Variant
        ``name`` the variant, ``parent`` its fiducial galaxies (the same halos and n_g).
    references : mapping
        fiducial model -> :class:`~bullseye.study.bias_shifts.Reference` (its high and
        low models; paired).
    space : str
    seed : int
        Of the joint bootstrap draw.

    Returns
    -------
    list of dict
        Columns :data:`SHIFT_COLUMNS` (:func:`omega_shift` and :func:`omega_verdict`), for
        the void and structure ratios at each filling factor of the study and delta_phi.
    """
    refs = list({(r.high, r.low): r for r in references.values()}.values())
    shifts = paired_shifts(results, variants, refs, space, N_RESAMPLES, seed)
    rows = []
    for v in variants:
        ref = references[v.parent]
        for s in shifts.shifts:
            if s.comparison != "biased_minus_unbiased" or s.model != v.name:
                continue
            hl = shifts.find("high_minus_low", ref.high, ref.low, s.statistic, s.phi)
            row = omega_shift(
                s.per_realization(),
                hl.per_realization(),
                ref.omega_high - ref.omega_low,
                shifts.draw,
            )
            verdict, note = omega_verdict(row)
            phi = None if math.isnan(s.phi) else s.phi
            rows.append(
                {"variant": v.name, "fiducial": v.parent, "high_model": ref.high,
                 "low_model": ref.low, "statistic": s.statistic, "phi": phi,
                 **row, "verdict": verdict, "note": note}
            )  # fmt: skip
    return rows


def kaiser_f(poles, b_cross, k_max=BETA_K_MAX):
    """(beta, f = beta b_cross) of one box: beta from the lines of sight's mean P2/P0.

    Parameters
    ----------
    poles : mapping
        axis -> :class:`~bullseye.fields.multipoles.Multipoles` (the multipoles stage's
        file, :func:`bullseye.fields.box_multipoles.read_box_multipoles`).
    b_cross : float
        The tracers' b = P_tm / P_mm (dimensionless).
    k_max : float
        Last shell centre of the P2/P0, h/Mpc.

    Returns
    -------
    (float, float)
        beta (the inversion of Kaiser's (1987) P2/P0 = (4/3 beta + 4/7 beta^2) /
        (1 + 2/3 beta + 1/5 beta^2) of the mode-weighted P2/P0 of the shells up to
        ``k_max``, averaged over the lines of sight, as :mod:`bullseye.inference.kaiser`)
        and f = beta b_cross, the growth rate with b taken from the cross power.
    """
    from ..fields.multipoles import beta_from_ratio

    ratios = []
    for p in poles.values():
        upto = p.k <= k_max * (1 + 1e-12)
        n = p.n_modes[upto].astype(np.float64)
        ratios.append(np.sum(n * p.p2[upto]) / np.sum(n * p.p0[upto]))
    beta = float(beta_from_ratio(float(np.mean(ratios))))
    return beta, beta * float(b_cross)


def per_realization_shift(values, model, reference, labels):
    """(m,) arrays on ``labels`` of values[model] - values[reference] (NaN where missing).

    ``values``: model -> {realization: value}.
    """
    a = np.array([values.get(model, {}).get(r, math.nan) for r in labels])
    b = np.array([values.get(reference, {}).get(r, math.nan) for r in labels])
    return a - b


def kaiser_shift_rows(f_values, variants, references, seed=SEED, quantity="f"):
    """Rows of the Kaiser f table: each HOD variant's f minus its fiducial's, in Omega_m.

    Parameters
    ----------
    f_values : mapping
        model -> {realization: f (or beta)} (:func:`kaiser_f`).
    variants : sequence of Variant
    references : mapping
        fiducial model -> Reference.
    seed : int
        Of the bootstrap draw (n_resamples :data:`~bullseye.study.bias_shifts.N_RESAMPLES`).
    quantity : str
        The ``statistic`` of the rows (``f`` or ``beta``).

    Returns
    -------
    list of dict
        Columns :data:`SHIFT_COLUMNS`, ``phi`` empty.
    """
    labels = sorted({r for per in f_values.values() for r in per})
    draw = np.random.default_rng(seed).integers(0, max(len(labels), 1), (N_RESAMPLES, len(labels)))
    rows = []
    for v in variants:
        ref = references[v.parent]
        shift = per_realization_shift(f_values, v.name, v.parent, labels)
        lever = per_realization_shift(f_values, ref.high, ref.low, labels)
        row = omega_shift(shift, lever, ref.omega_high - ref.omega_low, draw)
        verdict, note = omega_verdict(row)
        rows.append(
            {"variant": v.name, "fiducial": v.parent, "high_model": ref.high,
             "low_model": ref.low, "statistic": quantity, "phi": None,
             **row, "verdict": verdict, "note": note}
        )  # fmt: skip
    return rows


__all__ = [
    "DENSITY_COLUMNS",
    "SHIFT_COLUMNS",
    "DensityPair",
    "Reference",
    "Variant",
    "density_rows",
    "galaxy_shift_rows",
    "kaiser_f",
    "kaiser_shift_rows",
    "omega_shift",
    "omega_verdict",
]
