"""Smooth marginals (inference.marginals): the grid posterior carried onto f, f sigma8 and
Omega_m by a change of variables, against a brute-force fine-grid integration of the same
density, and without the saw-tooth of histogrammed grid points; and the prior-edge flags."""

import numpy as np
import pytest

from bullseye.inference.calibration import default_calibration_path, model_of, read_calibration
from bullseye.inference.estimate import set_components
from bullseye.inference.marginals import (
    marginal_density,
    marginal_summary,
    posterior_edges,
    truth_edges,
)
from bullseye.inference.posterior import GRID_POINTS, growth_rate, posterior_summary
from bullseye.stats.likelihood import GridPosterior

#: The estimate's grid over the shipped calibration's ranges (Omega_m, sigma8, b).
RANGES = {"omega_m": (0.2, 1.0), "sigma8": (0.75, 1.1), "b": (1.0, 2.3)}


def _log_density(om, s8, b):
    """A correlated Gaussian in (Omega_m, sigma8) with a b factor: the shape of a real
    posterior (Omega_m and sigma8 anticorrelated through f sigma8), fully inside the prior."""
    d_om, d_s8 = (om - 0.45) / 0.07, (s8 - 0.92) / 0.05
    rho = -0.6
    quadratic = (d_om**2 - 2 * rho * d_om * d_s8 + d_s8**2) / (1 - rho**2)
    return -0.5 * quadratic - 0.5 * ((b - 1.6) / 0.2) ** 2


def _grid_posterior(points=GRID_POINTS):
    axes = {n: np.linspace(*RANGES[n], k) for n, k in zip(RANGES, points, strict=True)}
    mesh = np.meshgrid(*axes.values(), indexing="ij")
    return GridPosterior(axes, _log_density(*mesh))


def _brute_force(quantity, n=1601):
    """Mean and quantiles of a quantity from the analytic density on an n x n
    (Omega_m, sigma8) grid (b separates and integrates out), each point its own mass."""
    om = np.linspace(*RANGES["omega_m"], n)
    s8 = np.linspace(*RANGES["sigma8"], n)
    o, s = np.meshgrid(om, s8, indexing="ij")
    weight = np.exp(_log_density(o, s, 1.6)).ravel()
    f = growth_rate(o, "flat")
    value = {"f": f, "f_sigma8": f * s, "omega_m": o}[quantity].ravel()
    order = np.argsort(value)
    value, weight = value[order], weight[order]
    cdf = (np.cumsum(weight) - 0.5 * weight) / weight.sum()
    probabilities = [0.5, 0.15865525393145707, 0.8413447460685429, 0.025, 0.975]
    quantiles = np.interp(probabilities, cdf, value)
    mean = np.sum(value * weight) / weight.sum()
    std = np.sqrt(np.sum((value - mean) ** 2 * weight) / weight.sum())
    keys = ("median", "lo68", "hi68", "lo95", "hi95")
    return {**dict(zip(keys, quantiles, strict=True)), "mean": mean}, std


@pytest.mark.parametrize("quantity", ["f", "f_sigma8", "omega_m"])
def test_marginal_agrees_with_a_brute_force_fine_grid_integration(quantity):
    x, density = marginal_density(_grid_posterior(), quantity, "flat")
    assert np.trapezoid(density, x) == pytest.approx(1.0, abs=2e-3)  # normalised
    got = marginal_summary(x, density)
    want, std = _brute_force(quantity)
    # The coarse grid (spacing h = 0.0167 in Omega_m, 0.0125 in sigma8 against widths
    # 0.07 and 0.05), read with its log linear between points, follows a Gaussian to
    # second order in h / sigma: the quantiles move by at most 0.003 of the posterior's
    # width here (the 95% ones, where the interpolation's error in the log is largest).
    # 1% of a width keeps a third of that as margin and catches a misplaced Jacobian
    # (next test) or a saw-tooth of binned grid points, each well above it.
    for key, value in want.items():
        assert got[key] == pytest.approx(value, abs=0.01 * std), key


def test_a_wrong_jacobian_would_be_caught():
    """The brute force is sensitive to the change of variables: dropping |dOmega_m / df|
    (the density of f read as Omega_m's) moves the mean of f by over five times the
    tolerance (0.076 of a width)."""
    posterior = _grid_posterior()
    x, _ = marginal_density(posterior, "f", "flat")
    om_grid = np.linspace(0.2, 1.0, 481)
    om = np.interp(x, growth_rate(om_grid, "flat"), om_grid)
    wrong = np.interp(om, *marginal_density(posterior, "omega_m", "flat"))
    want, std = _brute_force("f")
    assert abs(marginal_summary(x, wrong)["mean"] - want["mean"]) > 0.05 * std


def _maxima(density):
    """Local maxima of a sampled curve (flat stretches merged)."""
    steps = np.sign(np.diff(density))
    steps = steps[steps != 0]
    return int(np.sum((steps[:-1] > 0) & (steps[1:] < 0)))


