"""Adaptive importance sampling against posteriors whose moments are known."""

import numpy as np
from scipy import stats

from bullseye.stats.importance_sampler import importance_sample, resample, weighted_moments

MEAN = np.array([0.3, 0.6, 0.5])
SD = np.array([0.05, 0.1, 0.3])


def _gaussian(mean, sd, calls=None):
    def log_target(x, sets):
        if calls is not None:
            calls.extend(sets.tolist())
        m, s = mean[sets][:, None, :], sd[sets][:, None, :]
        inside = np.all((x >= 0) & (x <= 1), axis=-1)
        return np.where(inside, -0.5 * np.sum(((x - m) / s) ** 2, axis=-1), -np.inf)

    return log_target


def _truncated_moments(mean, sd):
    a, b = (0 - mean) / sd, (1 - mean) / sd
    return stats.truncnorm.mean(a, b, mean, sd), stats.truncnorm.std(a, b, mean, sd)


def test_the_moments_of_truncated_gaussians_are_recovered():
    means = np.stack([MEAN, [0.02, 0.95, 0.5]])  # the second piled at two bounds
    sds = np.stack([SD, [0.05, 0.1, 2.0]])  # and flat in the last dimension
    x, w, ess, _ = importance_sample(_gaussian(means, sds), 2, 3, seed=1)
    assert np.all(ess > 1000)  # of 4096 draws
    mean, cov = weighted_moments(x, w)
    for i in range(2):
        want_mean, want_sd = _truncated_moments(means[i], sds[i])
        error = want_sd / np.sqrt(ess[i])  # Monte Carlo error of a weighted mean
        assert np.all(np.abs(mean[i] - want_mean) < 5 * error), (mean[i], want_mean)
        assert np.allclose(np.sqrt(np.diag(cov[i])), want_sd, rtol=0.08)
    # unweighted, the draws are the proposal's: wider than the posterior, and off
    assert np.sqrt(np.var(x[0, :, 0])) > 1.1 * SD[0]


def test_a_narrow_posterior_is_reached_from_the_prior_and_from_a_start():
    # 1e-7 of the prior's volume: a prior draw's weights alone would leave ~0 effective
    # draws; the tempering walks down to it
    narrow = (np.array([[0.7, 0.2, 0.4]]), np.array([[0.002, 0.004, 0.003]]))
    start = (narrow[0], np.diag(narrow[1][0] ** 2 * 4)[None])
    for begin in (None, start):
        x, w, ess, _ = importance_sample(_gaussian(*narrow), 1, 3, seed=2, start=begin)
        assert ess[0] > 1000
        mean, cov = weighted_moments(x, w)
        assert np.all(np.abs(mean[0] - narrow[0][0]) < 5 * narrow[1][0] / np.sqrt(ess[0]))
        assert np.allclose(np.sqrt(np.diag(cov[0])), narrow[1][0], rtol=0.08)


def test_sets_are_independent_of_the_batch():
    narrow = (np.array([[0.7, 0.2, 0.4]]), np.array([[0.002, 0.004, 0.003]]))
    both = (np.vstack([MEAN, narrow[0]]), np.vstack([SD, narrow[1]]))
    alone = importance_sample(_gaussian(MEAN[None], SD[None]), 1, 3, seed=5)
    batch = importance_sample(_gaussian(*both), 2, 3, seed=5)
    assert np.array_equal(alone[0][0], batch[0][0]) and np.array_equal(alone[1][0], batch[1][0])


def test_a_set_that_is_done_costs_no_more_likelihoods():
    # the wide posterior is done stages before the narrow one: its draws are not evaluated
    # again while it waits (and its result is the one it has alone, above)
    narrow = (np.array([[0.7, 0.2, 0.4]]), np.array([[0.002, 0.004, 0.003]]))
    both = (np.vstack([MEAN, narrow[0]]), np.vstack([SD, narrow[1]]))
    calls, alone_calls = [], []
    importance_sample(_gaussian(*both, calls), 2, 3, seed=5)
    importance_sample(_gaussian(MEAN[None], SD[None], alone_calls), 1, 3, seed=5)
    assert calls.count(0) == len(alone_calls) < calls.count(1)


def test_systematic_resampling_keeps_the_weighted_mean():
    x = np.linspace(0, 1, 1000)[None, :, None]
    w = np.exp(-0.5 * ((x[..., 0] - 0.3) / 0.05) ** 2)
    w /= w.sum()
    drawn = resample(x, w, 800, seed=3)
    assert abs(drawn.mean() - float(np.sum(w * x[..., 0]))) < 0.005
