import math

import pytest

from bullseye.stats import registry
from bullseye.study import paper


def test_floors_and_realizations_needed():
    # Exact: 1/C(6, 3) = 0.05 unpaired and 2^-3 = 0.125 paired for 3 realizations.
    assert paper.rank_test_floor(3) == 0.05 and paper.sign_flip_floor(3) == 0.125
    assert paper.rank_test_floor(7) == 1 / 3432  # about 3e-4, docs/science.md sec. 6
    assert paper.rank_test_floor(1) == paper.sign_flip_floor(1) == 0.5
    # Unequal samples: 1/C(m_a + m_b, m_a), symmetric in the two.
    assert paper.rank_test_floor(2, 4) == paper.rank_test_floor(4, 2) == pytest.approx(1 / 15)
    # Fewest realizations whose floor is below the level (the floor at it is not enough).
    needed = {
        p: (paper.realizations_needed(p), paper.realizations_needed(p, True))
        for p in (0.05, 0.01, 1e-3, 1e-7)
    }
    assert needed == {0.05: (4, 5), 0.01: (5, 7), 1e-3: (7, 10), 1e-7: (13, 24)}
    for p, (unpaired, paired) in needed.items():
        assert paper.rank_test_floor(unpaired) < p <= paper.rank_test_floor(unpaired - 1)
        assert paper.sign_flip_floor(paired) < p <= paper.sign_flip_floor(paired - 1)


def test_agreement_sentences():
    row = {
        "table": 1,
        "statistic": "wilcoxon",
        "comparison": "High vs Low",
        "p_value": 1e-9,
        "p_value_paper": 1e-7,
        "p_value_paper_is_upper_bound": True,
    }
    assert paper.agreement(row)[0] == "agree"
    assert "slice level (optimistic, as the paper)" in paper.agreement(row)[1]
    assert paper.agreement({**row, "p_value": 0.3})[0] == "disagree"
    # The paper's 0.1118 is "no significant difference"; 0.9995 a difference the other way.
    assert (
        paper.agreement(
            {**row, "p_value": 0.4, "p_value_paper": 0.1118, "p_value_paper_is_upper_bound": False}
        )[0]
        == "agree"
    )
    assert (
        paper.agreement(
            {**row, "p_value": 0.01, "p_value_paper": 0.9995, "p_value_paper_is_upper_bound": False}
        )[0]
        == "disagree"
    )
    assert paper.agreement({**row, "p_value": math.nan})[0] == "neutral"
    # The sentence quotes the paper's bound as a bound, and the rule's finding.
    css, sentence = paper.agreement(row)
    assert "< 1e-07" in sentence and "a significant difference" in sentence
    # No value of the paper's: nothing to judge, whatever P is.
    none = {**row, "p_value_paper": None, "p_value_paper_is_upper_bound": None}
    assert paper.agreement(none)[0] == paper.agreement({**none, "p_value": 0.5})[0] == "neutral"
    assert "paired" in paper.agreement({**none, "statistic": "signed_rank"})[1]


def _realization_row(p, floor, m, verdict, test="rank_sum_realizations"):
    return {
        "table": "1",
        "statistic": test,
        "unit": "realizations",
        "comparison": "High vs Low",
        "model_a": "high",
        "space_a": "redshift",
        "model_b": "low",
        "space_b": "redshift",
        "phi": 0.1,
        "p_value": p,
        "p_floor": floor,
        "verdict": verdict,
        "p_value_paper": None,
        "p_value_paper_is_upper_bound": None,
        "n_a": m,
        "n_b": m,
    }


