"""The Calibration object: its setup check, its leave-box-out error, its file, its table."""

from importlib import resources

import numpy as np
import pytest
from _galaxy import BOX_VOLUME, RULE, calibration
from _galaxy import SETUP as SETUP_HOD

from bullseye._errors import BullseyeError
from bullseye.inference import galaxy_calibration as gc
from bullseye.inference.galaxy_estimate import estimate, precision_table
from bullseye.inference.training import SYNTHETIC_FAMILIES, synthetic_training_set


def test_setup_check_refuses_in_one_line():
    cal = calibration()
    cal.check("hod", RULE, [3e-4, 9e-4])
    cases = [
        (("lagrangian", RULE, 5e-4), "tracers are 'lagrangian'"),
        (("hod", "paths at fixed slicing", 5e-4), "slicing rule"),
        (("hod", RULE, 1.5e-3), "outside the calibrated range"),
        (("hod", RULE, np.nan), "outside the calibrated range"),
    ]
    for args, message in cases:
        with pytest.raises(BullseyeError, match=message) as error:
            cal.check(*args)
        assert "\n" not in str(error.value)
    with pytest.raises(BullseyeError, match="spectrum"):
        cal.check("hod", RULE, 5e-4, spectrum="bbks-0.225")


def test_leave_box_out_error_is_honest():
    z = gc.leave_box_out_z(calibration())
    # 40 boxes x 4 draws: the rms of each component's z to about +-0.1 (draws of a box are
    # correlated, ~80 independent values); 0.75..1.3 is ~3 sigma
    rms = np.sqrt(np.mean(z**2, axis=0))
    assert np.all((rms > 0.75) & (rms < 1.3)), rms


def test_emulator_error_is_honest_on_new_boxes():
    # new boxes, new seeds: the residual of the compressed data from the emulator over the
    # likelihood's sigma (emulator + box + draw noise) has unit rms
    cal = calibration()
    held = synthetic_training_set(80, 1, seed=21, first_box=5000)
    unit = cal.to_unit(held.parameters(SYNTHETIC_FAMILIES["hod"].parameters))
    mean, variance = cal.predict(unit)
    stat = cal.statistical_covariance(unit, held.number_density, np.ones(80))
    sigma = np.sqrt(variance + np.diagonal(stat, axis1=1, axis2=2))
    rms = np.sqrt(np.mean(((cal.compression.apply(held.values) - mean) / sigma) ** 2, axis=0))
    # 80 values per component: rms to +-0.08; the Hartlap inflation makes it ~0.92 at most
    assert np.all((rms > 0.65) & (rms < 1.25)), rms


def test_file_round_trip_predicts_the_same(tmp_path):
    cal = calibration()
    path = gc.write_calibration(tmp_path / "cal.h5", cal)
    back = gc.read_calibration(path)
    unit = np.random.default_rng(0).uniform(size=(2, 5, 7))
    data = np.zeros((2, len(cal.emulators)))
    args = (data, np.full(2, 5e-4), np.ones(2))
    assert np.array_equal(back.log_likelihood(unit, *args), cal.log_likelihood(unit, *args))
    assert np.array_equal(back.effective_bias(unit), cal.effective_bias(unit))
    assert back.setup == cal.setup and back.parameter_names == cal.parameter_names


def test_the_old_calibration_file_is_refused_in_one_line():
    old = resources.files("bullseye") / "data" / "calibration_default.h5"
    with pytest.raises(BullseyeError, match="a 0.8 calibration .* recalibrate") as error:
        gc.read_calibration(old)
    assert "\n" not in str(error.value)


def test_bad_data_are_one_line():
    cal = calibration()
    with pytest.raises(BullseyeError, match="summary components"):
        estimate(cal, np.zeros((1, 3)), [5e-4], [BOX_VOLUME], 0, "hod", RULE)
    with pytest.raises(BullseyeError, match="volume factor"):
        estimate(cal, np.zeros((1, 8)), [5e-4], [0.0], 0, "hod", RULE)


def test_precision_table_shrinks_with_volume_to_the_emulator_floor():
    cal = calibration()
    truth = [0.4, 0.85, 13.5, 1.0, 0.4, 0.2, 1.0]
    rows = precision_table(cal, truth, [3e-4], [BOX_VOLUME, 1e9], seed=2)
    small, large = rows
    # 1 (Gpc/h)^3 is 201 boxes: the statistical part shrinks 14-fold, the emulator's not,
    # so the width shrinks, but by less than the volume's square root
    for key in ("sigma_f", "sigma_f_sigma8", "sigma_omega_m"):
        assert large[key] < small[key]
        assert large[key] > small[key] / np.sqrt(201.0) / 1.5


