"""Smooth one-parameter marginals from posterior samples: density, CDF, intervals.

A Gaussian kernel density estimate (Scott's bandwidth, Scott 1992, eq. 6.42) on a fine
grid, with the kernel reflected at a hard prior bound so that no mass leaks past it
(Silverman 1986, sec. 2.10), integrated to a CDF by the trapezoid rule: intervals and
the CDF at a truth are read off that continuous CDF, never off binned grid points.
"""

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid

#: Grid points of a marginal.
GRID = 512
#: A posterior is flagged as piled at a prior edge when its 2.5% (97.5%) point lies within
#: this fraction of the prior range of the lower (upper) bound.
EDGE_FRACTION = 0.05


@dataclass(frozen=True)
class Marginal:
    """A smooth marginal: ``grid`` and ``density`` (units of the parameter, and 1/them)."""

    grid: np.ndarray
    density: np.ndarray
    cdf_values: np.ndarray
    bounds: tuple

    def quantile(self, q):
        """The parameter's value below which a fraction ``q`` of the posterior lies."""
        return np.interp(q, self.cdf_values, self.grid)

    def cdf(self, value):
        """The posterior's CDF at ``value``."""
        return float(np.interp(value, self.grid, self.cdf_values))

    def interval(self, level):
        """The equal-tailed interval holding ``level`` of the posterior."""
        return tuple(self.quantile([(1 - level) / 2, (1 + level) / 2]))

    def edge(self):
        """``lower``, ``upper`` or empty: a prior bound the posterior is piled against."""
        lo, hi = self.bounds
        if lo is None or hi is None:
            return ""
        span = EDGE_FRACTION * (hi - lo)
        low, high = self.interval(0.95)
        return "lower" if low - lo < span else "upper" if hi - high < span else ""


def marginal(samples, bounds=(None, None)):
    """The smooth marginal of 1-d ``samples``, reflected at the finite ``bounds``."""
    x = np.asarray(samples, dtype=np.float64).ravel()
    width = 1.06 * np.std(x) * len(x) ** -0.2
    width = width if width > 0 else 1e-12
    lo = bounds[0] if bounds[0] is not None else x.min() - 4 * width
    hi = bounds[1] if bounds[1] is not None else x.max() + 4 * width
    grid = np.linspace(lo, hi, GRID)
    centers = [x]
    if bounds[0] is not None:
        centers.append(2 * bounds[0] - x)
    if bounds[1] is not None:
        centers.append(2 * bounds[1] - x)
    density = np.zeros(GRID)
    for c in centers:
        density += np.exp(-0.5 * ((grid[:, None] - c[None, :]) / width) ** 2).sum(axis=1)
    cdf = cumulative_trapezoid(density, grid, initial=0.0)
    density /= cdf[-1]
    return Marginal(grid, density, cdf / cdf[-1], tuple(bounds))
