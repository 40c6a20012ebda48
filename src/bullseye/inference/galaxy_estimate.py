"""Posteriors of the galaxy calibration: f, f sigma8, Omega_m, sigma8 and b (issue 26).

The posterior over every parameter of a :class:`~.galaxy_calibration.Calibration` (the
cosmology and the family's tracer parameters, flat priors) is drawn by seeded adaptive
importance sampling (:mod:`bullseye.stats.importance_sampler`), many data sets at once:
from the prior first, then from Gaussians fitted to the weighted draws of a likelihood
tempered from 0 to 1 (so a narrow posterior is found from the prior). An ensemble MCMC
of 300 moves (0.8's sampler, kept in :mod:`bullseye.stats.ensemble_sampler`) gave widths
30-40% too small here. The
outputs are functions of the samples: Omega_m, sigma8, f = dlnD/dlna at a = 1 in a flat
background (:func:`~.training.flat_growth_rate`), f sigma8, and b_eff = P_tm / P_mm of the
sampled tracers (the calibration's bias emulator). Each is marginalised by a smooth
density estimate (:mod:`bullseye.stats.sample_marginals`), reflected at the bounds the prior
gives it, with 68% and 95% equal-tailed intervals and a prior-edge flag.
"""

from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from .._errors import BullseyeError
from ..stats.importance_sampler import importance_sample, resample
from ..stats.sample_marginals import marginal
from .training import flat_growth_rate

#: The reported outputs, their units.
OUTPUTS = {
    "f": "dimensionless, a = 1",
    "f_sigma8": "dimensionless, a = 1",
    "omega_m": "dimensionless, a = 1",
    "sigma8": "linear rms of the mass in 8 Mpc/h spheres, a = 1",
    "b_eff": "dimensionless: P_tm / P_mm",
}
#: Sampler settings: importance draws per stage and data set, refits once the tempering
#: reaches the likelihood itself, samples kept (resampled) for the marginals.
DRAWS = 4096
STAGES = 2
KEPT = 800


@dataclass(frozen=True)
class Estimate:
    """One data set's posterior: thinned samples and a smooth marginal of each output.

    Attributes
    ----------
    samples : dict of str to ndarray
        :data:`OUTPUTS` at :data:`KEPT` posterior samples.
    marginals : dict of str to Marginal
    ess : float
        The effective sample size of the importance weights (of :data:`DRAWS`).
    """

    samples: dict
    marginals: dict
    ess: float

    def cdf(self, name, value):
        """The marginal posterior CDF of output ``name`` at ``value`` (e.g. a known truth)."""
        return self.marginals[name].cdf(value)

    def summary(self):
        """Per output: mean, std, 68% and 95% bounds, edge flag (the outputs' units)."""
        rows = {}
        for name, m in self.marginals.items():
            x = self.samples[name]
            lo68, hi68 = m.interval(0.68)
            lo95, hi95 = m.interval(0.95)
            rows[name] = {
                "mean": float(np.mean(x)),
                "std": float(np.std(x, ddof=1)),
                "lo68": lo68,
                "hi68": hi68,
                "lo95": lo95,
                "hi95": hi95,
                "edge": m.edge(),
            }
        return rows


def outputs_of(calibration, unit, number_density=None):
    """:data:`OUTPUTS` at unit-cube parameters (..., D), each of shape (...); b_eff at the
    data's n_g (tracers per (Mpc/h)^3, shape a prefix of (...)) where it is an input."""
    theta = calibration.from_unit(unit)
    omega_m, sigma8 = theta[..., 0], theta[..., 1]
    f = flat_growth_rate(omega_m)
    return {
        "f": f,
        "f_sigma8": f * sigma8,
        "omega_m": omega_m,
        "sigma8": sigma8,
        "b_eff": calibration.effective_bias(unit, number_density),
    }


def output_bounds(calibration):
    """Hard bounds the flat prior gives each output (None: unbounded)."""
    om, s8 = calibration.prior["omega_m"], calibration.prior["sigma8"]
    f = tuple(float(v) for v in flat_growth_rate(np.array(om)))
    return {
        "f": f,
        "f_sigma8": (None, None),
        "omega_m": tuple(om),
        "sigma8": tuple(s8),
        "b_eff": (None, None),
    }


