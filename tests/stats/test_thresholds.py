"""Filling-factor thresholds: exact counts above, midway values, bad input."""

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.stats.thresholds import filling_factor_threshold, filling_factor_thresholds


@pytest.mark.parametrize("phi", [0.01, 0.1, 0.15, 0.5, 0.9])
def test_threshold_gives_requested_filling_factor_exactly(phi):
    field = np.random.default_rng(1).normal(size=(64, 64))
    t = filling_factor_threshold(field, phi)
    assert np.count_nonzero(field > t) == round(phi * field.size)


def test_threshold_is_midway_between_sorted_values():
    field = np.array([[5.0, 1.0], [3.0, 2.0]])
    # phi = 0.5 keeps the 2 largest (5, 3) above: midway between 3 and 2.
    assert filling_factor_threshold(field, 0.5) == 2.5


def test_vectorised_thresholds_match_single():
    field = np.random.default_rng(2).normal(size=(32, 32))
    phis = np.linspace(0.01, 0.5, 50)
    many = filling_factor_thresholds(field, phis)
    assert many.shape == phis.shape
    assert np.array_equal(many, [filling_factor_threshold(field, p) for p in phis])


@pytest.mark.parametrize("phi", [0.0, 1.0, -0.1, float("nan")])
def test_threshold_rejects_bad_filling_factor(phi):
    with pytest.raises(BullseyeError):
        filling_factor_threshold(np.zeros((4, 4)), phi)
