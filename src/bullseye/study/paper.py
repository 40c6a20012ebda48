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

    With m independent boxes (realizations) per model no rank test can go
    below it: 0.05 for the paper's 3, 3e-4 for 7 (docs/science.md sec. 6).
    """
    m_b = m_a if m_b is None else m_b
    return 1.0 / math.comb(m_a + m_b, m_a)


def boxes_needed(significance):
    """Fewest boxes m per model for which the floor 1/C(2m, m) is below ``significance``."""
    m = 1
    while rank_test_floor(m) >= significance:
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


def agreement(row):
    """(verdict, sentence) on whether one row of wilcoxon.csv agrees with the paper.

    ``verdict`` is ``"agree"``, ``"disagree"``, or ``"neutral"`` where there is
    nothing to judge (too few slices, or no value of the paper's).
    """
    p = row["p_value"]
    what = f"{row['comparison']} ({row['statistic']}, Table {row['table']})"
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
        f"{what}: P = {p:.3g} against the paper's {paper_value_text(row)}: "
        f"{verb} with the paper's finding of {_FINDING_WORDS[finding]}."
    )


def median_and_error(row):
    """Median of a path-ratio row and its error (the larger of sqrt(n) and block errors)."""
    errors = [e for e in (row["median_error"], row["median_error_blocks"]) if math.isfinite(e)]
    return row["median"], max(errors) if errors else math.nan


def direction_agreement(path_rows, test_filling_factor):
    """(verdict, sentence) per model and space on the paper's qualitative Fig. 5 findings.

    Redshift space, at the lowest meaningful filling factor (the first above
    0.03; the paper: "our analysis will only be applied to filling factors
    greater than 0.03", sec. 2.1): agrees when the median void ratio is more
    than 2 errors above 1 (voids longer along the line of sight). Real space,
    at ``test_filling_factor``: agrees when it is within 2 errors of 1 ("the
    ratios are at or near 1", sec. 2.1).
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
    sigmas = (median - 1) / error if error > 0 else math.inf
    where = f"{abs(sigmas):.1f} errors {'above' if sigmas > 0 else 'below'} 1"
    text = (
        f"{pretty_model(row['model'])}, {row['space']} space: median void path ratio "
        f"{median:.3f} +- {error:.3f}"
    )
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
    return "agree" if ok else "disagree", f"{text} at phi = {row['phi']:g}, {where}: {verdict}."