def _sample(calibration, data, density, volume, seed):
    """Weighted posterior draws (N, M, D) of each data set, their weights and ESS
    (adaptive tempering from the prior finds a narrow posterior too)."""

    def log_prob(unit, sets):
        return calibration.log_posterior(unit, data[sets], density[sets], volume[sets])

    dim = len(calibration.parameter_names)
    x, w, ess, _ = importance_sample(log_prob, len(data), dim, seed, DRAWS, STAGES)
    return x, w, ess


def estimate_compressed(calibration, data, number_density, volume_factor, seed):
    """Posteriors of N compressed data sets, sampled together.

    Parameters
    ----------
    calibration : Calibration
    data : array, (N, k)
        Compressed summaries.
    number_density : array, (N,)
        Tracers per (Mpc/h)^3.
    volume_factor : array, (N,)
        Each data set's volume over one design box's.
    seed : int
        Data set i's walkers and moves use the streams (seed, i, ...): its posterior does
        not depend on the batch.

    Returns
    -------
    list of Estimate
    """
    data = np.atleast_2d(np.asarray(data, dtype=np.float64))
    density = np.broadcast_to(np.asarray(number_density, dtype=np.float64), len(data))
    volume = np.broadcast_to(np.asarray(volume_factor, dtype=np.float64), len(data))
    if np.any(~np.isfinite(volume)) or np.any(volume <= 0):
        raise BullseyeError("estimate: the volume factor must be positive")

    # one thread: the batched linear algebra is small-matrix work, which BLAS threads
    # on a shared machine slow tenfold, and the same numbers whatever the thread count
    with threadpool_limits(1):
        x, weights, ess = _sample(calibration, data, density, volume, seed)
        outputs = outputs_of(calibration, resample(x, weights, KEPT, seed), density)
    bounds = output_bounds(calibration)
    estimates = []
    for i in range(len(data)):
        samples = {k: v[i] for k, v in outputs.items()}
        marginals = {k: marginal(v, bounds[k]) for k, v in samples.items()}
        estimates.append(Estimate(samples, marginals, float(ess[i])))
    return estimates


def estimate(calibration, values, number_density, volume, seed, family, slicing_rule):
    """Posteriors of N data sets of raw summaries, after the setup check.

    Parameters
    ----------
    calibration : Calibration
    values : array, (N, d)
        Summary vectors (the calibration's components, in its units).
    number_density : array, (N,)
        Tracers per (Mpc/h)^3.
    volume : array, (N,)
        Each data set's volume, (Mpc/h)^3.
    seed : int
    family, slicing_rule : str
        The data's tracer family and slicing rule (checked against the setup).

    Returns
    -------
    list of Estimate
    """
    values = np.atleast_2d(np.asarray(values, dtype=np.float64))
    if values.shape[1] != len(calibration.compression.center):
        raise BullseyeError(
            f"estimate: {values.shape[1]} summary components; the calibration has "
            f"{len(calibration.compression.center)}"
        )
    calibration.check(family, slicing_rule, number_density)
    factor = np.asarray(volume, dtype=np.float64) / calibration.setup.box_volume
    data = calibration.compression.apply(values)
    return estimate_compressed(calibration, data, number_density, factor, seed)


def precision_table(calibration, truth, number_densities, volumes, seed):
    """68% half widths of f, f sigma8 and Omega_m at ``truth`` for each n_g and volume.

    The data are the emulator's mean at ``truth`` (noise-free, so the widths are those
    of a typical data set, not of one draw); the emulator's error stays in the
    likelihood. ``volumes`` in (Mpc/h)^3, ``number_densities`` in tracers per (Mpc/h)^3.

    Returns
    -------
    list of dict
        One row per (n_g, volume): ``number_density``, ``volume``, ``sigma_f``,
        ``sigma_f_sigma8``, ``sigma_omega_m``.
    """
    pairs = [(n, v) for n in number_densities for v in volumes]
    density = np.array([p[0] for p in pairs], dtype=np.float64)
    unit = np.repeat(calibration.to_unit(np.atleast_2d(truth)), len(pairs), axis=0)
    data, _ = calibration.predict(unit, density)
    factor = np.array([p[1] for p in pairs], dtype=np.float64) / calibration.setup.box_volume
    rows = []
    for (n_g, volume), e in zip(
        pairs, estimate_compressed(calibration, data, density, factor, seed), strict=True
    ):
        s = e.summary()
        half = {k: 0.5 * (s[k]["hi68"] - s[k]["lo68"]) for k in ("f", "f_sigma8", "omega_m")}
        rows.append(
            {"number_density": n_g, "volume": volume}
            | {f"sigma_{k}": value for k, value in half.items()}
        )
    return rows