def test_realization_rows_are_judged_against_the_papers_finding_within_their_floor():
    published = {**_realization_row(1e-9, None, 576, None, "wilcoxon"), "unit": "slices"}
    published.update(p_value_paper=1e-7, p_value_paper_is_upper_bound=True)
    # 3 realizations a side: P = floor = 0.05 cannot reach P < 0.05: undetermined, not disagree.
    row = _realization_row(0.05, 0.05, 3, "undetermined (floor 0.05)")
    verdict, sentence = paper.agreement(row, published)
    assert verdict == "undetermined" and "undetermined (floor 0.05)" in sentence
    assert "4 would" in sentence  # realizations_needed(0.05)
    paired = _realization_row(
        0.125, 0.125, 3, "undetermined (floor 0.125)", "sign_flip_realizations"
    )
    verdict, sentence = paper.agreement(paired, published)
    assert verdict == "undetermined" and "(floor 0.125)" in sentence and "5 would" in sentence
    # Enough realizations: agree or disagree with the paper's finding.
    assert paper.agreement(_realization_row(1 / 70, 1 / 70, 4, "significant"), published)[0] == (
        "agree"
    )
    assert paper.agreement(_realization_row(0.3, 1 / 70, 4, "not significant"), published)[0] == (
        "disagree"
    )
    # One realization: no verdict, whatever the P.
    one = _realization_row(0.5, 0.5, 1, "no verdict (one realization)")
    verdict, sentence = paper.agreement(one, published)
    assert verdict == "no verdict" and "no verdict (one realization)" in sentence
    # No finding of the paper's to judge by.
    assert paper.agreement(_realization_row(1 / 70, 1 / 70, 4, "significant"))[0] == "neutral"
    # agreements() finds the slice-level Wilcoxon row of the same comparison for it.
    rows = [published, _realization_row(1 / 70, 1 / 70, 4, "significant")]
    assert [v for v, _ in paper.agreements(rows)] == ["agree", "agree"]
    assert paper.published_row(rows[1], rows) is published
    assert paper.published_row({**rows[1], "phi": 0.15}, rows) is None


def test_the_five_per_cent_rule_at_its_edges():
    finding = {"p_value_paper_is_upper_bound": False}
    assert paper.paper_finding({**finding, "p_value_paper": 0.049}) == "difference"
    assert paper.paper_finding({**finding, "p_value_paper": 0.05}) == "none"
    assert paper.paper_finding({**finding, "p_value_paper": 0.95}) == "none"
    assert paper.paper_finding({**finding, "p_value_paper": 0.951}) == "other way"
    # The "< 1e-7" bound is a difference whatever number is stored with it.
    assert paper.paper_finding({"p_value_paper": 0.5, "p_value_paper_is_upper_bound": True}) == (
        "difference"
    )
    assert (
        paper.paper_finding({"p_value_paper": None, "p_value_paper_is_upper_bound": None}) is None
    )
    assert paper.reaches_finding(0.0499, "difference") and not paper.reaches_finding(
        0.05, "difference"
    )
    assert paper.reaches_finding(0.05, "none") and paper.reaches_finding(0.95, "none")
    assert not paper.reaches_finding(0.951, "none") and paper.reaches_finding(0.951, "other way")


def test_the_papers_numbers():
    # Sec. 2: 3 realizations x 3 lines of sight x 256/4 slices; b = 1.8; Table 1 at phi ~ 0.1.
    assert paper.PAPER_SLICES == 576
    assert paper.PAPER_BIAS == 1.8 and paper.TABLE_1_FILLING_FACTOR == 0.1
    # "vs": vanishingly small, stored as the bound 1e-7, flagged as a bound.
    assert paper.VANISHING == (1e-7, True)
    # The numbers the paper prints (Tables 1 and 3; sec. 2.1 K-S "about 33 %").
    p = paper.PAPER_P_VALUES
    assert p[1, "wilcoxon", "high", "redshift", "high_biased", "redshift"] == (0.1118, False)
    assert p[3, "wilcoxon", "high", "redshift", "low", "redshift"] == (2.63e-7, False)
    assert p[3, "wilcoxon", "high_biased", "redshift", "low", "redshift"] == (0.9995, False)
    assert p[1, "ks", "high", "redshift", "high_biased", "redshift"] == (0.33, False)
    # 18 published values: 3 comparisons x (Wilcoxon, K-S) x 3 tables; every other is "vs".
    assert len(p) == 18
    assert sum(v == paper.VANISHING for v in p.values()) == 14
    # Each table tests one registered statistic, at a filling factor only for Table 1.
    for table, name in paper.TABLE_STATISTICS.items():
        assert registry.get(name).per_filling_factor == (table == 1)
    assert {k[0] for k in p} == set(paper.TABLE_STATISTICS)


