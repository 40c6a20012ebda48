"""Comparisons between ensembles: which two samples a study tests against each other.

A :class:`Comparison` names two (model, space) samples of one per-slice statistic
(an entry of the statistics registry: ``void_ratio``, ``delta_phi``, ...), at one
filling factor for the statistics that have one. The paper's Tables 1-3 are one
list of them (:func:`paper_comparisons`; the paper's P values are in
:mod:`bullseye.study.paper`); a study config may list others.
:func:`comparison_rows` turns any list of them into the rows of
``tables/wilcoxon.csv``. Each comparison is tested twice over:

- on slices, as the paper did (optimistic: slices of one box are not
  independent): the one-sided Wilcoxon rank-sum, the paired signed-rank where the
  two samples are the same planes of paired runs, and the two-sided K-S test;
- on realizations, the independent unit (docs/science.md section 6): each
  sample is summarised by the median of each run over its slices, and the
  medians are compared by an exact rank-sum test (unpaired, floor
  1/C(m_a + m_b, m_a)) or by a sign-flip test on the per-run differences
  (paired, floor 2^-m), with the verdict that floor allows.

Whether a comparison is *paired* is never declared by hand: it follows from the
provenance of the two models (a tagged subset of the same run, or simulations
with shared seeds; docs/science.md section 6), and the study sets it when it
resolves the config.
"""

import math
from dataclasses import dataclass

import numpy as np

from .._errors import BullseyeError
from . import paper, samples


@dataclass(frozen=True)
class Comparison:
    """One test between two samples of a per-slice statistic.

    Attributes
    ----------
    table : str
        The label the rows are grouped by: ``"1"``, ``"2"``, ``"3"`` for the paper's
        tables, or a name of the user's.
    statistic : str
        Name of a per-slice statistic of the registry (``void_ratio``, ``delta_phi``, ...).
    model_a, space_a, model_b, space_b : str
        The two samples; a space is ``real`` or ``redshift``.
    filling_factor : float or None
        The filling factor (dimensionless, in (0, 1)) for statistics measured per
        filling factor; None for per-slice ones such as delta_phi.
    paired : bool
        The samples come from the same particles or the same seeds, so they can
        also be tested pair by pair. Derived from provenance, never declared.
    """

    table: str
    statistic: str
    model_a: str
    space_a: str
    model_b: str
    space_b: str
    filling_factor: float | None = None
    paired: bool = False


WILCOXON_COLUMNS = (
    "table",
    "statistic",
    "unit",
    "comparison",
    "model_a",
    "space_a",
    "model_b",
    "space_b",
    "phi",
    "p_value",
    "p_floor",
    "p_t",
    "verdict",
    "p_value_paper",
    "p_value_paper_is_upper_bound",
    "n_a",
    "n_b",
)

#: The slice-level tests of every comparison, in row order (the paper's unit);
#: ``signed_rank`` only where the two samples pair slice by slice.
TESTS = ("wilcoxon", "signed_rank", "ks")

#: The realization-level test of a comparison, unpaired (False) and paired (True); its row
#: follows the slice-level rows.
REALIZATION_TESTS = {False: "rank_sum_realizations", True: "sign_flip_realizations"}

#: The verdict of a realization-level test with one realization on a side.
ONE_REALIZATION = "no verdict (one realization)"


def same_particles(model_a, model_b):
    """Today's pairing: a model with itself, and ``high`` with ``high_biased``.

    The biased model is a tagged subset of the high run (docs/science.md sec. 2), and
    real and redshift space of one model are the same particles, so their slices
    pair one to one.
    """
    return model_a == model_b or {model_a, model_b} == {"high", "high_biased"}


def _model_pairs(models):
    """The paper's pairs of models that are present, then every pair with a model it lacks."""
    for a, b in paper.MODEL_PAIRS:
        if a in models and b in models:
            yield a, b
    extra = [m for m in models if m not in paper.MODEL_NAMES]
    for i, a in enumerate(models):
        for b in models[i + 1 :]:
            if (a in extra or b in extra) and a != b:
                yield a, b


