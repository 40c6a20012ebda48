"""The anchored model (inference.posterior.AnchoredEmulator): common-random-number node
means carry their seeds' fluctuation, the same at every node; independent anchor boxes at
one node remove it."""

import dataclasses

import numpy as np
import pytest

from bullseye.inference.calibration import Node, fit_model
from bullseye.inference.posterior import AnchoredEmulator, posterior_summary

OMEGA_M = (0.2, 0.3, 0.5, 0.7, 1.0)
SIGMA8 = (0.75, 0.93, 1.1)
B = (1.0, 1.5, 2.2)
SIGMA = np.array([0.05, 0.08, 0.03])  # one box's scatter per component
SEEDS = 10


def _truth(omega_m, sigma8, b):
    """A mean summary (3 components), linear in the logs: the emulator can be exact, so
    what is left is the seeds' offset."""
    lo, ls, lb = np.log(omega_m), np.log(sigma8), np.log(b)
    return np.array([1.0 + 0.3 * lo - 0.2 * lb, 0.5 + 0.4 * ls + 0.1 * lo, 0.8 - 0.5 * lb])


def _node(name, omega_m, sigma8, b, values, role, seeds):
    m = len(values)
    return Node(
        model=name,
        omega_m=omega_m,
        omega_lambda=1 - omega_m,
        sigma8=sigma8,
        nu=None,
        background="flat",
        values=values,
        b=np.full(m, b),
        realizations=np.arange(m),
        seeds=np.asarray(seeds, dtype=np.int64),
        tracer_density=np.ones(m),
        role=role,
    )


@pytest.fixture(scope="module")
def nodes():
    """The grid (every node from the same 10 seeds, whose mean fluctuation is set to
    +1.5 standard errors in every component), and 400 independent anchor boxes a level."""
    rng = np.random.default_rng(3)
    common = rng.normal(size=(SEEDS, 3))
    common = (common - common.mean(0)) / common.std(0, ddof=1) + 1.5 / np.sqrt(SEEDS)
    grid = []
    for om in OMEGA_M:
        for s8 in SIGMA8:
            for b in B:
                values = _truth(om, s8, b) + SIGMA * common
                grid.append(_node(f"g{om}_{s8}_{b}", om, s8, b, values, "grid", range(SEEDS)))
    anchor = []
    for b in B:
        values = _truth(0.5, 0.93, b) + SIGMA * rng.normal(size=(400, 3))
        anchor.append(_node(f"a{b}", 0.5, 0.93, b, values, "anchor", range(100, 500)))
    return grid, anchor


def test_the_anchor_removes_the_common_seed_offset(nodes):
    grid, anchor = nodes
    plain = fit_model(("s0", "s1", "s2"), grid, "flat")
    anchored = fit_model(("s0", "s1", "s2"), grid + anchor, "flat")
    # the level at the anchor: its 400 boxes and the grid's own 10 there
    assert isinstance(anchored.emulator, AnchoredEmulator) and anchored.anchor_count == 410
    points = np.array([[0.35, 0.85, 1.3], [0.7, 1.0, 2.0], [0.25, 1.05, 1.1]])
    truth = np.array([_truth(*p) for p in points])
    offset = (plain.emulator.predict(points)[0] - truth) / (SIGMA / np.sqrt(SEEDS))
    # the plain emulator carries the seeds' +1.5 standard errors, at every point
    np.testing.assert_allclose(offset, 1.5, atol=0.05)
    # anchored: within 4 of the anchor's standard errors (sigma / 20) of the truth
    residual = (anchored.emulator.predict(points)[0] - truth) / (SIGMA / np.sqrt(400))
    assert np.all(np.abs(residual) < 4), residual
    # the anchor's boxes join the pooled covariance: one box's scatter, more dof
    assert anchored.dof == plain.dof + len(B) * 399
    np.testing.assert_allclose(np.sqrt(np.diag(anchored.covariance)), SIGMA, rtol=0.05)


class _NoLevel:
    """An anchored emulator's means and stated errors, without its level error."""

    def __init__(self, emulator):
        self.names = emulator.names
        self._emulator = emulator

    def predict(self, params):
        return self._emulator.predict(params)


