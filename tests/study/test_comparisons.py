import itertools
import math

import numpy as np
import pytest
import scipy.stats
from test_tables import synthetic_results

from bullseye import BullseyeError
from bullseye.study import comparisons, paper
from bullseye.study.comparisons import Comparison

R, S = "redshift", "real"

RANK, FLIP = "rank_sum_realizations", "sign_flip_realizations"

#: The rows of tables/wilcoxon.csv, in order: (table, test, model_a, space_a, model_b, space_b).
#: Those of 0.3.0 on slices, less the slice-by-slice signed-rank of redshift against real space
#: (their planes differ), each comparison followed by its realization-level row.
ROWS = [
    ("1", "wilcoxon", "high", R, "low", R),
    ("1", "ks", "low", R, "high", R),
    ("1", RANK, "high", R, "low", R),
    ("1", "wilcoxon", "high_biased", R, "low", R),
    ("1", "ks", "low", R, "high_biased", R),
    ("1", RANK, "high_biased", R, "low", R),
    ("1", "wilcoxon", "high", R, "high_biased", R),
    ("1", "signed_rank", "high", R, "high_biased", R),
    ("1", "ks", "high", R, "high_biased", R),
    ("1", FLIP, "high", R, "high_biased", R),
    *(
        ("2", test, m, R, m, S)
        for m in ("high", "high_biased", "low")
        for test in ("wilcoxon", "ks", FLIP)
    ),
    ("3", "wilcoxon", "high", R, "low", R),
    ("3", "ks", "high", R, "low", R),
    ("3", RANK, "high", R, "low", R),
    ("3", "wilcoxon", "high_biased", R, "low", R),
    ("3", "ks", "high_biased", R, "low", R),
    ("3", RANK, "high_biased", R, "low", R),
    ("3", "wilcoxon", "high", R, "high_biased", R),
    ("3", "signed_rank", "high", R, "high_biased", R),
    ("3", "ks", "high", R, "high_biased", R),
    ("3", FLIP, "high", R, "high_biased", R),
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


def test_comparison_rows_are_the_slice_rows_and_one_realization_row_each():
    results = synthetic_results()
    models = ["high", "high_biased", "low"]
    found = comparisons.paper_comparisons(models, {R, S}, 0.1, paired=comparisons.same_particles)
    rows = comparisons.comparison_rows(results, found)
    assert [_key(r) for r in rows] == ROWS
    assert all(tuple(r) == comparisons.WILCOXON_COLUMNS for r in rows)
    for r in rows:
        realization = r["statistic"] in (RANK, FLIP)
        assert r["unit"] == ("realizations" if realization else "slices")
        # 2 realizations a side, 72 slices; the slice rows have no floor, t-test or verdict.
        assert (r["n_a"], r["n_b"]) == ((2, 2) if realization else (72, 72))
        assert math.isnan(r["p_floor"]) != realization and (r["verdict"] is None) != realization
        assert math.isnan(r["p_t"]) != (r["statistic"] == FLIP)
        assert realization or r["statistic"] != "signed_rank" or r["space_a"] == r["space_b"]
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
    # The paper's numbers are slice-level: no realization row carries one.
    assert all(r["p_value_paper"] is None for r in rows if r["unit"] == "realizations")


def test_rows_of_a_studys_own_comparison_are_the_tests_on_its_samples():
    results = synthetic_results()
    c = Comparison("mine", "structure_ratio", "high", R, "high_biased", R, 0.15, paired=True)
    rows = comparisons.comparison_rows(results, [c])
    assert [r["statistic"] for r in rows] == ["wilcoxon", "signed_rank", "ks", FLIP]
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
    wilcoxon, signed, ks, _ = rows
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


def two_model_results(shift, seed=5, realizations=(("a", 3), ("b", 6)), slices=5):
    """A per-slice table of delta_phi for models ``a`` and ``b`` (3 and 6 realizations) in
    redshift space, 3 axes x ``slices`` slices per realization: each realization has its own
    level (the scatter between runs), ``shift`` added to model a, and scatter around it."""
    rng = np.random.default_rng(seed)
    columns = {k: [] for k in ("model", "space", "realization", "axis", "slice", "delta_phi")}
    for model, m in realizations:
        for r in range(m):
            level = (shift if model == "a" else 0.0) + 0.02 * rng.normal()
            for axis in "xyz":
                for s in range(slices):
                    for k, v in zip(columns, (model, R, r, axis, s), strict=False):
                        columns[k].append(v)
                    columns["delta_phi"].append(level + 0.01 * rng.normal())
    results = {k: np.array(v) for k, v in columns.items()}
    results["filling_factor"] = np.full(len(results["model"]), 0.1)
    return results


def _realization_medians(results, model):
    mask = results["model"] == model
    runs = sorted(set(results["realization"][mask].tolist()))
    return np.array(
        [np.median(results["delta_phi"][mask & (results["realization"] == r)]) for r in runs]
    )


def _brute_rank_sum(a, b):
    """P of U(a > b) >= observed over every split of the pooled medians (ties 1/2)."""

    def u(x, y):
        return sum((p > q) + 0.5 * (p == q) for p in x for q in y)

    pooled = np.concatenate([a, b])
    splits = list(itertools.combinations(range(len(pooled)), len(a)))
    observed = u(a, b)
    hits = [u(pooled[list(c)], np.delete(pooled, list(c))) >= observed - 1e-12 for c in splits]
    return np.mean(hits), 1 / len(splits)


@pytest.mark.parametrize("shift", [0.0, 0.01, 1.0])
def test_unpaired_realization_row_equals_enumeration_over_realization_medians(shift):
    results = two_model_results(shift)
    c = Comparison("t", "delta_phi", "a", R, "b", R)
    *slice_rows, row = comparisons.comparison_rows(results, [c])
    assert [r["statistic"] for r in slice_rows] == ["wilcoxon", "ks"]
    assert row["statistic"] == RANK and row["unit"] == "realizations"
    assert (row["n_a"], row["n_b"]) == (3, 6)
    brute, floor = _brute_rank_sum(
        _realization_medians(results, "a"), _realization_medians(results, "b")
    )
    assert floor == pytest.approx(1 / math.comb(9, 3)) == row["p_floor"]
    assert row["p_value"] == pytest.approx(brute, abs=1e-15)
    assert math.isnan(row["p_t"])
    if shift == 1.0:  # every run of a far above every run of b: the floor, 1/84, reached
        assert row["p_value"] == pytest.approx(1 / 84) and row["verdict"] == "significant"
    else:
        assert row["verdict"] in ("significant", "not significant")


@pytest.mark.parametrize("shift", [-0.01, 0.005, 1.0])
def test_paired_realization_row_is_the_sign_flip_test_of_shared_realizations(shift):
    results = two_model_results(shift, seed=8)
    c = Comparison("t", "delta_phi", "a", R, "b", R, paired=True)
    rows = comparisons.comparison_rows(results, [c])
    row = rows[-1]
    assert row["statistic"] == FLIP and (row["n_a"], row["n_b"]) == (3, 3)  # runs 0-2 in both
    d = _realization_medians(results, "a") - _realization_medians(results, "b")[:3]
    patterns = list(itertools.product((1, -1), repeat=3))
    brute = np.mean([np.dot(s, d) >= d.sum() - 1e-12 for s in patterns])
    assert row["p_value"] == pytest.approx(brute, abs=1e-15) and row["p_floor"] == 0.125
    expected_t = scipy.stats.ttest_1samp(d, 0.0, alternative="greater").pvalue
    assert row["p_t"] == pytest.approx(expected_t, rel=1e-12)
    # 3 pairs can never give P below 2^-3 = 0.125: undetermined, whatever the data.
    assert row["verdict"] == "undetermined (floor 0.125)"
    if shift == 1.0:
        assert row["p_value"] == 0.125


def test_real_against_redshift_pairs_per_realization_never_slice_by_slice():
    results = synthetic_results(realizations=3)
    c = Comparison("2", "delta_phi", "low", R, "low", S, paired=True)
    rows = comparisons.comparison_rows(results, [c])
    assert [r["statistic"] for r in rows] == ["wilcoxon", "ks", FLIP]
    assert not comparisons.pairs_slices(c)
    assert comparisons.pairs_slices(
        Comparison("1", "delta_phi", "high", R, "high_biased", R, None, True)
    )


def test_one_realization_gives_no_verdict():
    results = two_model_results(1.0, realizations=(("a", 1), ("b", 1)))
    for paired, test in ((False, RANK), (True, FLIP)):
        c = Comparison("t", "delta_phi", "a", R, "b", R, paired=paired)
        row = comparisons.comparison_rows(results, [c])[-1]
        assert row["statistic"] == test and (row["n_a"], row["n_b"]) == (1, 1)
        assert row["verdict"] == "no verdict (one realization)"
        assert row["p_floor"] == 0.5  # 1/C(2, 1) and 2^-1