def paper_comparisons(models, spaces, test_filling_factor, paired):
    """The comparisons of the paper's Tables 1-3 (and their K-S checks) for a study.

    Table 1 compares the void path ratio between models in redshift space at
    ``test_filling_factor``; Table 2 delta_phi in redshift against real space
    for each model; Table 3 delta_phi between models in redshift space
    (Thomas et al. 2003, secs. 2.1-2.2). The pairs are the paper's
    (high-low, high_biased-low, high-high_biased) where present, then every
    pair with a model the paper does not have.

    Parameters
    ----------
    models : sequence of str
        The study's model labels, in order.
    spaces : collection of str
        The spaces the study has (``real``, ``redshift``).
    test_filling_factor : float
        Table 1's filling factor (dimensionless; the paper's 0.1).
    paired : callable
        ``paired(model_a, model_b) -> bool``: whether the two models' slices
        pair one to one (same particles or seeds), from the study's provenance.

    Returns
    -------
    list of Comparison
    """
    models = list(models)
    phi = float(test_filling_factor)
    tested = paper.TABLE_STATISTICS  # table -> statistic
    out = []
    if "redshift" in spaces:
        for a, b in _model_pairs(models):
            out.append(Comparison("1", tested[1], a, "redshift", b, "redshift", phi, paired(a, b)))
    if {"real", "redshift"} <= set(spaces):
        for m in models:
            out.append(Comparison("2", tested[2], m, "redshift", m, "real", None, paired(m, m)))
    if "redshift" in spaces:
        for a, b in _model_pairs(models):
            out.append(Comparison("3", tested[3], a, "redshift", b, "redshift", None, paired(a, b)))
    return out


def pairs_slices(comparison):
    """Whether a paired comparison also pairs slice by slice: both samples in the same space.

    Real and redshift space of one run take different planes (docs/science.md
    sec. 3), so they pair per realization only, never slice by slice.
    """
    return comparison.paired and comparison.space_a == comparison.space_b


def _p(result):
    """The P value of a test's result (a float, or a dict with ``p_value``)."""
    return float(result["p_value"] if isinstance(result, dict) else result)


def _test_row(comparison, test, a_spec, b_spec, a, b):
    """One row of wilcoxon.csv: ``test`` of sample ``a`` against ``b`` (from samples.sample)."""
    from ..stats import ensemble

    if test == "signed_rank":
        va, vb, _, _ = samples.paired(a, b)
    else:
        va, vb = a[0], b[0]
    enough = len(va) > 1 and len(vb) > 1
    function = {
        "wilcoxon": ensemble.wilcoxon_rank_sum,
        "signed_rank": ensemble.signed_rank,
        "ks": ensemble.ks_two_sample,
    }[test]
    p = _p(function(va, vb)) if enough else math.nan
    published = paper.paper_p_value(comparison.table, comparison.statistic, test, a_spec, b_spec)
    return _row(
        comparison,
        test,
        "slices",
        a_spec,
        b_spec,
        {"p_value": p, "p_floor": math.nan, "p_t": math.nan, "verdict": None},
        published,
        (len(va), len(vb)),
    )


def _row(comparison, test, unit, a_spec, b_spec, result, published, counts):
    """A row of wilcoxon.csv from a test's ``result`` (p_value, p_floor, p_t, verdict)."""
    (model_a, space_a), (model_b, space_b) = a_spec, b_spec
    name_a = paper.pretty_model(model_a)
    text = (
        f"{name_a}: {space_a} vs {space_b}"
        if model_a == model_b
        else f"{name_a} vs {paper.pretty_model(model_b)}"
    )
    return {
        "table": comparison.table,
        "statistic": test,
        "unit": unit,
        "comparison": text,
        "model_a": model_a,
        "space_a": space_a,
        "model_b": model_b,
        "space_b": space_b,
        "phi": comparison.filling_factor,
        **{k: result[k] for k in ("p_value", "p_floor", "p_t", "verdict")},
        "p_value_paper": None if published is None else published[0],
        "p_value_paper_is_upper_bound": None if published is None else published[1],
        "n_a": counts[0],
        "n_b": counts[1],
    }


def _medians(sample):
    """(realizations, medians) of a sample of :func:`samples.sample`: each run's median."""
    from ..stats import realizations

    if not len(sample[0]):
        return np.empty(0, dtype=np.int64), np.empty(0)
    runs = np.array([key[0] for key in sample[2]])  # a slice's key starts with its realization
    return realizations.realization_medians(sample[0], runs)


