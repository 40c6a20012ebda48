"""Comparisons between ensembles: which two samples a study tests against each other.

A :class:`Comparison` names two (model, space) samples of one per-slice statistic
(an entry of the statistics registry: ``void_ratio``, ``delta_phi``, ...), at one
filling factor for the statistics that have one. The paper's Tables 1-3 are one
list of them (:func:`paper_comparisons`; the paper's P values are in
:mod:`bullseye.study.paper`); a study config may list others.
:func:`comparison_rows` turns any list of them into the rows of
``tables/wilcoxon.csv``: each comparison is tested by the one-sided Wilcoxon
rank-sum, the paired signed-rank where it is paired, and the two-sided K-S test.

Whether a comparison is *paired* is never declared by hand: it follows from the
provenance of the two models (a tagged subset of the same run, or simulations
with shared seeds; docs/science.md section 6), and the study sets it when it
resolves the config.
"""

import math
from dataclasses import dataclass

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
    "comparison",
    "model_a",
    "space_a",
    "model_b",
    "space_b",
    "phi",
    "p_value",
    "p_value_paper",
    "p_value_paper_is_upper_bound",
    "p_value_blocks",
    "n_a",
    "n_b",
)

#: The tests of every comparison, in row order; ``signed_rank`` only where it is paired.
TESTS = ("wilcoxon", "signed_rank", "ks")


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


def _p(result):
    """The P value of a test's result (a float, or a dict with ``p_value``)."""
    return float(result["p_value"] if isinstance(result, dict) else result)


def _test_row(comparison, test, a_spec, b_spec, a, b):
    """One row of wilcoxon.csv: ``test`` of sample ``a`` against ``b`` (from samples.sample)."""
    from ..stats import ensemble

    if test == "signed_rank":
        va, vb, ba, bb = samples.paired(a, b)
    else:
        va, vb, ba, bb = a[0], b[0], a[1], b[1]
    enough = len(va) > 1 and len(vb) > 1
    function = {
        "wilcoxon": ensemble.wilcoxon_rank_sum,
        "signed_rank": ensemble.signed_rank,
        "ks": ensemble.ks_two_sample,
    }[test]
    p = _p(function(va, vb)) if enough else math.nan
    p_blocks = math.nan
    if test != "ks" and enough and len(set(ba)) > 1 and len(set(bb)) > 1:
        p_blocks = _p(ensemble.block_test(va, ba, vb, bb))
    (model_a, space_a), (model_b, space_b) = a_spec, b_spec
    name_a = paper.pretty_model(model_a)
    text = (
        f"{name_a}: {space_a} vs {space_b}"
        if model_a == model_b
        else f"{name_a} vs {paper.pretty_model(model_b)}"
    )
    published = paper.paper_p_value(comparison.table, comparison.statistic, test, a_spec, b_spec)
    return {
        "table": comparison.table,
        "statistic": test,
        "comparison": text,
        "model_a": model_a,
        "space_a": space_a,
        "model_b": model_b,
        "space_b": space_b,
        "phi": comparison.filling_factor,
        "p_value": p,
        "p_value_paper": None if published is None else published[0],
        "p_value_paper_is_upper_bound": None if published is None else published[1],
        "p_value_blocks": p_blocks,
        "n_a": len(va),
        "n_b": len(vb),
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

    Each comparison gives a one-sided Wilcoxon rank-sum row, a paired
    signed-rank row where it is paired, and a two-sided K-S row (named as the
    paper names it, :func:`bullseye.study.paper.ks_order`). ``p_value`` tests
    all slices as the paper does; ``p_value_blocks`` is
    :func:`bullseye.stats.ensemble.block_test` on the boxes (realization,
    axis), which allows for the correlation of slices of one box (empty for
    K-S). The paper's P is attached where table, statistic, test, models and
    spaces are the paper's (:func:`bullseye.study.paper.paper_p_value`).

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
            if test == "signed_rank" and not c.paired:
                continue
            if test == "ks" and paper.ks_order(c.table, a_spec, b_spec) != (a_spec, b_spec):
                rows.append(_test_row(c, test, b_spec, a_spec, b, a))
            else:
                rows.append(_test_row(c, test, a_spec, b_spec, a, b))
    return rows
