"""Per-realization shifts of the bias-sensitivity study, and their realization-level
errors and P (docs/bias.md; docs/science.md section 6).

A study's models are described by :class:`Variant` (a tagged subset and its
unbiased parent) and :class:`Reference` (a high and a low Omega_m model at one
slicing setting). Each realization's median over its redshift-space slices (all
lines of sight) is taken per model (:func:`bullseye.stats.realizations.realization_medians`);
a shift is the mean over realizations of a variant's median minus its parent's
(paired: the same particles), or of high minus low (paired when the two share
seeds, else the difference of the two ensembles' means). Errors: m >= 5, the
bootstrap over realizations with one seeded draw of resampled indices shared by
every quantity (correlated quantities stay correlated); 2 <= m < 5, s / sqrt(m)
(Welch's standard error unpaired) with Student-t intervals; m = 1, none.
"""

import math
from dataclasses import dataclass

import numpy as np
import scipy.stats

from .._errors import BullseyeError
from ..stats.realizations import (
    BOOTSTRAP_MIN_REALIZATIONS,
    rank_test_realizations,
    realization_medians,
    sign_flip_test,
)
from .samples import one_per_slice, select

#: Filling factors of the study's shifts (dimensionless; issue 13 part 4).
PHIS = (0.05, 0.1, 0.15, 0.2)
#: The statistics shifted: the two path ratios at each of :data:`PHIS`, and delta_phi.
RATIOS = ("void_ratio", "structure_ratio")
#: Filling factor and b of the verdict: the paper's Table 1 phi and its tagged model's b.
#: The paper's slicing: Gaussian lambda = r0 / 2, one-cell slices.
DEFAULT_SLICING = (0.5, 1)
#: Bootstrap resamples and seed of the joint draw.
N_RESAMPLES = 2000
SEED = 0
#: The one-sided normal probability of 2 sigma (0.97725): Student-t "2 sigma" intervals
#: use its quantile with the realizations' degrees of freedom (4.53 for m = 3).
_TWO_SIGMA = float(scipy.stats.norm.cdf(2.0))


@dataclass(frozen=True)
class Variant:
    """One model of the study as the analysis sees it.

    Attributes
    ----------
    name : str
        The model's label in the per-slice table.
    parent : str or None
        The unbiased model of the same particles and slicing (None for an unbiased model).
    kernel : str or None
        Tagging kernel (``cic``, ``painted``, ``gaussian``, ``grid``); None when unbiased.
    nu : float or None
        Tagging threshold in units of the tagging field's rms; None when unbiased.
    smoothing_fraction : float
        lambda / r0 of the slices' Gaussian smoothing (dimensionless).
    thickness : int
        Slice thickness, cells.
    """

    name: str
    parent: str | None = None
    kernel: str | None = None
    nu: float | None = None
    smoothing_fraction: float = DEFAULT_SLICING[0]
    thickness: int = DEFAULT_SLICING[1]

    @property
    def slicing(self):
        """(smoothing fraction, thickness in cells)."""
        return slicing_key(self.smoothing_fraction, self.thickness)


@dataclass(frozen=True)
class Reference:
    """The high and the low Omega_m model of one slicing setting: the Omega_m lever arm.

    Attributes
    ----------
    high, low : str
        Model labels in the per-slice table.
    omega_high, omega_low : float
        Their Omega_m today (dimensionless).
    smoothing_fraction : float
        lambda / r0 (dimensionless).
    thickness : int
        Slice thickness, cells.
    paired : bool
        True when the two share initial phases (one seed group): high minus low is
        then paired by realization.
    """

    high: str
    low: str
    omega_high: float
    omega_low: float
    smoothing_fraction: float = DEFAULT_SLICING[0]
    thickness: int = DEFAULT_SLICING[1]
    paired: bool = True

    @property
    def slicing(self):
        """(smoothing fraction, thickness in cells)."""
        return slicing_key(self.smoothing_fraction, self.thickness)


@dataclass(frozen=True, eq=False)
class Shift:
    """Per-realization medians of one statistic for a model and the model it is compared with.

    ``a`` (the model) lies on the study's realization axis; ``b`` (its parent, or the
    low model) on the same axis when ``paired``, else on the low ensemble's axis;
    NaN where a realization has no value. Units those of the statistic.
    """

    comparison: str
    model: str
    reference_model: str
    statistic: str
    phi: float
    a: np.ndarray
    b: np.ndarray
    paired: bool

    def per_realization(self):
        """a - b per realization (paired only; NaN where either is missing)."""
        return self.a - self.b

    def counts(self):
        """(m, m_reference): realizations with a value (paired: with both)."""
        if self.paired:
            m = int(np.count_nonzero(np.isfinite(self.per_realization())))
            return m, m
        return int(np.count_nonzero(np.isfinite(self.a))), int(
            np.count_nonzero(np.isfinite(self.b))
        )


