"""The covariance check against seeds drawn from the modelled covariance: chi^2/dof near 1,
near 2 when the seeds scatter with twice it, and mean z near 0."""

import numpy as np
from _galaxy import calibration

from bullseye.inference.covariance_check import check_point
from bullseye.inference.training import SYNTHETIC_FAMILIES, TrainingSet, synthetic_training_set


def _seeds(cal, scale, n=400, seed=3):
    """n rows at one point whose compressed summaries scatter about the emulated mean with
    ``scale`` times the modelled covariance (raw values mapped back through the PCA)."""
    rows = synthetic_training_set(1, n, seed=seed, first_box=50_000)
    theta = rows.parameters(SYNTHETIC_FAMILIES["hod"].parameters)[:1]
    n_g = np.full(n, float(np.mean(rows.number_density)))
    mean, _ = cal.predict(cal.to_unit(theta), n_g[:1])
    cov = scale * cal.noise_covariance(cal.to_unit(theta), n_g[:1])[0]
    y = np.random.default_rng(seed).multivariate_normal(mean[0], cov, n)
    c = cal.compression
    raw = c.center + c.scale * (y @ c.components)  # apply() gives y back: orthonormal rows
    tracer = np.repeat(rows.tracer_params[:1], n, axis=0)
    return TrainingSet(
        **{**{k: getattr(rows, k) for k in ("box", "seed", "family", "b_eff")},
           "omega_m": np.full(n, rows.omega_m[0]), "sigma8": np.full(n, rows.sigma8[0]),
           "tracer_params": tracer, "number_density": n_g, "values": raw,
           "tracer_names": rows.tracer_names, "names": rows.names, "units": rows.units},
    )  # fmt: skip


def test_seeds_from_the_model_pass_and_twice_its_scatter_fails():
    cal = calibration()
    right = check_point(cal, _seeds(cal, 1.0))
    assert abs(right["chi2_per_dof"] - 1) < 4 * right["chi2_noise"]
    assert np.all(np.abs(np.array(right["variance_ratio"]) - 1) < 4 * right["variance_ratio_noise"])
    assert np.all(np.abs(right["mean_z"]) < 4)
    wide = check_point(cal, _seeds(cal, 2.0))
    assert abs(wide["chi2_per_dof"] - 2) < 8 * wide["chi2_noise"]
    assert wide["chi2_per_dof"] > 1 + 10 * wide["chi2_noise"]
