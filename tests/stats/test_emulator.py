"""The emulator against functions it cannot fake: exact recovery of a polynomial, honest
leave-one-out and held-out errors on a nonpolynomial function with fresh noise, the
statistical error against Monte Carlo, NaN nodes, storage, and bad input."""

import h5py
import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.stats.emulator import Emulator

OMEGA_M = np.array([0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0])
SIGMA8 = np.array([0.75, 0.93, 1.1])
NAMES = ("omega_m", "sigma8", "b")


def _nodes(seed=0):
    """The calibration's layout: 7 Omega_m x 3 sigma8, each unbiased and 3 tagged b."""
    rng = np.random.default_rng(seed)
    rows = []
    for omega_m in OMEGA_M:
        for sigma8 in SIGMA8:
            rows.append((omega_m, sigma8, 1.0))
            rows.extend((omega_m, sigma8, b) for b in rng.uniform(1.1, 2.6, 3))
    return np.array(rows)


def _inside(rng, count):
    """Points inside the nodes' box, log-uniform in each parameter."""
    low, high = np.log([0.2, 0.75, 1.0]), np.log([1.0, 1.1, 2.6])
    return np.exp(rng.uniform(low, high, size=(count, 3)))


def _kaiser_like(params):
    """A smooth nonpolynomial summary: beta = f / b with f = Omega_m^0.55, and a wiggle."""
    omega_m, sigma8, b = params.T
    return omega_m**0.55 / b * (1 + 0.08 * np.sin(2.5 * np.log(omega_m))) * sigma8**0.3


def _polynomial(params):
    """A total-degree-2 polynomial in ln parameters (two components)."""
    u, v, w = np.log(params).T
    first = 0.7 + 0.3 * u - 0.2 * v + 0.5 * w + 0.1 * u * w - 0.3 * u**2 + 0.2 * v**2
    second = -1.0 + u * v - w**2
    return np.stack([first, second], axis=1)


def test_exact_recovery_of_a_polynomial_of_the_fitted_degree():
    params = _nodes()
    means = _polynomial(params)
    errors = np.full(means.shape, 1e-3)
    rng = np.random.default_rng(1)
    points = _inside(rng, 500)
    for degree in (2, None):
        emulator = Emulator.fit(params, means, errors, degree=degree)
        mean, sigma = emulator.predict(points)
        np.testing.assert_allclose(mean, _polynomial(points), atol=1e-9)
        assert np.all(emulator.degrees >= 2)
        # no inadequacy where the model is exact: the error is the statistical one alone
        np.testing.assert_allclose(emulator.inadequacy, 0.0, atol=1e-6)
        assert np.all(sigma < 1e-3)


def test_statistical_error_matches_the_scatter_of_refits():
    params = _nodes()
    truth = _polynomial(params)[:, :1]
    errors = np.full(truth.shape, 0.02)
    point = np.array([[0.45, 0.85, 1.3]])
    exact = Emulator.fit(params, truth, errors, degree=2)
    assert exact.inadequacy[0] == 0.0  # noise-free data: sigma is x^T V x alone
    stated = exact.predict(point)[1][0, 0]
    rng = np.random.default_rng(2)
    z = []
    predictions = []
    for _ in range(200):
        means = truth + errors * rng.normal(size=truth.shape)
        mean, sigma = Emulator.fit(params, means, errors, degree=2).predict(point)
        predictions.append(mean[0, 0])
        z.append((mean[0, 0] - _polynomial(point)[0, 0]) / sigma[0, 0])
    # 200 draws: the scatter is known to 1 / sqrt(2 * 199) = 5%; allow 3 of those
    assert np.std(predictions) == pytest.approx(stated, rel=0.15)
    # the inadequacy term, fitted where there is none, is zero in some draws and
    # ~0.4 node errors in others (its LOO estimate scatters by sqrt(2 / n)): the total
    # error is then conservative, never smaller than the scatter
    assert 0.5 <= np.sqrt(np.mean(np.square(z))) <= 1.15