@dataclass(frozen=True, eq=False)
class PairedShifts:
    """All shifts of a study on shared realization axes, and the joint bootstrap draw.

    ``labels``: the realizations of the variants, their parents and the high models;
    ``low_labels``: those of the low models of unpaired references (empty if none).
    ``draw`` and ``low_draw`` are (n_resamples, len(labels)) and (n_resamples,
    len(low_labels)) indices: ``rng = numpy.random.default_rng(seed)``, then
    ``rng.integers(0, len(labels), (n_resamples, len(labels)))`` and, only when there
    is an unpaired reference, ``rng.integers(0, len(low_labels), ...)`` likewise.
    """

    labels: np.ndarray
    low_labels: np.ndarray
    shifts: tuple
    draw: np.ndarray
    low_draw: np.ndarray

    def find(self, comparison, model, reference_model, statistic, phi):
        """The shift of ``model`` against ``reference_model`` for one statistic and phi
        (NaN for delta_phi)."""
        key = (comparison, model, reference_model, statistic)
        for s in self.shifts:
            if (s.comparison, s.model, s.reference_model, s.statistic) == key and _same_phi(
                s.phi, phi
            ):
                return s
        raise BullseyeError(
            f"no {comparison} shift of {model} against {reference_model} for {statistic}"
            f" at phi = {phi} (is that filling factor in the run?)"
        )


def slicing_key(smoothing_fraction, thickness):
    """(lambda / r0 rounded to 1e-9, thickness in cells): a slicing setting as a dict key."""
    return (round(float(smoothing_fraction), 9), int(thickness))


def _same_phi(a, b):
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) < 1e-9


