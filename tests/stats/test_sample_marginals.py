"""Smooth marginals against analytic quantiles, with and without a prior bound."""

import numpy as np
from scipy import stats

from bullseye.stats.sample_marginals import marginal


def test_normal_intervals_and_cdf():
    x = np.random.default_rng(0).normal(2.0, 0.5, 4000)
    m = marginal(x)
    lo, hi = m.interval(0.68)
    # 4000 samples: a quantile to ~0.02 sigma; the KDE's smoothing widens by ~1% (Scott)
    # the 16% and 84% points of N(2, 0.5): 2 -+ 0.9945 * 0.5
    assert abs(lo - (2.0 - 0.9945 * 0.5)) < 0.03 and abs(hi - (2.0 + 0.9945 * 0.5)) < 0.03
    assert abs(m.cdf(2.5) - stats.norm.cdf(1.0)) < 0.02
    assert np.isclose(np.trapezoid(m.density, m.grid), 1.0, atol=1e-3)
    assert m.edge() == ""


def test_reflection_keeps_the_mass_inside_a_bound():
    x = np.random.default_rng(1).uniform(0.0, 1.0, 4000)
    m = marginal(x, bounds=(0.0, 1.0))
    assert m.grid[0] == 0.0 and m.grid[-1] == 1.0
    # uniform: the CDF is the identity; without reflection it would read 0.03 low at 0.1
    assert abs(m.cdf(0.1) - 0.1) < 0.02 and abs(m.cdf(0.5) - 0.5) < 0.02


def test_a_posterior_piled_at_an_edge_is_flagged():
    x = np.abs(np.random.default_rng(2).normal(0.0, 0.02, 2000)) + 0.15
    assert marginal(x, bounds=(0.15, 1.0)).edge() == "lower"
    assert marginal(1.15 - x, bounds=(0.15, 1.0)).edge() == "upper"