def test_leave_one_out_errors_hold_on_a_nonpolynomial_function():
    # each left-out node was not used to choose the degree or the inadequacy of the
    # fit that predicts it (leave_one_out refits both), so its z is not tuned
    params = _nodes(seed=3)
    rng = np.random.default_rng(3)
    truth = _kaiser_like(params)[:, None]
    errors = 0.01 * truth
    means = truth + errors * rng.normal(size=truth.shape)
    loo = Emulator.fit(params, means, errors).leave_one_out()
    z = loo["z"][:, 0]
    assert 0.7 <= np.sqrt(np.mean(z**2)) <= 1.4
    assert np.mean(np.abs(z) < 2) >= 0.9
    np.testing.assert_allclose(loo["residuals"] / loo["sigma"], loo["z"])


def test_held_out_points_are_covered_at_the_stated_rate():
    # fresh noise each draw, errors judged at points that are not nodes; the coverage
    # of points within one draw is correlated, so its error comes from the draws
    params = _nodes(seed=4)
    rng = np.random.default_rng(4)
    points = _inside(rng, 400)
    truth = _kaiser_like(params)[:, None]
    within1, within2 = [], []
    for _ in range(30):
        errors = 0.01 * truth
        means = truth + errors * rng.normal(size=truth.shape)
        mean, sigma = Emulator.fit(params, means, errors).predict(points)
        z = (mean[:, 0] - _kaiser_like(points)) / sigma[:, 0]
        within1.append(np.mean(np.abs(z) < 1))
        within2.append(np.mean(np.abs(z) < 2))
    error1 = np.std(within1) / np.sqrt(len(within1))
    error2 = np.std(within2) / np.sqrt(len(within2))
    assert abs(np.mean(within1) - 0.6827) < 3 * error1 + 0.02
    assert abs(np.mean(within2) - 0.9545) < 3 * error2 + 0.02


def test_leaving_a_group_out_makes_its_prediction_blind_to_it():
    params = _nodes()
    means = _polynomial(params)
    errors = np.full(means.shape, 1e-3)
    level = np.searchsorted(OMEGA_M, params[:, 0])  # leave whole Omega_m levels out
    loo = Emulator.fit(params, means, errors, degree=2).leave_one_out(groups=level)
    np.testing.assert_allclose(loo["residuals"], 0.0, atol=1e-8)  # exact in Omega_m too
    shifted = means.copy()
    shifted[level == 3] += 1.0  # a level's own means cannot move its prediction
    moved = Emulator.fit(params, shifted, errors, degree=2).leave_one_out(groups=level)
    difference = moved["residuals"] - loo["residuals"]
    np.testing.assert_allclose(difference[level == 3], 1.0, atol=1e-8)
    assert np.all(np.abs(difference[level != 3]) > 1e-3)  # it moved the others' fits


def test_inadequacy_term_grows_when_the_model_cannot_follow():
    # a wiggle a low degree cannot follow, with tiny node errors: the stated error
    # must come from the inadequacy term, and cover the truth at held-out points
    params = _nodes(seed=5)
    omega_m = params[:, :1]
    means = np.sin(6 * np.log(omega_m))
    errors = np.full(means.shape, 1e-4)
    emulator = Emulator.fit(params, means, errors, degree=2)
    assert emulator.inadequacy[0] > 100 * 1e-4
    loo = emulator.leave_one_out()
    assert 0.7 <= np.sqrt(np.mean(loo["z"] ** 2)) <= 1.4


def test_node_error_variance_is_the_weighted_least_squares_variance_without_tau():
    """A constant: 1 / sum(1 / e_i^2); a line in ln p: x^T (X^T W X)^-1 x, by hand; and
    with a misfit (tau > 0) it stays that, below the statistical part of predict."""
    rng = np.random.default_rng(11)
    p = np.exp(np.linspace(-1.0, 1.0, 9))[:, None]
    errors = rng.uniform(0.5, 2.0, size=(9, 1))
    flat = Emulator.fit(p, rng.normal(size=(9, 1)) * errors, errors, degree=0)
    assert flat.node_error_variance(np.array([[1.3]]))[0, 0] == pytest.approx(
        1 / np.sum(1 / errors**2), rel=1e-12
    )
    wiggly = np.sin(4 * np.log(p)) * 5  # far from a line: tau > 0
    line = Emulator.fit(p, wiggly, errors, degree=1)
    assert line.inadequacy[0] > 1
    x = np.log(p[:, 0])
    z = (x - 0.5 * (x.min() + x.max())) / (0.5 * (x.max() - x.min()))
    design = np.stack([np.ones(9), z], axis=1)
    inverse = np.linalg.inv(design.T @ (design / errors**2))
    at = np.array([[1.0, 0.3], [1.0, -1.4]])  # z = 0.3 and an extrapolation
    expected = np.einsum("it,ts,is->i", at, inverse, at)
    query = np.exp(0.5 * (x.min() + x.max()) + at[:, 1] * 0.5 * (x.max() - x.min()))[:, None]
    np.testing.assert_allclose(line.node_error_variance(query)[:, 0], expected, rtol=1e-10)
    _, sigma = line.predict(query)
    assert np.all(sigma[:, 0] ** 2 - line.inadequacy[0] ** 2 > expected)