def test_the_anchors_error_bounds_the_estimate_at_any_volume(nodes):
    """C / V + C h: h is 1 / (m + g) at the anchor (one set of 400 boxes and the grid's
    10), and at a volume far beyond the anchor's the width is the anchor's."""
    grid, anchor = nodes
    anchored = fit_model(("s0", "s1", "s2"), grid + anchor, "flat")
    point = np.array([[0.5, 0.93, 1.5]])
    h = float(anchored.emulator.level_variance(point)[0])
    assert h == pytest.approx(1 / 410, rel=0.15)
    bare = dataclasses.replace(anchored, emulator=_NoLevel(anchored.emulator))
    data = anchored.emulator.predict(point)[0][0]
    fixed, priors = {"b": 1.5}, {"omega_m": (0.4, 0.6), "sigma8": (0.85, 1.0)}

    def width(model, volume):
        s = posterior_summary(
            model, data, [0, 1, 2], volume_factor=volume, fixed=fixed, priors=priors
        )
        return s["omega_m"]["hi68"] - s["omega_m"]["lo68"]

    # h varies over the grid by little here (one anchor node: the offset is constant in
    # Omega_m and sigma8), so the level is the data's error at 1 / (1/V + h)
    assert width(anchored, 4000) == pytest.approx(width(bare, 1 / (1 / 4000 + h)), rel=0.02)
    # ten times the anchor's volume: wider than the data's error alone (by sqrt(11) but
    # for the emulator's own error, which both keep)
    assert width(anchored, 4000) > 1.2 * width(bare, 4000)


def test_predict_with_level_is_predict_and_level_variance_in_one_evaluation(nodes):
    grid, anchor = nodes
    anchored = fit_model(("s0", "s1", "s2"), grid + anchor, "flat").emulator
    points = np.array([[0.3, 0.8, 1.0], [0.5, 0.93, 1.5], [0.9, 1.1, 2.2]])
    mean, sigma, level = anchored.predict_with_level(points)
    expected_mean, expected_sigma = anchored.predict(points)
    assert np.array_equal(mean, expected_mean) and np.array_equal(sigma, expected_sigma)
    assert np.array_equal(level, anchored.level_variance(points))


def test_anchor_sets_off_the_grid_remove_an_offset_that_varies_across_it():
    """A common fluctuation whose size changes with Omega_m: one anchor node fixes the
    level there only; independent sets at two more (off-grid) nodes fix it everywhere
    between, and their levels' error shrinks the stated h accordingly."""
    rng = np.random.default_rng(5)
    common = rng.normal(size=(SEEDS, 3))
    common = (common - common.mean(0)) / common.std(0, ddof=1) + 1.5 / np.sqrt(SEEDS)
    slope = rng.normal(size=(SEEDS, 3))
    slope = (slope - slope.mean(0)) / slope.std(0, ddof=1) - 3.0 / np.sqrt(SEEDS)
    grid = []
    for om in OMEGA_M:
        for s8 in SIGMA8:
            for b in B:
                values = _truth(om, s8, b) + SIGMA * (common + slope * np.log(om / 0.5))
                grid.append(_node(f"g{om}_{s8}_{b}", om, s8, b, values, "grid", range(SEEDS)))

    def anchor_set(om, s8, m, first_seed):
        seeds = range(first_seed, first_seed + m)
        return [
            _node(f"a{om}_{s8}_{b}", om, s8, b, _truth(om, s8, b) + SIGMA * rng.normal(size=(m, 3)),
                  "anchor", seeds)
            for b in B
        ]  # fmt: skip

    central = anchor_set(0.5, 0.93, 400, 100)
    # a triangle about the central node: the offset's Omega_m and sigma8 slopes apart
    sets = [
        *anchor_set(0.3, 0.85, 400, 1000),
        *anchor_set(0.75, 0.85, 400, 2000),
        *anchor_set(0.5, 1.05, 400, 3000),
    ]
    one = fit_model(("s0", "s1", "s2"), grid + central, "flat")
    several = fit_model(("s0", "s1", "s2"), grid + central + sets, "flat")
    assert one.anchor_count == 410 and several.anchor_count == 1610
    points = np.array([[0.3, 0.85, 1.3], [0.7, 1.0, 2.0], [0.4, 0.93, 1.1]])
    truth = np.array([_truth(*p) for p in points])
    unit = SIGMA / np.sqrt(400)
    # one node: the offset's change with Omega_m (3 standard errors of the grid per unit
    # ln Omega_m, 10 anchor errors a unit) is left at the other points
    assert np.max(np.abs((one.emulator.predict(points)[0] - truth) / unit)) > 8
    residual = (several.emulator.predict(points)[0] - truth) / unit
    assert np.all(np.abs(residual) < 4), residual
    h = several.emulator.level_variance(points)
    assert np.all(h < 2 / 400) and np.all(h > 1 / 1610)


def test_the_prediction_cache_never_hands_one_emulator_anothers_predictions():
    """Emulators made and dropped in a loop (CPython frees each by reference counting and
    reuses its id at once): each is evaluated with its own predictions."""
    from bullseye.inference.posterior import _PREDICTIONS, _cached_predict

    class Constant:
        def __init__(self, value):
            self.value = value

        def predict(self, params):
            params = np.atleast_2d(params)
            return np.full((len(params), 2), self.value), np.zeros((len(params), 2))

    points = np.array([[0.3, 0.9, 1.5], [0.5, 1.0, 2.0]])
    for value in range(50):
        mean, _ = _cached_predict(Constant(float(value)))(points)
        assert np.all(mean == value)
    assert not any(isinstance(e, Constant) for e in _PREDICTIONS.keys())
