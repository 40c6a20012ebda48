import numpy as np
import pytest
import scipy.stats
from test_tables import synthetic_results

from bullseye import BullseyeError
from bullseye.study import comparisons, paper
from bullseye.study.comparisons import Comparison

R, S = "redshift", "real"

#: The rows of tables/wilcoxon.csv before comparisons were records, in order (0.3.0):
#: (table, test, model_a, space_a, model_b, space_b).
ROWS_030 = [
    ("1", "wilcoxon", "high", R, "low", R),
    ("1", "ks", "low", R, "high", R),
    ("1", "wilcoxon", "high_biased", R, "low", R),
    ("1", "ks", "low", R, "high_biased", R),
    ("1", "wilcoxon", "high", R, "high_biased", R),
    ("1", "signed_rank", "high", R, "high_biased", R),
    ("1", "ks", "high", R, "high_biased", R),
    *(
        ("2", test, m, R, m, S)
        for m in ("high", "high_biased", "low")
        for test in ("wilcoxon", "signed_rank", "ks")
    ),
    ("3", "wilcoxon", "high", R, "low", R),
    ("3", "ks", "high", R, "low", R),
    ("3", "wilcoxon", "high_biased", R, "low", R),
    ("3", "ks", "high_biased", R, "low", R),
    ("3", "wilcoxon", "high", R, "high_biased", R),
    ("3", "signed_rank", "high", R, "high_biased", R),
    ("3", "ks", "high", R, "high_biased", R),
]


def _key(row):
    return tuple(row[c] for c in ("table", "statistic", "model_a", "space_a", "model_b", "space_b"))


def test_paper_comparisons_are_the_papers_tables():
    models = ["high", "high_biased", "low"]
    found = comparisons.paper_comparisons(models, {R, S}, 0.1, paired=comparisons.same_particles)
    assert [(c.table, c.statistic, c.model_a, c.model_b) for c in found] == [
        ("1", "void_ratio", "high", "low"),
        ("1", "void_ratio", "high_biased", "low"),
        ("1", "void_ratio", "high", "high_biased"),
        ("2", "delta_phi", "high", "high"),
        ("2", "delta_phi", "high_biased", "high_biased"),
        ("2", "delta_phi", "low", "low"),
        ("3", "delta_phi", "high", "low"),
        ("3", "delta_phi", "high_biased", "low"),
        ("3", "delta_phi", "high", "high_biased"),
    ]
    assert all(c.filling_factor == (0.1 if c.table == "1" else None) for c in found)
    assert [c.paired for c in found] == [False, False, True, True, True, True, False, False, True]
    # Pairing is the study's: a study where nothing pairs gets no paired comparisons.
    unpaired = comparisons.paper_comparisons(models, {R, S}, 0.1, paired=lambda a, b: False)
    assert not any(c.paired for c in unpaired) and len(unpaired) == len(found)
    # Real space only: nothing of the paper's to test; redshift only: Tables 1 and 3.
    assert comparisons.paper_comparisons(models, {S}, 0.1, paired=comparisons.same_particles) == []
    only_redshift = comparisons.paper_comparisons(models, {R}, 0.1, paired=lambda a, b: False)
    assert {c.table for c in only_redshift} == {"1", "3"}


def test_comparison_rows_reproduce_the_rows_of_0_3_0():
    results = synthetic_results()
    models = ["high", "high_biased", "low"]
    found = comparisons.paper_comparisons(models, {R, S}, 0.1, paired=comparisons.same_particles)
    rows = comparisons.comparison_rows(results, found)
    assert [_key(r) for r in rows] == ROWS_030
    assert all(tuple(r) == comparisons.WILCOXON_COLUMNS for r in rows)
    # Every published value is attached, to the row in the paper's order.
    published = {
        (int(r["table"]), *_key(r)[1:]): (r["p_value_paper"], r["p_value_paper_is_upper_bound"])
        for r in rows
        if r["p_value_paper"] is not None
    }
    assert published == paper.PAPER_P_VALUES


