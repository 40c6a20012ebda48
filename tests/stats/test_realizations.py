"""Realization-level tests and errors against brute-force enumeration, their exact
floors, and the coverage of the error bar on ensembles with correlated slices."""

import itertools
import math

import numpy as np
import pytest
import scipy.stats

from bullseye import BullseyeError
from bullseye.stats.ensemble import block_median_error, ensemble_median
from bullseye.stats.realizations import (
    rank_test_realizations,
    realization_error,
    realization_medians,
    sign_flip_test,
    verdict,
)


def test_realization_medians_per_run_without_nans():
    values = np.array([1.0, 2.0, 9.0, np.nan, 4.0, 6.0, np.nan])
    runs = np.array([0, 0, 0, 1, 1, 1, 2])
    labels, medians = realization_medians(values, runs)
    assert labels.tolist() == [0, 1]  # run 2 has no finite value
    assert medians.tolist() == [2.0, 5.0]


def _u(a, b):
    return sum((p > q) + 0.5 * (p == q) for p in a for q in b)


@pytest.mark.parametrize("m_a, m_b", [(3, 3), (2, 4), (4, 3)])
def test_rank_test_equals_enumeration_of_every_split(m_a, m_b):
    rng = np.random.default_rng(m_a * 10 + m_b)
    a = np.round(rng.normal(0.3, 1, m_a), 1)  # rounded: ties happen
    b = np.round(rng.normal(0, 1, m_b), 1)
    pooled = np.concatenate([a, b])
    observed = _u(a, b)
    splits = list(itertools.combinations(range(pooled.size), m_a))
    brute = np.mean(
        [_u(pooled[list(c)], np.delete(pooled, list(c))) >= observed - 1e-12 for c in splits]
    )
    result = rank_test_realizations(a, b)
    assert result["p_value"] == pytest.approx(brute, abs=1e-15)
    assert result["p_floor"] == 1 / len(splits)


@pytest.mark.parametrize("m, floor", [(3, 0.05), (7, 1 / 3432)])
def test_rank_test_floor_is_exact_and_reached(m, floor):
    result = rank_test_realizations(np.arange(m) + 100.0, np.arange(m))
    assert result["p_floor"] == pytest.approx(floor, rel=1e-15)
    assert result["p_value"] == pytest.approx(floor, rel=1e-15)  # a beats b in every pair


def test_sign_flip_equals_enumeration_and_floor():
    rng = np.random.default_rng(3)
    d = rng.normal(0.2, 1.0, 6)
    brute = np.mean([np.dot(s, d) >= d.sum() - 1e-12 for s in itertools.product((1, -1), repeat=6)])
    result = sign_flip_test(d)
    assert result["p_value"] == pytest.approx(brute, abs=1e-15)
    assert result["p_floor"] == 2.0**-6
    assert result["p_t"] == pytest.approx(
        scipy.stats.ttest_1samp(d, 0.0, alternative="greater").pvalue
    )
    all_positive = sign_flip_test([0.1, 0.3, 0.2])
    assert all_positive["p_value"] == all_positive["p_floor"] == 0.125
    assert sign_flip_test([-0.1, -0.3, -0.2])["p_value"] == 1.0


def test_rank_sum_counting_equals_enumeration_with_ties_and_scales_past_it():
    from bullseye.stats.ensemble import _exact_rank_sum

    rng = np.random.default_rng(11)
    for m_a, m_b in ((3, 3), (4, 6), (7, 5)):
        a = np.round(rng.normal(0.3, 1.0, m_a), 1)  # rounded: ties across the samples
        b = np.round(rng.normal(0.0, 1.0, m_b), 1)
        ours = rank_test_realizations(a, b)["p_value"]
        assert ours == pytest.approx(_exact_rank_sum(a, b), abs=1e-14)
    # 12 against 12: C(24, 12) = 2704156 splits; complete separation reaches the floor
    far = rank_test_realizations(np.arange(12) + 100.0, np.arange(12.0))
    assert far["p_value"] == pytest.approx(far["p_floor"], rel=1e-12)
    assert far["p_floor"] == 1 / math.comb(24, 12)
    # and the P of no shift at all is the null's upper tail, P(R_a >= E[R_a]) > 1/2
    same = rank_test_realizations(np.arange(0.0, 24.0, 2), np.arange(1.0, 24.0, 2))
    assert 0.5 < same["p_value"] < 0.7


