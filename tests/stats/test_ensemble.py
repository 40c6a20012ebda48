"""Tests between ensembles and errors of medians, against brute-force definitions
and scipy on fixed samples."""

import itertools
import math
import warnings

import numpy as np
import pytest
from scipy import stats

from bullseye import (
    BullseyeError,
    block_median_error,
    block_test,
    ensemble_median,
    ks_two_sample,
    signed_rank,
    wilcoxon_rank_sum,
)


def test_ensemble_median_definition():
    values = np.random.default_rng(1).standard_normal(400)
    values[::50] = np.nan
    median, lo, hi, error = ensemble_median(values)
    kept = values[~np.isnan(values)]
    assert median == np.median(kept)
    assert (lo, hi) == tuple(np.percentile(kept, [16, 84]))
    assert error == pytest.approx(0.5 * (hi - lo) / math.sqrt(kept.size), rel=1e-14)


def test_block_median_error():
    rng = np.random.default_rng(2)
    # Slices within a block identical: only the blocks' scatter counts, and the
    # bootstrap median of 40 independent unit Gaussians scatters by about
    # sqrt(pi / 2) / sqrt(40) = 0.198; 20% covers the bootstrap's own spread.
    block_values = rng.standard_normal(40)
    values = np.repeat(block_values, 5)
    blocks = np.repeat(np.arange(40), 5)
    error = block_median_error(values, blocks, n_resamples=4000, seed=3)
    assert error == pytest.approx(math.sqrt(math.pi / 2 / 40), rel=0.2)
    # The slice-count formula would claim sqrt(5) less: correlated slices are not data.
    naive = ensemble_median(values)[3]
    assert error > 1.5 * naive
    assert block_median_error(values, blocks, seed=3) == block_median_error(values, blocks, seed=3)
    assert block_median_error(np.ones(6), [0, 0, 1, 1, 2, 2]) == 0.0
    with pytest.raises(BullseyeError):
        block_median_error(values, blocks[:-1])


