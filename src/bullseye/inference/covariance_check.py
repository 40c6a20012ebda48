"""The calibration's covariance and mean against many seeds at fixed points (issue 26).

The covariance role of the design (:mod:`.design`) puts ``covariance_seeds`` (30) boxes at
each of two cosmologies, each box with HOD draws at the prior's centre at two n_g. Their
scatter is the covariance of one box's summaries there, which the calibration models from
leave-box-out residuals over the whole design (:class:`bullseye.stats.box_noise.VaryingNoise`:
log-linear variances over the parameters and n_g, a fixed correlation); their mean, over 30
boxes' worth of volume, is what the emulator predicts, with its own error. For each
(point, n_g), in the calibration's compressed components:

- ``variance_ratio``: sample variance over modelled variance, per component; a sample of
  n seeds has relative noise sqrt(2 / (n - 1)) (Gaussian);
- ``chi2_per_dof``: the mean of (y - ybar)^T C^-1 (y - ybar) n / ((n - 1) k) over the seeds,
  1 for a right C, noise sqrt(2 / ((n - 1) k)) (the deviations of n draws about their mean);
- ``mean_z``: (ybar - emulated mean) / sqrt(emulator variance + diag C / n), per component.
"""

import numpy as np

from .._errors import BullseyeError
from .galaxy_bundle import select_components, set_columns


def check_point(cal, rows):
    """The criteria of the module docstring for the rows of one point and one n_g."""
    n = len(rows.box)
    if n < 3:
        raise BullseyeError("covariance check: needs at least 3 seeds at a point")
    y = cal.compression.apply(rows.values)
    n_g = float(np.mean(rows.number_density))
    theta = rows.parameters(cal.parameter_names[2:]).mean(axis=0, keepdims=True)
    unit = cal.to_unit(theta)
    model = cal.noise_covariance(unit, np.array([n_g]))[0]
    sample = np.atleast_2d(np.cov(y, rowvar=False, ddof=1))
    k = y.shape[1]
    deviations = y - y.mean(axis=0)
    white = np.linalg.solve(np.linalg.cholesky(model), deviations.T)
    chi2 = float(np.sum(white**2) / ((n - 1) * k))
    mean, variance = cal.predict(unit, np.array([n_g]))
    z = (y.mean(axis=0) - mean[0]) / np.sqrt(variance[0] + np.diag(model) / n)
    return {
        "omega_m": float(rows.omega_m[0]),
        "sigma8": float(rows.sigma8[0]),
        "number_density": n_g,
        "seeds": n,
        "components": k,
        "variance_ratio": (np.diag(sample) / np.diag(model)).tolist(),
        "variance_ratio_noise": float(np.sqrt(2.0 / (n - 1))),
        "chi2_per_dof": chi2,
        "chi2_noise": float(np.sqrt(2.0 / ((n - 1) * k))),
        "mean_z": z.tolist(),
    }


def covariance_check(bundle, training, statistic_set, family="hod"):
    """One :func:`check_point` result per (cosmology, n_g) of the covariance rows."""
    cal = bundle.get(family, statistic_set)
    part = select_components(training, set_columns(training.names, statistic_set))
    part = part.rows(np.asarray(part.family) == family)
    if len(part.box) == 0:
        raise BullseyeError(f"covariance check: no {family} rows")
    keys = np.round(np.column_stack([part.omega_m, part.sigma8, np.log10(part.number_density)]), 1)
    results = []
    for key in np.unique(keys, axis=0):
        mask = np.all(keys == key, axis=1)
        results.append(check_point(cal, part.rows(mask)))
    return results