def test_bad_input_is_one_line():
    with pytest.raises(BullseyeError, match="missing"):
        sign_flip_test([0.1, np.nan])
    with pytest.raises(BullseyeError, match="no realizations"):
        rank_test_realizations([], [1.0])
    with pytest.raises(BullseyeError, match="too many"):
        sign_flip_test(np.ones(25))


def test_error_methods_by_number_of_realizations():
    rng = np.random.default_rng(4)
    one = realization_error(rng.normal(size=30), np.zeros(30))
    assert one["method"] == "none" and math.isnan(one["error"]) and math.isnan(one["lo68"])
    runs = np.repeat(np.arange(3), 20)
    values = rng.normal(size=60) + np.repeat([0.0, 0.5, 1.0], 20)
    three = realization_error(values, runs)
    _, medians = realization_medians(values, runs)
    assert three["method"] == "student_t"
    assert three["error"] == pytest.approx(np.std(medians, ddof=1) / math.sqrt(3))
    half = scipy.stats.t.ppf(0.84, 2) * three["error"]
    assert three["hi68"] - three["lo68"] == pytest.approx(2 * half)
    runs = np.repeat(np.arange(6), 10)
    values = rng.normal(size=60)
    six = realization_error(values, runs, n_resamples=400, seed=1)
    assert six["method"] == "bootstrap"
    assert six["error"] == block_median_error(values, runs, 400, 1)
    assert six["hi68"] - six["lo68"] == pytest.approx(2 * six["error"])


def _correlated_ensemble(rng, m, n_slices, offset_sigma):
    """Slices that share their realization's offset: correlated within a run, as slices of
    one box are; the true median of the ensemble's population is 0."""
    offsets = rng.normal(0.0, offset_sigma, m)
    return (rng.normal(size=(m, n_slices)) + offsets[:, None]).ravel(), np.repeat(
        np.arange(m), n_slices
    )


@pytest.mark.parametrize("m", [3, 6])
def test_error_bar_covers_the_truth_for_correlated_slices(m):
    # 300 independent studies; the 68% interval must cover the true median (0) about 68%
    # of the time: 204 +- 8 (binomial sigma), so [180, 228] is a 3-sigma band. The
    # paper's interval / sqrt(n), which treats the slices as independent, covers far
    # less: the realization offsets (sigma 0.5) dominate the scatter of the median.
    rng = np.random.default_rng(10 + m)
    covered, covered_paper = 0, 0
    for _ in range(300):
        values, runs = _correlated_ensemble(rng, m, 40, 0.5)
        row = realization_error(values, runs, n_resamples=300, seed=0)
        covered += row["lo68"] <= 0.0 <= row["hi68"]
        median, _, _, paper_error = ensemble_median(values)
        covered_paper += abs(median) <= paper_error
    # The bootstrap over few realizations is known to undercover somewhat (it has m - 1
    # effective degrees of freedom and no t correction): allow it a wider low side.
    low = 180 if m == 3 else 150
    assert low <= covered <= 228, covered
    assert covered_paper < 130, covered_paper


def test_verdict_never_disagrees_below_the_floor():
    assert verdict(0.05, 0.05) == "undetermined (floor 0.05)"  # 3 realizations a side
    assert verdict(0.01, 1 / 3432) == "significant"
    assert verdict(0.2, 1 / 3432) == "not significant"
    assert verdict(math.nan, 0.001).startswith("undetermined")
    assert verdict(0.125, 0.125) == "undetermined (floor 0.125)"  # m = 3 paired
