"""The ensemble sampler against a correlated Gaussian it must reproduce."""

import numpy as np
import pytest

from bullseye._errors import BullseyeError
from bullseye.stats.ensemble_sampler import sample_ensemble

COV = np.array([[1.0, 0.9, 0.0], [0.9, 1.0, 0.0], [0.0, 0.0, 0.01]])
MEAN = np.array([1.0, -2.0, 0.5])


def _log_prob(x):
    r = x - MEAN
    return -0.5 * np.einsum("...i,ij,...j->...", r, np.linalg.inv(COV), r)


def test_reproduces_a_correlated_gaussian():
    start = MEAN + 0.1 * np.random.default_rng(0).normal(size=(2, 16, 3))
    samples, acceptance = sample_ensemble(_log_prob, start, 3000, seed=4)
    x = samples[:, 500:].reshape(-1, 3)
    # 2 x 16 x 2500 draws with autocorrelation ~50 moves: ~1600 independent ones, so
    # the mean to 0.025 sigma and covariances to ~4% (1 sigma); tolerances ~4 sigma
    assert np.allclose(x.mean(axis=0), MEAN, atol=0.1 * np.sqrt(np.diag(COV)))
    assert np.allclose(np.cov(x.T), COV, rtol=0.15, atol=0.01)
    assert np.all((acceptance > 0.2) & (acceptance < 0.9))


def test_a_chain_does_not_depend_on_its_batch():
    start = MEAN + 0.1 * np.random.default_rng(0).normal(size=(3, 8, 3))
    both, _ = sample_ensemble(_log_prob, start, 50, seed=1)
    first, _ = sample_ensemble(_log_prob, start[:1], 50, seed=1)
    assert np.array_equal(both[0], first[0])


def test_bad_starts_are_one_line():
    with pytest.raises(BullseyeError, match="walkers"):
        sample_ensemble(_log_prob, np.zeros((1, 5, 3)), 5, seed=0)
    bad = np.zeros((1, 6, 3))
    with pytest.raises(BullseyeError, match="finite"):
        sample_ensemble(lambda x: np.full(x.shape[:2], -np.inf), bad, 5, seed=0)
