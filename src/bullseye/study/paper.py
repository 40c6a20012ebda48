"""The paper's own numbers and the rules by which a run is judged against them.

Thomas, Melott, Feldman & Shandarin (2003), "Quantifying the Bull's Eye
Effect", arXiv:astro-ph/0305475. Section 2 describes the models and the
ensemble, section 2.1 the path lengths (Table 1, Fig. 5, the K-S check of the
void ratio), section 2.2 percolation (Tables 2 and 3, the K-S check of
delta_phi), section 3 the discussion. Everything here is either printed in the
paper or is the rule this project uses to say whether a result "comes out the
paper's way" (docs/science.md section 6); presentation code only
imports it.
"""

import math

#: The paper's names of its models (as in its tables).
MODEL_NAMES = {"high": "High", "high_biased": "High (biased)", "low": "Low"}

#: The paper's model pairs, in the order of its Tables 1 and 3: A is expected to exceed B.
MODEL_PAIRS = (("high", "low"), ("high_biased", "low"), ("high", "high_biased"))

#: b = sigma8(biased) / sigma8(all) of the paper's tagged particles (sec. 2).
PAPER_BIAS = 1.8

#: Realizations per model, lines of sight per realization, slices kept per box (sec. 2).
PAPER_REALIZATIONS = 3
PAPER_AXES = 3
PAPER_SLICES_PER_BOX = 256 // 4

#: "3x3x(256/4) = 576 slices (for a given model)" and space (sec. 2).
PAPER_SLICES = PAPER_REALIZATIONS * PAPER_AXES * PAPER_SLICES_PER_BOX

#: Table 1's filling factor: "we take phi ~ 0.1" (sec. 2.1).
TABLE_1_FILLING_FACTOR = 0.1

#: Below this filling factor the void ratio is not meaningful (sec. 2.1, the turn-over).
MEANINGFUL_FILLING_FACTOR = 0.03

#: The statistic each of the paper's tables tests (a name of bullseye.stats.registry).
TABLE_STATISTICS = {1: "void_ratio", 2: "delta_phi", 3: "delta_phi"}

#: The paper's "vs": "vanishingly small (less than 1e-7)", stored as an upper bound.
VANISHING_BOUND = 1e-7
VANISHING = (VANISHING_BOUND, True)

#: (table, test, model_a, space_a, model_b, space_b) -> (P, is upper bound).
PAPER_P_VALUES = {
    # Table 1: void path ratio, redshift space, phi = 0.1.
    (1, "wilcoxon", "high", "redshift", "low", "redshift"): VANISHING,
    (1, "wilcoxon", "high_biased", "redshift", "low", "redshift"): VANISHING,
    (1, "wilcoxon", "high", "redshift", "high_biased", "redshift"): (0.1118, False),
    # K-S checks of section 2.1 ("less than 1e-5 %"; "about 33 %").
    (1, "ks", "low", "redshift", "high", "redshift"): VANISHING,
    (1, "ks", "low", "redshift", "high_biased", "redshift"): VANISHING,
    (1, "ks", "high", "redshift", "high_biased", "redshift"): (0.33, False),
    # Table 2: delta_phi, redshift vs real, per model.
    (2, "wilcoxon", "high", "redshift", "high", "real"): VANISHING,
    (2, "wilcoxon", "low", "redshift", "low", "real"): VANISHING,
    (2, "wilcoxon", "high_biased", "redshift", "high_biased", "real"): VANISHING,
    (2, "ks", "high", "redshift", "high", "real"): VANISHING,
    (2, "ks", "low", "redshift", "low", "real"): VANISHING,
    (2, "ks", "high_biased", "redshift", "high_biased", "real"): VANISHING,
    # Table 3: delta_phi between models, redshift space.
    (3, "wilcoxon", "high", "redshift", "low", "redshift"): (2.63e-7, False),
    (3, "wilcoxon", "high_biased", "redshift", "low", "redshift"): (0.9995, False),
    (3, "wilcoxon", "high", "redshift", "high_biased", "redshift"): VANISHING,
    (3, "ks", "high", "redshift", "low", "redshift"): VANISHING,
    (3, "ks", "high_biased", "redshift", "low", "redshift"): VANISHING,
    (3, "ks", "high", "redshift", "high_biased", "redshift"): VANISHING,
}

