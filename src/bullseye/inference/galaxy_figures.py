"""Figures of the galaxy estimator: each model's marginal posteriors, the challenge's coverage.

- :func:`marginals_figure`: per output (f, f sigma8, Omega_m, b_eff) a panel, per model a
  band, one line per statistic set: each output's smooth marginal
  (:mod:`bullseye.stats.sample_marginals`), the truth dashed where known.
- :func:`challenge_coverage`: the held-out boxes' coverage at every level, from the
  posterior CDF at each truth, for :func:`.figures.coverage_figure`.
"""

import numpy as np

from .figures import band_figure

#: The panels, and their labels.
PANELS = {"f": "f", "f_sigma8": "f sigma8", "omega_m": "Omega_m", "b_eff": "b_eff"}
#: Levels of the coverage curve.
LEVELS = np.linspace(0.05, 0.95, 19)


def marginals_figure(estimates, truths):
    """The marginal posteriors of every model: a panel per output, a band per model, one
    line per statistic set (:func:`.figures.band_figure`).

    Parameters
    ----------
    estimates : dict of (str, str) to Estimate
        (model, statistic set) -> its :class:`~.galaxy_estimate.Estimate`.
    truths : dict of str to dict
        model -> {output: true value} (missing outputs: unknown).
    """
    bands = []
    for model in dict.fromkeys(m for m, _ in estimates):
        sets = [s for m, s in estimates if m == model]
        curves = {
            output: [
                (name, m.grid, m.density)
                for name in sets
                for m in [estimates[(model, name)].marginals[output]]
            ]
            for output in PANELS
        }
        bands.append((model, curves, truths.get(model, {})))
    return band_figure(bands, PANELS, "marginal posteriors, galaxy calibration (dashed: the truth)")


def challenge_coverage(cdfs, levels=LEVELS):
    """(levels, covered fractions, n) of truths whose CDF lies in each equal-tailed interval.

    A truth is inside the central interval of level L when |CDF - 1/2| <= L / 2.
    """
    cdfs = np.asarray(cdfs, dtype=np.float64)
    covered = np.array([np.mean(np.abs(cdfs - 0.5) <= level / 2) for level in levels])
    return levels, covered, len(cdfs)
