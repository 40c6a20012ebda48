"""The GP emulator: its error is honest on held-out points, and a leave-group-out refit
equals a fit from scratch without the group (its brute-force twin)."""

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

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


# ------------------------------------------------------------------ the group effect


def _problem(n_groups=12, per_group=3, d=2, seed=4):
    from bullseye.stats.gaussian_process import _Problem

    rng = np.random.default_rng(seed)
    x = rng.uniform(size=(n_groups * per_group, d))
    g = np.repeat(np.arange(n_groups), per_group)
    shot = rng.uniform(0.5, 2.0, len(x))
    return (
        x,
        g,
        shot,
        _Problem(
            squares=(x[None] - x[:, None]).transpose(2, 0, 1) ** 2,
            y=rng.normal(size=len(x)),
            same_group=(g[:, None] == g[None, :]).astype(float),
            shot=shot,
            extra=("group_variance", "noise", "shot_noise"),
        ),
    )


def test_marginal_likelihood_and_gradient_against_brute_force():
    from scipy.stats import multivariate_normal

    x, g, shot, problem = _problem()
    theta = np.log([0.7, 0.3, 0.8, 0.2, 0.05, 0.03])
    value, grad = problem.negative_log_likelihood(theta)
    # the twin: the covariance written out entry by entry
    a, l1, l2, c, w0, w1 = np.exp(theta)
    k = np.empty((len(x), len(x)))
    for i in range(len(x)):
        for j in range(len(x)):
            r2 = ((x[i, 0] - x[j, 0]) / l1) ** 2 + ((x[i, 1] - x[j, 1]) / l2) ** 2
            k[i, j] = a * np.exp(-0.5 * r2) + c * (g[i] == g[j]) + (i == j) * (w0 + w1 * shot[i])
    from bullseye.stats.gaussian_process import LENGTH_PRIOR_WIDTH

    prior = 0.5 * np.sum((np.minimum(theta[1:3], 0) / LENGTH_PRIOR_WIDTH) ** 2)
    twin = -multivariate_normal(np.zeros(len(x)), k).logpdf(problem.y) + prior
    assert np.isclose(value, twin, rtol=1e-10)
    step = 1e-6
    numeric = [
        (
            problem.negative_log_likelihood(theta + step * e)[0]
            - problem.negative_log_likelihood(theta - step * e)[0]
        )
        / (2 * step)
        for e in np.eye(len(theta))
    ]
    assert np.allclose(grad, numeric, rtol=1e-5, atol=1e-7)


@pytest.fixture(scope="module")
def grouped():
    """150 boxes of 4 draws: a smooth mean, a box effect of sd 0.1 shared by the box's
    draws, and draw noise of variance 0.05^2 q (weights q in [0.5, 2], as 1 / n_g)."""
    rng = np.random.default_rng(5)
    boxes = np.repeat(np.arange(150), 4)
    cosmology = rng.uniform(size=(150, 2))[boxes]
    x = np.column_stack([cosmology, rng.uniform(size=(600, 2))])
    q = rng.uniform(0.5, 2.0, 600)
    y = (
        np.sin(3 * x[:, 0])
        + x[:, 1] ** 2
        + 0.3 * x[:, 2]
        + rng.normal(0, 0.1, 150)[boxes]
        + rng.normal(0, 0.05 * np.sqrt(q))
    )
    return x, y, boxes, q, fit_gaussian_process(x, y, seed=0, groups=boxes, shot=q)