#: The 5% level at which a result reaches (or not) the paper's verdict.
SIGNIFICANCE = 0.05

#: Errors of the median by which the void ratio must clear 1 (redshift) or stay near it (real).
DIRECTION_ERRORS = 2.0


def pretty_model(model):
    """The paper's name of a model ("High (biased)"); other labels as they are."""
    return MODEL_NAMES.get(model, model)


def _paper_table(table):
    """The paper's table number of a comparison's label ("1" or 1 -> 1), or None."""
    text = str(table)
    return int(text) if text.isdigit() and int(text) in TABLE_STATISTICS else None


def paper_p_value(table, statistic, test, a, b):
    """The paper's P of one test, or None where the paper has none.

    Parameters
    ----------
    table : str or int
        The comparison's table label; only ``1``, ``2``, ``3`` are the paper's.
    statistic : str
        The statistic compared; it must be the one the paper's table tests.
    test : {"wilcoxon", "signed_rank", "ks"}
    a, b : (model, space)
        The two samples, in the order the row names them.

    Returns
    -------
    (float, bool) or None
        P and whether it is the paper's "< 1e-7" upper bound.
    """
    number = _paper_table(table)
    if number is None or TABLE_STATISTICS[number] != statistic:
        return None
    return PAPER_P_VALUES.get((number, test, *a, *b))


def ks_order(table, a, b):
    """The two samples of a K-S row in the order the paper names them.

    The K-S checks of the void ratio (sec. 2.1) name the low model first ("low
    Omega_0 cannot be distinguished from ... high"); K-S is two-sided, so the
    order only names the row.
    """
    if _paper_table(table) == 1 and b[0] == "low":
        return b, a
    return a, b


def rank_test_floor(m_a, m_b=None):
    """Smallest one-sided P of a rank test on ``m_a`` and ``m_b`` values: 1/C(m_a + m_b, m_a).

    With m realizations per model no rank test over their medians can go below
    it: 0.05 for the paper's 3, 3e-4 for 7 (docs/science.md sec. 6).
    """
    m_b = m_a if m_b is None else m_b
    return 1.0 / math.comb(m_a + m_b, m_a)


def sign_flip_floor(m):
    """Smallest one-sided P of a sign-flip test on ``m`` paired realizations: 2^-m."""
    return 2.0**-m


def realizations_needed(significance, paired=False):
    """Fewest realizations m per model whose test floor is below ``significance``.

    Unpaired (a rank test over realization medians) the floor is 1/C(2m, m);
    paired (a sign-flip test over m paired differences) it is 2^-m
    (docs/science.md sec. 6): at 0.05, 4 unpaired and 5 paired.
    """
    floor = sign_flip_floor if paired else rank_test_floor
    m = 1
    while floor(m) >= significance:
        m += 1
    return m


def paper_value_text(row):
    """The paper's P of a wilcoxon.csv row as text: "< 1e-07", "0.1118", or "" for none."""
    paper = row["p_value_paper"]
    if paper is None:
        return ""
    if row["p_value_paper_is_upper_bound"]:
        return f"< {paper:.0e}"
    return f"{paper:.4g}"


def paper_finding(row):
    """What the paper finds for a row, by the 5% rule; None where it gives no value.

    ``"difference"`` where its P is below 5% (or its "< 1e-7" bound),
    ``"other way"`` above 95% (A significantly *not* greater than B),
    ``"none"`` in between.
    """
    paper = row["p_value_paper"]
    if paper is None:
        return None
    if row["p_value_paper_is_upper_bound"] or paper < SIGNIFICANCE:
        return "difference"
    if paper > 1 - SIGNIFICANCE:
        return "other way"
    return "none"


