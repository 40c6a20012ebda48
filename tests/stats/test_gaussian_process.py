"""The GP emulator: its error is honest on held-out points, and a leave-group-out refit
equals a fit from scratch without the group (its brute-force twin)."""

import numpy as np
import pytest

from bullseye._errors import BullseyeError
from bullseye.stats.gaussian_process import (
    GaussianProcess,
    fit_gaussian_process,
    leave_groups_out,
)


def _truth(x):
    return np.sin(3 * x[:, 0]) + x[:, 1] ** 2 + 0.5 * x[:, 0] * x[:, 2]


@pytest.fixture(scope="module")
def fitted():
    rng = np.random.default_rng(2)
    x = rng.uniform(size=(150, 7))
    return fit_gaussian_process(x, _truth(x) + rng.normal(0, 0.05, 150), seed=0)


def test_noise_level_and_relevance(fitted):
    # the white noise is the data's (0.05^2, in units of the scale), to +-30% from 150 rows
    assert 0.7 < np.sqrt(fitted.noise) * fitted.scale / 0.05 < 1.3
    # inputs 3..6 do not enter: ARD gives them lengths far above those of the curved
    # inputs 0 and 1 (input 2 enters weakly, through a product the linear mean half takes)
    assert fitted.lengths[3:].min() > 5 * fitted.lengths[:2].max()


def test_latent_error_is_honest(fitted):
    x = np.random.default_rng(3).uniform(0.1, 0.9, size=(2000, 7))
    mean, variance = fitted.predict(x)
    z = (mean - _truth(x)) / np.sqrt(variance)
    # unit variance if the error is honest; 0.5..2 allows the GP's hyperparameter
    # uncertainty (the points are correlated, so the spread is no 2000-point spread)
    assert 0.5 < np.sqrt(np.mean(z**2)) < 2.0


def test_leave_groups_out_is_a_refit_without_the_group(fitted):
    groups = np.repeat(np.arange(50), 3)
    mean, variance = leave_groups_out(fitted, groups)
    keep = groups != 7
    twin = GaussianProcess(
        fitted.x[keep],
        fitted.y[keep],
        fitted.center,
        fitted.scale,
        fitted.amplitude,
        fitted.noise,
        fitted.lengths,
        fitted.slope,
    )
    m, v = twin.predict(fitted.x[~keep])
    assert np.allclose(mean[~keep], m, rtol=0, atol=1e-12)
    assert np.allclose(variance[~keep], v, rtol=0, atol=1e-12)
    # a left-out row is predicted with more error than the same row in the fit
    assert np.all(variance[~keep] > fitted.predict(fitted.x[~keep])[1])


def test_bad_input_is_one_line():
    with pytest.raises(BullseyeError, match="needs"):
        fit_gaussian_process(np.ones((2, 3)), np.ones(2), seed=0)


@pytest.mark.parametrize("lengths", [None, 0.01])
def test_predict_is_the_closed_form_of_a_dense_solve(fitted, lengths):
    # the brute-force twin of predict: mean = m(x) + k*^T K^-1 (y - m) and latent variance
    # amplitude - k*^T K^-1 k* (Rasmussen & Williams 2006, eqs. 2.25-2.26) by a dense
    # solve, with the kernel's exponent taken as written; lengths at the fit's lower bound
    # put most cross-covariance entries below exp(-700), which predict holds at 1e-304
    gp = fitted
    if lengths is not None:
        gp = GaussianProcess(
            gp.x, gp.y, gp.center, gp.scale, gp.amplitude, gp.noise,
            np.full_like(gp.lengths, lengths), gp.slope,
        )  # fmt: skip
    x = np.random.default_rng(4).uniform(size=(300, gp.x.shape[1]))

    def kernel(a, b):
        d = (a[:, None, :] - b[None, :, :]) / gp.lengths
        return gp.amplitude * np.exp(-0.5 * np.sum(d**2, axis=-1))

    k = kernel(gp.x, gp.x) + gp.noise * np.eye(len(gp.x))
    cross = kernel(x, gp.x)
    residual = (gp.y - gp.center - gp.x @ gp.slope) / gp.scale
    mean = gp.center + x @ gp.slope + gp.scale * cross @ np.linalg.solve(k, residual)
    latent = gp.amplitude - np.einsum("mi,im->m", cross, np.linalg.solve(k, cross.T))
    got_mean, got_variance = gp.predict(x)
    # the two differ by the rounding of their solves only
    assert np.allclose(got_mean, mean, rtol=1e-10, atol=1e-10 * gp.scale)
    assert np.allclose(got_variance, gp.scale**2 * np.maximum(latent, 0.0), rtol=1e-8, atol=1e-12)
    if lengths is not None:  # far from every row: the linear mean and the prior's variance
        assert np.mean(cross < np.exp(-700.0)) > 0.5