def test_block_median_error_equals_the_loop_over_resamples():
    # The vectorised bootstrap (padded blocks, one draw, a sort-based nanmedian) against
    # its definition: one resample at a time, the chosen blocks' rows concatenated, one
    # nanmedian each. Unequal blocks, NaNs, an all-NaN column: the same bits.
    rng = np.random.default_rng(8)
    values = rng.standard_normal((90, 4))
    values[rng.random(values.shape) < 0.2] = np.nan
    values[:, 3] = np.nan
    values[::7, 3] = 1.0
    blocks = rng.choice(["a", "b", "c", "d", "e"], 90)
    labels = np.unique(blocks)
    members = [np.flatnonzero(blocks == label) for label in labels]
    draw = np.random.default_rng(4)
    medians = []
    for _ in range(300):
        rows = np.concatenate([members[c] for c in draw.integers(0, labels.size, labels.size)])
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            medians.append(np.nanmedian(values[rows], axis=0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        expected = np.nanstd(np.asarray(medians), axis=0, ddof=1)
        measured = block_median_error(values, blocks, n_resamples=300, seed=4)
    assert np.array_equal(measured, expected, equal_nan=True)
    assert np.isfinite(measured).all()


def _u_and_normal_p(a, b):
    """Mann-Whitney U of a over b by counting pairs, and its one-sided normal
    P with tie-corrected variance and continuity correction (Lehmann 1975)."""
    u = sum(1.0 if x > y else 0.5 if x == y else 0.0 for x in a for y in b)
    n, m = len(a), len(b)
    pooled = np.concatenate([a, b])
    _, ties = np.unique(pooled, return_counts=True)
    big_n = n + m
    variance = n * m / 12 * ((big_n + 1) - np.sum(ties**3 - ties) / (big_n * (big_n - 1)))
    z = (u - n * m / 2 - 0.5) / math.sqrt(variance)
    return u, stats.norm.sf(z)


def test_wilcoxon_rank_sum_against_its_definition_and_direction():
    rng = np.random.default_rng(4)
    a = np.round(rng.normal(0.3, 1, 60), 1)  # rounded: ties, so the tie correction matters
    b = np.round(rng.normal(0.0, 1, 45), 1)
    _, p = _u_and_normal_p(a, b)
    assert wilcoxon_rank_sum(a, b) == pytest.approx(p, rel=1e-10)
    assert wilcoxon_rank_sum(a, b) == stats.mannwhitneyu(a, b, alternative="greater").pvalue
    # Small P means the first sample is greater; swapping gives the complement-ish.
    assert wilcoxon_rank_sum(a + 2, b) < 1e-7
    assert wilcoxon_rank_sum(b, a + 2) > 1 - 1e-7
    assert wilcoxon_rank_sum(np.append(a, np.nan), b) == wilcoxon_rank_sum(a, b)
    with pytest.raises(BullseyeError):
        wilcoxon_rank_sum([np.nan], b)


def test_ks_against_the_empirical_distributions():
    rng = np.random.default_rng(5)
    a, b = rng.normal(0, 1, 50), rng.normal(0.5, 1, 70)
    grid = np.concatenate([a, b])
    d = np.max(np.abs((a[:, None] <= grid).mean(0) - (b[:, None] <= grid).mean(0)))
    result = stats.ks_2samp(a, b)
    assert result.statistic == pytest.approx(d, rel=1e-14)
    assert ks_two_sample(a, b) == result.pvalue
    assert ks_two_sample(a, a + 10) < 1e-7
    assert ks_two_sample(a, a) == 1.0


def test_signed_rank_direction_and_pairs():
    rng = np.random.default_rng(6)
    b = rng.standard_normal(80)
    a = b + rng.normal(0.2, 0.3, 80)
    assert signed_rank(a, b) == stats.wilcoxon(a, b, alternative="greater").pvalue
    assert signed_rank(a, b) < 1e-4 < 0.99 < signed_rank(b, a)
    # Pairing matters: the shift is small next to the spread of b, so the
    # unpaired test sees far less.
    assert wilcoxon_rank_sum(a, b) > 100 * signed_rank(a, b)
    a_missing = a.copy()
    a_missing[3] = np.nan
    assert signed_rank(a_missing, b) == signed_rank(np.delete(a, 3), np.delete(b, 3))
    with pytest.raises(BullseyeError):
        signed_rank(a, b[:-1])


def test_block_test_floor_and_exact_enumeration():
    rng = np.random.default_rng(7)
    # 3 boxes of 64 slices per model, totally separated: the slice-level test is
    # vanishingly small, the honest block-level one stops at its floor 1/C(6,3).
    a_blocks = np.repeat([0, 1, 2], 64)
    b_blocks = np.repeat([10, 11, 12], 64)
    a = rng.normal(1.0, 0.1, 192) + np.repeat(rng.normal(0, 0.05, 3), 64)
    b = rng.normal(0.0, 0.1, 192)
    result = block_test(a, a_blocks, b, b_blocks)
    assert wilcoxon_rank_sum(a, b) < 1e-30
    assert result["p_floor"] == 1 / math.comb(6, 3) == 0.05
    assert result["p_value"] == 0.05
    assert result["p_welch"] < 1e-3
    assert result["n_blocks_a"] == result["n_blocks_b"] == 3
    # The exact enumeration equals scipy's exact distribution without ties.
    x, y = rng.standard_normal(5), rng.standard_normal(6)
    enumerated = block_test(x, np.arange(5), y, np.arange(6))["p_value"]
    exact = stats.mannwhitneyu(x, y, alternative="greater", method="exact").pvalue
    assert enumerated == pytest.approx(exact, rel=1e-12)
    # ... and counts splits by brute force with a tie.
    x, y = np.array([1.0, 2.0, 3.0]), np.array([2.0, 0.0])
    pooled = np.concatenate([x, y])

    def u(first, second):
        return sum((p > q) + 0.5 * (p == q) for p in first for q in second)

    splits = list(itertools.combinations(range(5), 3))
    brute = np.mean([u(pooled[list(c)], np.delete(pooled, list(c))) >= u(x, y) for c in splits])
    assert block_test(x, np.arange(3), y, np.arange(2))["p_value"] == pytest.approx(brute)