def reaches_finding(p, finding):
    """Whether our P reaches the paper's ``finding`` at the 5% level."""
    if finding == "difference":
        return p < SIGNIFICANCE
    if finding == "other way":
        return p > 1 - SIGNIFICANCE
    return SIGNIFICANCE <= p <= 1 - SIGNIFICANCE


_FINDING_WORDS = {
    "difference": "a significant difference",
    "other way": "a significant difference the other way",
    "none": "no significant difference",
}


#: The verdict of a realization-level result that a floor or one realization leaves open.
UNDETERMINED, NO_VERDICT = "undetermined", "no verdict"


def is_realization_row(row):
    """Whether a wilcoxon.csv row tests realizations (the independent unit), not slices."""
    return row.get("unit") == "realizations"


def same_comparison(row, other):
    """Whether two wilcoxon.csv rows test the same comparison (table, samples, phi)."""
    keys = ("table", "model_a", "space_a", "model_b", "space_b", "phi")
    return all(row[k] == other[k] for k in keys)


def published_row(row, rows):
    """The slice-level Wilcoxon row of ``row``'s comparison among ``rows`` (None if absent).

    It carries the paper's P of the comparison; a realization-level row is judged
    against that finding.
    """
    return next(
        (
            r
            for r in rows
            if not is_realization_row(r)
            and r["statistic"] == "wilcoxon"
            and same_comparison(row, r)
        ),
        None,
    )


def agreements(rows):
    """(verdict, sentence) of :func:`agreement` for every row of wilcoxon.csv, in order."""
    return [agreement(r, published_row(r, rows) if is_realization_row(r) else None) for r in rows]


def agreement(row, published=None):
    """(verdict, sentence) on whether one row of wilcoxon.csv agrees with the paper.

    A slice-level row (the paper's unit, optimistic) is judged on its own P
    against the paper's P of the same test. A realization-level row is judged
    against the paper's finding of its comparison, which ``published`` carries
    (its slice-level Wilcoxon row; see :func:`published_row`).

    Returns
    -------
    (str, str)
        ``verdict``: ``"agree"`` or ``"disagree"``; for realization rows also
        ``"undetermined"`` (the test's floor cannot reach the 5% rule: never a
        disagreement) and ``"no verdict"`` (one realization); ``"neutral"`` where
        there is nothing to judge (too few values, or no value of the paper's).
    """
    if is_realization_row(row):
        return _realization_agreement(row, published)
    p = row["p_value"]
    what = (
        f"{row['comparison']} ({row['statistic']}, Table {row['table']}), "
        "slice level (optimistic, as the paper)"
    )
    if p is None or not math.isfinite(p):
        return "neutral", f"{what}: not enough slices to test."
    finding = paper_finding(row)
    if finding is None:
        verdict = "significant" if p < SIGNIFICANCE else "not significant"
        missing = "no paired test" if row["statistic"] == "signed_rank" else "no value of this test"
        return (
            "neutral",
            f"{what}: P = {p:.3g}, {verdict}; the paper gives {missing} to compare with.",
        )
    ok = reaches_finding(p, finding)
    verb = "agrees" if ok else "does not agree"
    return ("agree" if ok else "disagree"), (
        f"{what}: P = {p:.3g} against the paper's {paper_value_text(row)}: {verb} with the "
        f"paper's finding of {_FINDING_WORDS[finding]}."
    )