def test_the_lagrangian_family_has_its_own_calibration():
    setup = gc.CalibrationSetup("lagrangian", RULE, (2e-4, 1e-3), BOX_VOLUME, "synthetic")
    ts = synthetic_training_set(12, 3, seed=5, family="lagrangian")
    cal = gc.build_calibration(
        ts, setup, SYNTHETIC_FAMILIES["lagrangian"], seed=0, max_components=3
    )
    assert cal.parameter_names == ("omega_m", "sigma8", "nu")
    with pytest.raises(BullseyeError, match="tracers are 'hod'"):
        cal.check("hod", RULE, 5e-4)
    with pytest.raises(BullseyeError, match="no 'hod' rows"):
        gc.build_calibration(ts, SETUP_HOD, SYNTHETIC_FAMILIES["hod"], seed=0)


def test_posterior_cdf_at_the_truth_of_one_box():
    cal = calibration()
    held = synthetic_training_set(1, 1, seed=31, first_box=7000)
    (e,) = estimate(cal, held.values, held.number_density, [BOX_VOLUME], 4, "hod", RULE)
    cdf = e.cdf("omega_m", held.omega_m[0])
    lo, hi = e.marginals["omega_m"].interval(0.95)
    # the CDF at the truth and the interval agree: inside the 95% interval iff in 2.5..97.5%
    assert (lo <= held.omega_m[0] <= hi) == (0.025 <= cdf <= 0.975)
    # and the truth is not in a far tail: beyond 0.001 / 0.999 once in 500 boxes
    assert 0.001 < cdf < 0.999 and e.summary()["b_eff"]["std"] > 0


def test_the_observed_density_is_the_last_input_in_log_units():
    lo, hi = 2e-4, 1e-3
    unit = np.full((3, 4, 2), 0.5)
    x = gc.with_density(unit, np.array([lo, np.sqrt(lo * hi), hi]), (lo, hi))
    assert x.shape == (3, 4, 3)
    assert np.allclose(x[..., :2], 0.5)
    assert np.allclose(x[:, :, 2], np.array([0.0, 0.5, 1.0])[:, None])  # one n_g per data set
    with pytest.raises(BullseyeError, match="needs the data's n_g"):
        gc.with_density(unit, None, (lo, hi))


def test_a_format_v1_calibration_uses_its_constant_noise_per_data_set():
    """v1 files have no noise model: each data set's covariance is C_box + A + B / n_g at
    its own n_g, the same for all its walkers (checked point by point)."""
    import dataclasses

    from scipy.stats import multivariate_normal

    cal = dataclasses.replace(calibration(), noise_model=None)
    rng = np.random.default_rng(4)
    unit = rng.uniform(0.2, 0.8, size=(2, 3, 7))
    data = rng.normal(size=(2, len(cal.emulators))) * 0.05
    n_g, volume = np.array([3e-4, 9e-4]), np.array([1.0, 2.0])
    got = cal.log_likelihood(unit, data, n_g, volume)
    h = gc.hartlap_factor(cal.noise.n_boxes, len(cal.emulators))
    for i in range(2):
        stat = (cal.noise.box + cal.noise.draw(n_g[i])) / (h * volume[i])
        for w in range(3):
            mean, variance = cal.predict(unit[i, w][None])
            cov = stat + np.diag(variance[0])
            want = multivariate_normal(mean[0], cov).logpdf(data[i])
            want += 0.5 * len(data[i]) * np.log(2 * np.pi)  # log_likelihood drops it
            assert np.isclose(got[i, w], want, rtol=1e-10)


def test_the_log_posterior_is_a_gaussian_per_point_and_minus_infinity_outside_the_cube():
    # brute-force twin of log_likelihood / log_posterior: one multivariate normal per point,
    # covariance C(theta, n_g) of the module docstring, built point by point
    cal = calibration()
    rng = np.random.default_rng(5)
    unit = rng.uniform(-0.2, 1.2, size=(2, 30, len(cal.parameter_names)))
    data = rng.normal(size=(2, len(cal.emulators)))
    density, volume = np.array([3e-4, 8e-4]), np.array([1.0, 4.0])
    got = cal.log_posterior(unit, data, density, volume)
    inside = np.all((unit >= 0) & (unit <= 1), axis=-1)
    assert 0 < inside.sum() < inside.size and np.all(got[~inside] == -np.inf)
    for n, w in zip(*np.nonzero(inside), strict=True):
        mean, variance = cal.predict(unit[n, w][None], density[n : n + 1])
        stat = cal.statistical_covariance(unit[n, w][None], density[n : n + 1], volume[n : n + 1])[
            0
        ]
        cov = stat + np.diag(variance[0])
        r = data[n] - mean[0]
        expected = -0.5 * r @ np.linalg.solve(cov, r) - 0.5 * np.linalg.slogdet(cov)[1]
        assert got[n, w] == pytest.approx(expected, rel=1e-10, abs=1e-10)
    # the likelihood itself at the clipped points is the same where they are inside
    full = cal.log_likelihood(np.clip(unit, 0, 1), data, density, volume)
    assert np.allclose(full[inside], got[inside], rtol=1e-10, atol=0)  # products of other shapes