def test_paper_p_value_needs_the_papers_table_statistic_and_order():
    hl = (("high", "redshift"), ("low", "redshift"))
    assert paper.paper_p_value("3", "delta_phi", "wilcoxon", *hl) == (2.63e-7, False)
    assert paper.paper_p_value(3, "delta_phi", "wilcoxon", *hl) == (2.63e-7, False)
    # Another statistic under the paper's label, a label of the user's, or the reverse order
    # (a one-sided test): none of these is the paper's number.
    assert paper.paper_p_value("3", "void_ratio", "wilcoxon", *hl) is None
    assert paper.paper_p_value("mine", "delta_phi", "wilcoxon", *hl) is None
    assert paper.paper_p_value("3", "delta_phi", "wilcoxon", *hl[::-1]) is None
    assert paper.paper_p_value("3", "delta_phi", "signed_rank", *hl) is None


def test_ks_rows_name_low_first_only_in_table_1():
    high, low = ("high", "redshift"), ("low", "redshift")
    assert paper.ks_order("1", high, low) == (low, high)
    assert paper.ks_order("1", low, high) == (low, high)
    assert paper.ks_order("3", high, low) == (high, low)
    assert paper.ks_order("2", high, ("high", "real")) == (high, ("high", "real"))
    # Every K-S value of Table 1 is stored in that order.
    for key in paper.PAPER_P_VALUES:
        if key[:2] == (1, "ks"):
            a, b = (key[2], key[3]), (key[4], key[5])
            assert paper.ks_order("1", a, b) == (a, b)


def _median_row(space, phi, median, error, model="high", m=3):
    """A path-ratio row whose realization-level 68% interval is median +- error."""
    return {
        "space": space,
        "model": model,
        "kind": "void",
        "phi": phi,
        "median": median,
        "median_error": 0.5 * error,  # the paper's (optimistic) error, never used to judge
        "error_realizations": error / 1.32,
        "lo68_realizations": median - error,
        "hi68_realizations": median + error,
        "error_method": "student_t",
        "m_realizations": m,
    }


def test_direction_agreement_judges_fig5_in_errors():
    rows = [
        _median_row("redshift", 0.01, 5.0, 0.1),  # below 0.03: not meaningful, never judged
        _median_row("redshift", 0.05, 1.25, 0.1),  # 2.5 errors above 1: agrees
        _median_row("redshift", 0.1, 1.0, 0.1),
        _median_row("real", 0.05, 1.5, 0.1),
        _median_row("real", 0.1, 1.15, 0.1),  # 1.5 errors from 1 at the test phi: agrees
    ]
    verdicts = paper.direction_agreement(rows, 0.1)
    assert [css for css, _ in verdicts] == ["agree", "agree"]
    assert "phi = 0.05" in verdicts[0][1] and "2.5 errors above 1" in verdicts[0][1]
    assert "phi = 0.1" in verdicts[1][1]
    # The realization-level interval is what counts: 0.25 / 0.2 = 1.25 errors, not 2.5.
    rows[1] = _median_row("redshift", 0.05, 1.25, 0.2)
    assert paper.direction_agreement(rows, 0.1)[0][0] == "disagree"
    rows[4] = _median_row("real", 0.1, 1.25, 0.1)  # 2.5 errors from 1 in real space
    assert paper.direction_agreement(rows, 0.1)[1][0] == "disagree"
    # One realization: no error of the median, so no verdict; the paper's error is quoted.
    one = [
        {**_median_row("redshift", 0.05, 1.25, 0.1, m=1), "error_method": "none"},
        {**_median_row("real", 0.1, 1.0, 0.1, m=1), "error_method": "none"},
    ]
    for row in one:
        row.update(error_realizations=math.nan, lo68_realizations=math.nan)
        row.update(hi68_realizations=math.nan)
    verdicts = paper.direction_agreement(one, 0.1)
    assert [v for v, _ in verdicts] == ["no verdict", "no verdict"]
    assert all("paper-style error +- 0.050" in s and "1 realization)" in s for _, s in verdicts)


def test_pretty_model():
    assert paper.pretty_model("high_biased") == "High (biased)"
    assert paper.pretty_model("mid") == "mid"