def _realization_agreement(row, published):
    """(verdict, sentence) of a realization-level row (see :func:`agreement`)."""
    p, floor, m = row["p_value"], row["p_floor"], min(row["n_a"], row["n_b"])
    what = f"{row['comparison']} ({row['statistic']}, Table {row['table']}), {_runs(m)}"
    if m <= 1 or not math.isfinite(p):
        return NO_VERDICT, (
            f"{what}: {row['verdict']}; only the slice-level P (optimistic) stands for it."
        )
    tested = f"P = {p:.3g} (floor {floor:.3g})"
    finding = None if published is None else paper_finding(published)
    if finding is None:
        return "neutral", f"{what}: {tested}, {row['verdict']}; the paper gives no finding."
    if floor >= SIGNIFICANCE:
        return UNDETERMINED, (
            f"{what}: {tested}: undetermined (floor {floor:.3g}), since {m} realizations "
            f"cannot reach the {SIGNIFICANCE:.0%} rule (the paper finds "
            f"{_FINDING_WORDS[finding]}); {realizations_needed(SIGNIFICANCE, _paired_row(row))} "
            "would."
        )
    ok = reaches_finding(p, finding)
    verb = "agrees" if ok else "does not agree"
    return ("agree" if ok else "disagree"), (
        f"{what}: {tested}: {verb} with the paper's finding of {_FINDING_WORDS[finding]}."
    )


def _runs(m):
    return f"{m} realization" + ("" if m == 1 else "s")


def _paired_row(row):
    return row["statistic"].startswith("sign_flip")


def median_and_error(row):
    """Median of a path-ratio row and its realization-level error (NaN at m = 1).

    The error is the half-width of the realization-level 68% interval of the
    median: the bootstrap's sigma for m >= 5, t_{0.84, m-1} s / sqrt(m) for
    2 <= m < 5 (wider than s / sqrt(m), as few realizations warrant).
    """
    return row["median"], 0.5 * (row["hi68_realizations"] - row["lo68_realizations"])


def direction_agreement(path_rows, test_filling_factor):
    """(verdict, sentence) per model and space on the paper's qualitative Fig. 5 findings.

    Redshift space, at the lowest meaningful filling factor (the first above
    0.03; the paper: "our analysis will only be applied to filling factors
    greater than 0.03", sec. 2.1): agrees when the median void ratio is more
    than 2 errors above 1 (voids longer along the line of sight). Real space,
    at ``test_filling_factor``: agrees when it is within 2 errors of 1 ("the
    ratios are at or near 1", sec. 2.1). The error is the realization-level one
    (:func:`median_and_error`); with one realization there is none, and no verdict
    (``"no verdict"``), only the paper-style error, labelled as such.
    """
    low = min(
        (r["phi"] for r in path_rows if r["phi"] > MEANINGFUL_FILLING_FACTOR),
        default=test_filling_factor,
    )
    out = []
    for row in path_rows:
        wanted = low if row["space"] == "redshift" else test_filling_factor
        if row["kind"] != "void" or abs(row["phi"] - wanted) > 1e-9:
            continue
        out.append(_direction_sentence(row))
    return out


def _direction_sentence(row):
    median, error = median_and_error(row)
    head = f"{pretty_model(row['model'])}, {row['space']} space: median void path ratio"
    at = f"at phi = {row['phi']:g}"
    if not (math.isfinite(error) and row["m_realizations"] > 1):
        return NO_VERDICT, (
            f"{head} {median:.3f} {at} ({_runs(row['m_realizations'])}): no "
            f"realization-level error, so no verdict (paper-style error "
            f"+- {row['median_error']:.3f}, interval / sqrt(n), optimistic)."
        )
    sigmas = (median - 1) / error if error > 0 else math.inf
    where = f"{abs(sigmas):.1f} errors {'above' if sigmas > 0 else 'below'} 1"
    how = f"{row['error_method']}, {row['m_realizations']} realizations"
    text = f"{head} {median:.3f} +- {error:.3f} ({how})"
    if row["space"] == "redshift":
        ok = sigmas > DIRECTION_ERRORS
        verdict = (
            "agrees with the paper: voids are longer along the line of sight"
            if ok
            else "does not show the paper's longer line-of-sight voids (needs > 2 errors)"
        )
    else:
        ok = abs(sigmas) < DIRECTION_ERRORS
        verdict = (
            "agrees with the paper: no preferred direction in real space"
            if ok
            else "is not isotropic as the paper expects in real space (needs < 2 errors)"
        )
    return "agree" if ok else "disagree", f"{text} {at}, {where}: {verdict}."