def test_nan_nodes_are_skipped_per_component():
    params = _nodes()
    means = _polynomial(params)
    errors = np.full(means.shape, 1e-3)
    missing = np.zeros(len(params), bool)
    missing[[3, 10, 40, 77]] = True
    means[missing, 1] = np.nan
    errors[missing, 1] = np.nan
    emulator = Emulator.fit(params, means, errors, degree=2)
    alone = Emulator.fit(params[~missing], means[~missing, 1:], errors[~missing, 1:], degree=2)
    points = _inside(np.random.default_rng(6), 50)
    np.testing.assert_allclose(emulator.predict(points)[0][:, 1], alone.predict(points)[0][:, 0])
    np.testing.assert_allclose(emulator.predict(points)[0], _polynomial(points), atol=1e-9)
    loo = emulator.leave_one_out()
    assert np.all(np.isnan(loo["z"][missing, 1])) and np.all(np.isfinite(loo["z"][:, 0]))


def test_storage_round_trip_through_hdf5(tmp_path):
    params = _nodes()
    means = np.column_stack([_kaiser_like(params), _polynomial(params)])
    errors = np.full(means.shape, 0.01)
    emulator = Emulator.fit(
        params, means, errors, names=["beta", "p1", "p2"], parameter_names=NAMES
    )
    with h5py.File(tmp_path / "emulator.h5", "w") as file:
        group = file.create_group("emulator")
        for key, value in emulator.to_arrays().items():
            group[key] = value
    with h5py.File(tmp_path / "emulator.h5", "r") as file:
        loaded = Emulator.from_arrays({key: value[()] for key, value in file["emulator"].items()})
    assert loaded.names == ("beta", "p1", "p2") and loaded.parameter_names == NAMES
    points = _inside(np.random.default_rng(7), 20)
    for got, want in zip(loaded.predict(points), emulator.predict(points), strict=True):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize(
    "change",
    [
        lambda p, m, e: (p[:-1], m, e),  # nodes differ in number
        lambda p, m, e: (p, m, e[:, :1]),  # errors not the shape of means
        lambda p, m, e: (p * np.where(np.arange(3) == 0, -1, 1), m, e),  # Omega_m < 0
        lambda p, m, e: (p, m, e * 0),  # errors not positive
        lambda p, m, e: (p[:4], m[:4], e[:4]),  # 4 nodes, 4 coefficients (cubic in b)
    ],
)
def test_bad_input_raises_one_line(change):
    params = _nodes()
    means = _polynomial(params)
    errors = np.full(means.shape, 0.01)
    with pytest.raises(BullseyeError) as excinfo:
        Emulator.fit(*change(params, means, errors), degree=3)
    assert "\n" not in str(excinfo.value)


def test_bad_predict_and_names_raise_one_line():
    params = _nodes()
    means = _polynomial(params)
    emulator = Emulator.fit(params, means, np.full(means.shape, 0.01), degree=1)
    for call in (
        lambda: emulator.predict(np.ones((4, 2))),
        lambda: emulator.predict([[0.3, 0.8, 0.0]]),
        lambda: Emulator.fit(params, means, np.full(means.shape, 0.01), names=["a"]),
        lambda: Emulator.fit(params, means, np.full(means.shape, 0.01), degree=-1),
        lambda: Emulator.from_arrays({"names": np.array([b"a"])}),
    ):
        with pytest.raises(BullseyeError) as excinfo:
            call()
        assert "\n" not in str(excinfo.value)