def test_models_the_paper_lacks_are_compared_with_every_other():
    models = ["high", "mid", "low"]
    found = comparisons.paper_comparisons(models, {R}, 0.1, paired=comparisons.same_particles)
    pairs = [(c.model_a, c.model_b) for c in found if c.table == "1"]
    assert pairs == [("high", "low"), ("high", "mid"), ("mid", "low")]
    # The K-S row of Table 1 names low first for them too; a one-sided test keeps A, B.
    results = synthetic_results()
    results["model"] = np.where(results["model"] == "high_biased", "mid", results["model"])
    rows = comparisons.comparison_rows(results, found)
    assert ("1", "ks", "low", R, "mid", R) in [_key(r) for r in rows]
    assert ("1", "wilcoxon", "mid", R, "low", R) in [_key(r) for r in rows]
    assert all(r["p_value_paper"] is None for r in rows if "mid" in (r["model_a"], r["model_b"]))


def test_rows_of_a_studys_own_comparison_are_the_tests_on_its_samples():
    results = synthetic_results()
    c = Comparison("mine", "structure_ratio", "high", R, "high_biased", R, 0.15, paired=True)
    rows = comparisons.comparison_rows(results, [c])
    assert [r["statistic"] for r in rows] == ["wilcoxon", "signed_rank", "ks"]
    assert all(r["table"] == "mine" and r["phi"] == 0.15 for r in rows)
    assert all(
        r["p_value_paper"] is None and r["p_value_paper_is_upper_bound"] is None for r in rows
    )

    def values(model):
        mask = (
            (results["model"] == model)
            & (results["space"] == R)
            & np.isclose(results["filling_factor"], 0.15)
        )
        keys = list(
            zip(
                results["realization"][mask],
                results["axis"][mask],
                results["slice"][mask],
                strict=True,
            )
        )
        return dict(zip(keys, results["structure_ratio"][mask], strict=True))

    a, b = values("high"), values("high_biased")
    va = np.array([v for v in a.values() if np.isfinite(v)])
    vb = np.array([v for v in b.values() if np.isfinite(v)])
    wilcoxon, signed, ks = rows
    # Slice 0 of each of the 6 boxes has no structure path: 72 - 6 values a side.
    assert wilcoxon["n_a"] == wilcoxon["n_b"] == len(va) == 66
    expected = scipy.stats.mannwhitneyu(va, vb, alternative="greater").pvalue
    assert wilcoxon["p_value"] == pytest.approx(expected, rel=1e-12)
    assert ks["p_value"] == pytest.approx(scipy.stats.ks_2samp(va, vb).pvalue, rel=1e-12)
    # The signed-rank test pairs the two models slice by slice (same realization, axis, slice).
    shared = [k for k in a if np.isfinite(a[k]) and np.isfinite(b[k])]
    pa, pb = np.array([a[k] for k in shared]), np.array([b[k] for k in shared])
    assert signed["n_a"] == len(shared)
    expected = scipy.stats.wilcoxon(pa, pb, alternative="greater").pvalue
    assert signed["p_value"] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("comparison", "message"),
    [
        (Comparison("x", "nonesuch", "high", R, "low", R, 0.1), "unknown statistic 'nonesuch'"),
        (Comparison("x", "void_ratio", "high", R, "low", R), "needs a filling factor"),
        (Comparison("x", "delta_phi", "high", R, "low", R, 0.1), "one value per slice"),
    ],
)
def test_a_comparison_that_cannot_be_made_is_a_one_line_error(comparison, message):
    with pytest.raises(BullseyeError, match=message) as info:
        comparisons.comparison_rows(synthetic_results(), [comparison])
    assert "\n" not in str(info.value)


def test_same_particles_is_todays_pairing():
    assert comparisons.same_particles("high", "high_biased")
    assert comparisons.same_particles("high_biased", "high")
    assert comparisons.same_particles("low", "low")
    assert not comparisons.same_particles("high", "low")