def realization_test(a, b, paired):
    """The realization-level test of sample ``a`` against ``b`` (results of samples.sample).

    Each sample is reduced to the median of each realization over all its slices
    (all lines of sight). Unpaired: the exact rank-sum test over the two sets of
    medians (:func:`bullseye.stats.realizations.rank_test_realizations`). Paired:
    the exact sign-flip test (:func:`~bullseye.stats.realizations.sign_flip_test`)
    on the differences a - b of the realizations present in both, matched by
    realization number, with the paired t-test beside it.

    Returns
    -------
    dict
        ``p_value`` (P that a is not greater than b), ``p_floor``, ``p_t`` (NaN
        unpaired), ``verdict`` (:func:`~bullseye.stats.realizations.verdict` at the
        5% level; ``"no verdict (one realization)"`` with one realization on a
        side), ``m_a`` and ``m_b`` (realizations tested).
    """
    from ..stats import realizations

    (runs_a, medians_a), (runs_b, medians_b) = _medians(a), _medians(b)
    if paired:
        _, ia, ib = np.intersect1d(runs_a, runs_b, return_indices=True)
        medians_a, medians_b = medians_a[ia], medians_b[ib]
    m_a, m_b = len(medians_a), len(medians_b)
    out = {"p_value": math.nan, "p_floor": math.nan, "p_t": math.nan, "m_a": m_a, "m_b": m_b}
    if min(m_a, m_b) == 0:
        return {**out, "verdict": "no verdict (no values)"}
    try:
        if paired:
            result = realizations.sign_flip_test(medians_a - medians_b)
            out["p_t"] = result["p_t"]
        else:
            result = realizations.rank_test_realizations(medians_a, medians_b)
    except BullseyeError as exc:  # beyond exact enumeration: refused, not approximated
        return {**out, "verdict": f"no verdict ({exc})"}
    out["p_value"], out["p_floor"] = result["p_value"], result["p_floor"]
    if min(m_a, m_b) == 1:
        return {**out, "verdict": ONE_REALIZATION}
    return {
        **out,
        "verdict": realizations.verdict(out["p_value"], out["p_floor"], paper.SIGNIFICANCE),
    }


def _check(comparison):
    """The registered statistic of a comparison, checked against its filling factor."""
    from ..stats import registry

    try:
        statistic = registry.get(comparison.statistic)
    except KeyError as exc:
        raise BullseyeError(f"comparison in table {comparison.table}: {exc.args[0]}") from None
    if statistic.per_filling_factor and comparison.filling_factor is None:
        raise BullseyeError(
            f"comparison of {statistic.name} in table {comparison.table} needs a filling factor"
        )
    if not statistic.per_filling_factor and comparison.filling_factor is not None:
        raise BullseyeError(
            f"comparison of {statistic.name} in table {comparison.table}: it has one value "
            "per slice, so no filling factor"
        )


def comparison_rows(results, comparisons):
    """The rows of ``tables/wilcoxon.csv`` for any list of comparisons, in order.

    Each comparison gives, on slices (``unit`` ``"slices"``, as the paper; optimistic),
    a one-sided Wilcoxon rank-sum row, a paired signed-rank row where it pairs
    slice by slice (:func:`pairs_slices`), and a two-sided K-S row (named as the
    paper names it, :func:`bullseye.study.paper.ks_order`); then one row on
    realizations (``unit`` ``"realizations"``, :func:`realization_test`):
    ``rank_sum_realizations`` unpaired, ``sign_flip_realizations`` paired, with its
    floor ``p_floor``, the paired t-test's ``p_t`` and its ``verdict``. The paper's
    P is attached to the slice-level rows where table, statistic, test, models and
    spaces are the paper's (:func:`bullseye.study.paper.paper_p_value`); its
    numbers are slice-level. ``n_a``, ``n_b`` count what was tested: slices, or
    realizations.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table (with a column per registered statistic).
    comparisons : iterable of Comparison

    Returns
    -------
    list of dict
        Rows with the columns :data:`WILCOXON_COLUMNS`.
    """
    rows = []
    for c in comparisons:
        _check(c)
        a_spec, b_spec = (c.model_a, c.space_a), (c.model_b, c.space_b)
        a = samples.sample(results, c.statistic, *a_spec, c.filling_factor)
        b = samples.sample(results, c.statistic, *b_spec, c.filling_factor)
        for test in TESTS:
            if test == "signed_rank" and not pairs_slices(c):
                continue
            if test == "ks" and paper.ks_order(c.table, a_spec, b_spec) != (a_spec, b_spec):
                rows.append(_test_row(c, test, b_spec, a_spec, b, a))
            else:
                rows.append(_test_row(c, test, a_spec, b_spec, a, b))
        result = realization_test(a, b, c.paired)
        test = REALIZATION_TESTS[c.paired]
        counts = (result["m_a"], result["m_b"])
        rows.append(_row(c, test, "realizations", a_spec, b_spec, result, None, counts))
    return rows