def finite_mean(x, axis=None):
    """Mean of the finite entries (NaN where there are none), without a warning."""
    x = np.asarray(x, dtype=np.float64)
    finite = np.isfinite(x)
    count = finite.sum(axis=axis)
    total = np.where(finite, x, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _quantities(results):
    """(statistic, phi) of the shifts: the ratios at the :data:`PHIS` in the table, delta_phi."""
    table_phis = np.unique(results["filling_factor"].astype(np.float64))
    phis = [p for p in PHIS if np.any(np.abs(table_phis - p) < 1e-9)]
    return [(s, p) for s in RATIOS for p in phis] + [("delta_phi", math.nan)]


def model_medians(results, model, space="redshift"):
    """Each realization's median of every study quantity for one model.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    model : str
    space : str
        The slices' space (the study is in redshift space).

    Returns
    -------
    dict
        (statistic, phi) -> {realization: median over its slices (all axes)}, in the
        units of the statistic (ratios dimensionless); realizations without a value left out.
    """
    rows = select(results, model=model, space=space)
    if not rows.any():
        raise BullseyeError(f"model {model!r} has no {space}-space slices in the results")
    out = {}
    for statistic, phi in _quantities(results):
        if math.isnan(phi):
            mask = one_per_slice(results, rows)
        else:
            mask = rows & select(results, filling_factor=phi)
        values = results[statistic][mask].astype(np.float64)
        if not np.isfinite(values).any():
            out[(statistic, phi)] = {}
            continue
        labels, medians = realization_medians(values, results["realization"][mask])
        out[(statistic, phi)] = dict(zip(labels.tolist(), medians.tolist(), strict=True))
    return out


def _on(axis, medians):
    return np.array([medians.get(r, math.nan) for r in axis.tolist()])


def paired_shifts(
    results, variants, references, space="redshift", n_resamples=N_RESAMPLES, seed=SEED
):
    """Per-realization medians of every variant against its parent and of high against low.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    variants : sequence of Variant
        Tagged variants (those with a ``parent``) give ``biased_minus_unbiased``
        shifts; unbiased ones are left out here.
    references : sequence of Reference
        Each gives ``high_minus_low`` shifts.
    space : str
    n_resamples, seed : int
        The joint bootstrap draw (:class:`PairedShifts`).

    Returns
    -------
    PairedShifts
        Shifts in order: each tagged variant's, then each reference's; per model the
        void ratio at each phi of :data:`PHIS` present, the structure ratio likewise,
        then delta_phi.
    """
    tagged = [v for v in variants if v.parent is not None]
    unpaired_low = {r.low for r in references if not r.paired}
    names = {v.name for v in tagged} | {v.parent for v in tagged}
    names |= {r.high for r in references} | {r.low for r in references if r.paired}
    medians = {name: model_medians(results, name, space) for name in names | unpaired_low}

    def axis(models):
        found = {r for n in models for per_r in medians[n].values() for r in per_r}
        return np.array(sorted(found), dtype=np.int64)

    labels, low_labels = axis(names), axis(unpaired_low)
    pairs = [("biased_minus_unbiased", v.name, v.parent, True) for v in tagged]
    pairs += [("high_minus_low", r.high, r.low, r.paired) for r in references]
    shifts = []
    for comparison, a, b, paired in pairs:
        for key in _quantities(results):
            shifts.append(
                Shift(
                    comparison,
                    a,
                    b,
                    key[0],
                    key[1],
                    _on(labels, medians[a][key]),
                    _on(labels if paired else low_labels, medians[b][key]),
                    paired,
                )
            )
    rng = np.random.default_rng(seed)
    draw = rng.integers(0, max(labels.size, 1), (int(n_resamples), labels.size))
    low_draw = np.empty((int(n_resamples), 0), dtype=np.int64)
    if low_labels.size:
        low_draw = rng.integers(0, low_labels.size, (int(n_resamples), low_labels.size))
    return PairedShifts(labels, low_labels, tuple(shifts), draw, low_draw)


def resampled_shift(shift, shifts):
    """The mean shift over each bootstrap resample of the joint draw."""
    if shift.paired:
        return finite_mean(shift.per_realization()[shifts.draw], axis=1)
    high = finite_mean(shift.a[shifts.draw], axis=1)
    return high - finite_mean(shift.b[shifts.low_draw], axis=1)


def welch_error(a, b):
    """(standard error of mean(a) - mean(b), Welch-Satterthwaite degrees of freedom)."""
    va, vb = np.var(a, ddof=1) / a.size, np.var(b, ddof=1) / b.size
    with np.errstate(invalid="ignore", divide="ignore"):
        dof = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    return float(math.sqrt(va + vb)), float(dof)


def shift_error(shift, shifts):
    """The mean shift and its realization-level error.

    Returns
    -------
    dict
        ``shift`` (mean over realizations of a - b, paired, or mean(a) - mean(b)),
        ``error`` (one sigma, units of the statistic), ``error_method``
        (``bootstrap`` for m >= 5: the standard deviation of the mean shift over the
        joint draw; ``student_t`` for 2 <= m < 5: s / sqrt(m) of the paired differences,
        or Welch's standard error unpaired; ``none`` for m <= 1), ``dof`` (degrees of
        freedom of the Student-t interval; inf for the bootstrap), ``m``, ``m_reference``.
    """
    m, m_ref = shift.counts()
    if shift.paired:
        d = shift.per_realization()
        d = d[np.isfinite(d)]
        value = float(d.mean()) if d.size else math.nan
    else:
        a, b = shift.a[np.isfinite(shift.a)], shift.b[np.isfinite(shift.b)]
        value = float(a.mean() - b.mean()) if a.size and b.size else math.nan
    row = {"shift": value, "m": m, "m_reference": m_ref}
    if min(m, m_ref) <= 1:
        return {**row, "error": math.nan, "error_method": "none", "dof": math.nan}
    if min(m, m_ref) >= BOOTSTRAP_MIN_REALIZATIONS:
        error = float(np.nanstd(resampled_shift(shift, shifts), ddof=1))
        return {**row, "error": error, "error_method": "bootstrap", "dof": math.inf}
    if shift.paired:
        error, dof = float(np.std(d, ddof=1) / math.sqrt(m)), m - 1
    else:
        error, dof = welch_error(a, b)
    return {**row, "error": error, "error_method": "student_t", "dof": dof}


def two_sigma_factor(method, dof):
    """The multiple of one sigma that a "2 sigma" interval spans.

    2 for the bootstrap; for Student t the quantile of the t distribution with
    ``dof`` degrees of freedom at the normal 2 sigma probability (0.97725): 4.53
    for 3 paired realizations (2 dof), 3.31 for 4. NaN when there is no error.
    """
    if method == "bootstrap":
        return 2.0
    if method == "student_t" and dof > 0:
        return float(scipy.stats.t.ppf(_TWO_SIGMA, dof))
    return math.nan


def shift_p_values(shift):
    """The realization-level one-sided P that the model's medians exceed the reference's.

    Paired: the exact sign-flip test of the per-realization differences (floor
    2^-m) with the paired t-test; unpaired: the exact rank test of the realization
    medians (floor 1 / C(m_a + m_b, m_a)) with Welch's t-test. Small P: the model is
    greater; P near 1: smaller (the paper's convention, its Table 3 P = 0.9995).
    Returns ``p_value``, ``p_floor``, ``p_t``; NaN where there is no test (no
    realization, or more than exact enumeration allows).
    """
    if shift.paired:
        d = shift.per_realization()
        d = d[np.isfinite(d)]
        if d.size == 0:
            return {"p_value": math.nan, "p_floor": math.nan, "p_t": math.nan}
        try:
            test = sign_flip_test(d)
        except BullseyeError:  # too many sign patterns for the exact test
            return {"p_value": math.nan, "p_floor": 2.0**-d.size, "p_t": math.nan}
        return {"p_value": test["p_value"], "p_floor": test["p_floor"], "p_t": test["p_t"]}
    a, b = shift.a[np.isfinite(shift.a)], shift.b[np.isfinite(shift.b)]
    if a.size == 0 or b.size == 0:
        return {"p_value": math.nan, "p_floor": math.nan, "p_t": math.nan}
    p_t = math.nan
    if a.size >= 2 and b.size >= 2 and (np.ptp(a) > 0 or np.ptp(b) > 0):
        p_t = float(scipy.stats.ttest_ind(a, b, equal_var=False, alternative="greater").pvalue)
    try:
        test = rank_test_realizations(a, b)
    except BullseyeError:  # too many splits for the exact test
        return {
            "p_value": math.nan,
            "p_floor": 1.0 / math.comb(a.size + b.size, a.size),
            "p_t": p_t,
        }
    return {"p_value": test["p_value"], "p_floor": test["p_floor"], "p_t": p_t}