@pytest.fixture(scope="module")
def noiseless():
    """The shipped calibration's joint posterior of noiseless data at (0.4, 0.93, b = 1.3)."""
    calibrated = model_of(read_calibration(default_calibration_path()))
    data = calibrated.emulator.predict(np.array([[0.4, 0.93, 1.3]]))[0][0]
    idx = calibrated.component_indices(set_components(calibrated.names, "joint"))
    summary, posterior, values = posterior_summary(calibrated, data, idx, full=True)
    return calibrated, summary, posterior, values


@pytest.mark.parametrize("quantity", ["f", "f_sigma8", "omega_m"])
def test_noiseless_marginal_has_one_maximum_and_no_saw_tooth(noiseless, quantity):
    calibrated, summary, posterior, values = noiseless
    x, density = marginal_density(posterior, quantity, calibrated.background)
    assert _maxima(density) == 1
    peak = x[np.argmax(density)]
    assert x[0] < peak < x[-1]  # inside the prior: the data sit at (0.4, 0.93, 1.3)
    # The CSV's summary (weighted quantiles of the grid points) and the smooth marginal's
    # agree to a tenth of the 68% half width: two quadratures of the same density.
    smooth = marginal_summary(x, density)
    half = 0.5 * (summary[quantity]["hi68"] - summary[quantity]["lo68"])
    for key in ("median", "lo68", "hi68"):
        assert smooth[key] == pytest.approx(summary[quantity][key], abs=0.1 * half), key


def test_histogrammed_grid_points_saw_tooth_where_the_marginal_does_not(noiseless):
    """What the test above guards against: the old figure binned the 49 Omega_m values (and
    their f) into 40 bins, which puts two grid points in some bins and one in others."""
    _, _, posterior, values = noiseless
    weights = posterior.weights().ravel()
    for quantity in ("f", "omega_m"):
        v = values[quantity].ravel()
        counts, _ = np.histogram(v, bins=np.linspace(v.min(), v.max(), 41), weights=weights)
        assert _maxima(counts) > 1, quantity


def test_a_fixed_b_has_no_density_and_sigma8_fixed_scales_f():
    posterior = _grid_posterior()
    axes = dict(posterior.axes, b=np.array([1.6]))
    mesh = np.meshgrid(*axes.values(), indexing="ij")
    fixed_b = GridPosterior(axes, _log_density(*mesh))
    x, density = marginal_density(fixed_b, "b", "flat")
    assert x.tolist() == [1.6] and np.isinf(density[0])
    axes = dict(posterior.axes, sigma8=np.array([0.9]))
    mesh = np.meshgrid(*axes.values(), indexing="ij")
    fixed_s8 = GridPosterior(axes, _log_density(*mesh))
    x, density = marginal_density(fixed_s8, "f_sigma8", "flat")
    xf, density_f = marginal_density(fixed_s8, "f", "flat")
    np.testing.assert_allclose(x, 0.9 * xf)
    np.testing.assert_allclose(density, density_f / 0.9)  # p(0.9 f) = p_f / 0.9


def test_prior_edges_flag_a_posterior_cut_by_the_prior_and_a_truth_on_or_outside_it():
    axes = {n: np.linspace(*RANGES[n], k) for n, k in zip(RANGES, GRID_POINTS, strict=True)}
    om, s8, b = np.meshgrid(*axes.values(), indexing="ij")
    inside = GridPosterior(axes, _log_density(om, s8, b))
    assert posterior_edges(inside) == []
    # Omega_m peaked at 0.95, width 0.07: the upper edge is 0.7 sigma away, density
    # exp(-0.25) of the peak; 2.5 sigma from the lower edge of b (density exp(-3.1)): not.
    piled = -0.5 * ((om - 0.95) / 0.07) ** 2 - 0.5 * ((b - 1.5) / 0.2) ** 2
    assert posterior_edges(GridPosterior(axes, piled)) == [
        "omega_m high",
        "sigma8 low",
        "sigma8 high",
    ]
    truth = {"omega_m": 1.0, "sigma8": 0.93, "b": 2.5}
    assert truth_edges(truth, axes) == ["omega_m high", "b outside"]
    assert truth_edges(None, axes) == []
    assert truth_edges({"b": 1.0}, dict(axes, b=np.array([1.0]))) == []  # b held fixed


def test_the_log_bilinear_interpolation_is_exact_for_a_log_bilinear_density():
    """exp(a + b Omega_m + c sigma8 + d Omega_m sigma8) is what the interpolation assumes
    between grid points: it is returned to rounding inside the grid, zero outside."""
    from bullseye.inference.marginals import _log_bilinear

    om, s8 = np.linspace(0.2, 1.0, 9), np.linspace(0.75, 1.1, 6)

    def density(x, y):
        return np.exp(0.3 - 2.0 * x + 1.5 * y - 3.0 * x * y)

    columns = np.linspace(0.1, 1.1, 41)  # some beyond the grid on either side
    points = np.random.default_rng(3).uniform(0.7, 1.15, (30, columns.size))
    got = _log_bilinear(om, s8, density(om[:, None], s8[None, :]), columns, points)
    inside = (columns >= 0.2) & (columns <= 1.0) & (points >= 0.75) & (points <= 1.1)
    assert np.all(got[~inside] == 0)
    expected = density(np.broadcast_to(columns, points.shape), points)
    np.testing.assert_allclose(got[inside], expected[inside], rtol=1e-12)
