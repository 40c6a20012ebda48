"""The random-effects decomposition recovers a known box effect and shot noise."""

import numpy as np
import pytest

from bullseye._errors import BullseyeError
from bullseye.stats.box_noise import (
    fit_box_noise,
    fit_total_noise,
    fit_varying_noise,
    hartlap_factor,
    nearest_psd,
)


def test_known_box_effect_and_shot_noise_are_recovered():
    rng = np.random.default_rng(5)
    boxes, m, k = 2000, 4, 2
    box = np.array([[0.04, 0.01], [0.01, 0.02]])
    floor, shot = np.diag([0.01, 0.02]), np.diag([2e-6, 1e-5])
    n_g = rng.uniform(2e-4, 1e-3, (boxes, m))
    effect = rng.multivariate_normal([0, 0], box, boxes)[:, None, :]
    draw_sd = np.sqrt(np.diagonal(floor) + np.diagonal(shot) / n_g[..., None])
    emulator = 0.005
    r = effect + rng.normal(size=(boxes, m, k)) * draw_sd
    r += rng.normal(0, np.sqrt(emulator), (boxes, m, k))
    fit = fit_box_noise(
        r.reshape(-1, k),
        np.repeat(np.arange(boxes), m),
        n_g.ravel(),
        np.full((boxes * m, k), emulator),
    )
    # 2000 boxes: each variance to a few per cent (1 sigma); the tolerances are ~3 sigma
    assert np.allclose(fit.box, box, rtol=0.15, atol=3e-3)
    assert np.allclose(np.diag(fit.floor), np.diag(floor), rtol=0.15)
    assert np.allclose(np.diag(fit.shot), np.diag(shot), rtol=0.25)
    assert np.allclose(fit.draw(5e-4), floor + shot / 5e-4, rtol=0.15, atol=2e-3)


def test_hartlap_factor_and_its_limit():
    assert hartlap_factor(40, 5) == pytest.approx(33 / 39)
    with pytest.raises(BullseyeError, match="cannot support"):
        hartlap_factor(6, 5)


def test_nearest_psd_clips_negative_eigenvalues():
    m = nearest_psd(np.array([[1.0, 2.0], [2.0, 1.0]]))
    assert np.linalg.eigvalsh(m).min() >= -1e-15
    assert np.allclose(m, [[1.5, 1.5], [1.5, 1.5]])


def test_too_few_draws_is_one_line():
    with pytest.raises(BullseyeError, match="at least 3 boxes"):
        fit_box_noise(np.zeros((3, 2)), [0, 1, 2], np.ones(3), np.zeros((3, 2)))


def test_one_draw_per_box_recovers_the_total_and_the_shot_noise():
    rng = np.random.default_rng(8)
    boxes, k = 20_000, 2
    box, floor, shot = np.diag([0.03, 0.01]), np.diag([0.01, 0.02]), np.diag([2e-6, 1e-5])
    n_g = rng.uniform(2e-4, 1e-3, boxes)
    emulator = 0.005
    sd = np.sqrt(np.diagonal(box + floor) + np.diagonal(shot) / n_g[:, None] + emulator)
    r = rng.normal(size=(boxes, k)) * sd
    fit = fit_total_noise(r, np.arange(boxes), n_g, np.full((boxes, k), emulator))
    assert np.all(fit.box == 0)  # not separable from the draw noise with one draw a box
    # 20000 boxes: the total to about 1% (1 sigma) at each n_g; tolerances ~4 sigma
    for n in (2e-4, 1e-3):
        assert np.allclose(np.diag(fit.draw(n)), np.diag(box + floor + shot / n), rtol=0.05)
    assert np.allclose(np.diag(fit.shot), np.diag(shot), rtol=0.3)
    # one n_g for every row (the particles): the total alone, no shot term
    same = fit_total_noise(r[:, :1], np.arange(boxes), np.full(boxes, 0.4), np.zeros((boxes, 1)))
    assert same.shot[0, 0] == 0 and same.floor[0, 0] == pytest.approx(np.mean(r[:, 0] ** 2))
    with pytest.raises(BullseyeError, match="one draw per box"):
        fit_total_noise(r[:4], np.array([0, 0, 1, 2]), n_g[:4], np.zeros((4, k)))


def test_a_noise_that_varies_over_the_inputs_is_recovered():
    """Residuals with log variances 1 + 2 x0 - x1 and 0 + 0.5 x1 and correlation 0.6, plus
    an emulator variance of 0.3 known per row: the fit recovers the slopes to a few
    hundredths and the correlation to +-0.05 from 3000 rows, and the z of the rows under
    the fitted model have unit variance in each third of x0 (a constant model's would
    range over a factor 2)."""
    rng = np.random.default_rng(8)
    n = 3000
    x = rng.uniform(size=(n, 2))
    truth = np.array([[1.0, 2.0, -1.0], [0.0, 0.0, 0.5]])
    sd = np.sqrt(np.exp(truth[:, 0] + x @ truth[:, 1:].T))
    r_corr = np.array([[1.0, 0.6], [0.6, 1.0]])
    noise = rng.multivariate_normal(np.zeros(2), r_corr, n) * sd
    v = np.full((n, 2), 0.3)
    r = noise + rng.normal(size=(n, 2)) * np.sqrt(v)
    fit = fit_varying_noise(r, x, v, np.arange(n))
    assert np.allclose(fit.coefficients, truth, atol=0.12), fit.coefficients
    assert abs(fit.correlation[0, 1] - 0.6) < 0.05
    cov = fit.covariance(x)
    assert np.allclose(cov[:, 0, 0], fit.variances(x)[:, 0])
    z = r[:, 0] / np.sqrt(cov[:, 0, 0] + v[:, 0])
    for third in range(3):
        part = (x[:, 0] >= third / 3) & (x[:, 0] < (third + 1) / 3)
        assert 0.85 < np.var(z[part]) < 1.15


def test_a_varying_noise_needs_rows():
    with pytest.raises(BullseyeError, match="cannot fit"):
        fit_varying_noise(np.ones((2, 2)), np.ones((2, 3)), np.zeros((2, 2)), np.arange(2))
    # too few rows for slopes: a constant variance, the mean square less the emulator's
    r = np.random.default_rng(0).normal(size=(30, 1)) * 2.0
    fit = fit_varying_noise(
        r, np.random.default_rng(1).uniform(size=(30, 3)), np.ones((30, 1)), np.arange(30)
    )
    assert np.all(fit.coefficients[:, 1:] == 0)
    assert np.isclose(np.exp(fit.coefficients[0, 0]), np.mean(r**2) - 1.0, rtol=1e-4)