def test_group_effect_and_shot_noise_are_recovered(grouped):
    x, y, boxes, q, gp = grouped
    s2 = gp.scale**2
    # the box effect 0.1^2 to +-35% (3 sigma of a variance from 150 boxes: 3 sqrt(2/150)),
    # the draw noise 0.05^2 q (no floor) to +-25% (450 within-box degrees of freedom)
    assert 0.65 < gp.group_variance * s2 / 0.01 < 1.35
    assert 0.75 < gp.shot_noise * s2 / 0.0025 < 1.25
    assert gp.noise * s2 < 0.2 * 0.0025
    # 50 boxes left out one at a time: residuals over latent + box + draw variance have
    # unit rms (+-0.15: 3 sigma of an rms from about 50 independent box effects)
    z = []
    for box in range(0, 150, 3):
        mask = boxes == box
        with threadpool_limits(1):  # small matrices: threads only contend
            mean, latent = gp.without(mask).predict(x[mask])
        total = latent + s2 * (gp.group_variance + gp.noise + gp.shot_noise * q[mask])
        z.extend((y[mask] - mean) / np.sqrt(total))
    assert 0.85 < np.sqrt(np.mean(np.square(z))) < 1.15


def test_grouped_latent_error_is_honest(grouped):
    """At new boxes, the emulated mean's error against the noiseless truth over the latent
    sd has unit rms: the box effect is in the noise, not in the emulator's error."""
    x, y, boxes, q, gp = grouped
    new = np.random.default_rng(6).uniform(0.1, 0.9, size=(2000, 4))
    mean, latent = gp.predict(new)
    truth = np.sin(3 * new[:, 0]) + new[:, 1] ** 2 + 0.3 * new[:, 2]
    # as test_latent_error_is_honest: 0.5..2 allows the hyperparameters' uncertainty
    assert 0.5 < np.sqrt(np.mean((mean - truth) ** 2 / latent)) < 2.0


def test_leave_groups_out_carries_the_groups(grouped):
    x, y, boxes, q, _ = grouped
    gp = fit_gaussian_process(x[:200], y[:200], seed=0, groups=boxes[:200], shot=q[:200])
    mean, variance = leave_groups_out(gp, boxes[:200])
    keep = boxes[:200] != 3
    twin = fit_gaussian_process  # the same hyperparameters, rows of box 3 removed by hand
    del twin
    from bullseye.stats.gaussian_process import GaussianProcess as GP

    refit = GP(
        gp.x[keep],
        gp.y[keep],
        gp.center,
        gp.scale,
        gp.amplitude,
        gp.noise,
        gp.lengths,
        gp.slope,
        gp.group_variance,
        gp.shot_noise,
        gp.groups[keep],
        gp.shot[keep],
    )
    m, v = refit.predict(gp.x[~keep])
    assert np.allclose(mean[~keep], m, rtol=0, atol=1e-12)
    assert np.allclose(variance[~keep], v, rtol=0, atol=1e-12)


def test_bad_groups_and_shot_weights_are_one_line():
    x = np.random.default_rng(0).uniform(size=(10, 2))
    with pytest.raises(BullseyeError, match="one group per row"):
        fit_gaussian_process(x, np.ones(10), seed=0, groups=np.arange(9))
    with pytest.raises(BullseyeError, match="shot weight"):
        fit_gaussian_process(x, np.ones(10), seed=0, shot=-np.ones(10))


def test_pure_noise_is_fitted_as_noise_not_as_an_emulator_error():
    """400 rows of noise alone in 9 dimensions (200 boxes of 2 draws): a kernel free to take
    lengths far below the rows' spacing can call the noise signal, and then predicts it as
    emulator error at every new box. The fit keeps it in the noise: the latent variance at
    new points is a small part of the noise's."""
    rng = np.random.default_rng(9)
    boxes = np.repeat(np.arange(200), 2)
    x = np.column_stack([rng.uniform(size=(200, 2))[boxes], rng.uniform(size=(400, 7))])
    y = rng.normal(0, 0.2, 200)[boxes] + rng.normal(0, 0.3, 400)
    gp = fit_gaussian_process(x, y, seed=0, groups=boxes)
    latent = gp.predict(rng.uniform(size=(300, 9)))[1]
    noise = gp.scale**2 * (gp.group_variance + gp.noise)
    assert 0.8 < noise / (0.2**2 + 0.3**2) < 1.2
    assert np.median(latent) < 0.1 * noise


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
