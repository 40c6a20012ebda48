"""The anchored model (inference.posterior.AnchoredEmulator): common-random-number node
means carry their seeds' fluctuation, the same at every node; independent anchor boxes at
one node remove it."""

import dataclasses

import numpy as np
import pytest

from bullseye.inference.calibrate import fit_model
from bullseye.inference.calibration import Node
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


def test_the_anchors_error_bounds_the_estimate_at_any_volume(nodes):
    """C / V + C / m: at a volume far beyond the anchor's, the width is the anchor's."""
    grid, anchor = nodes
    anchored = fit_model(("s0", "s1", "s2"), grid + anchor, "flat")
    bare = dataclasses.replace(anchored, anchor_count=0)
    data = anchored.emulator.predict(np.array([[0.5, 0.93, 1.5]]))[0][0]
    fixed, priors = {"b": 1.5}, {"omega_m": (0.4, 0.6), "sigma8": (0.85, 1.0)}

    def width(model, volume):
        s = posterior_summary(
            model, data, [0, 1, 2], volume_factor=volume, fixed=fixed, priors=priors
        )
        return s["omega_m"]["hi68"] - s["omega_m"]["lo68"]

    assert width(anchored, 4000) == pytest.approx(width(bare, 1 / (1 / 4000 + 1 / 410)), rel=1e-9)
    # ten times the anchor's volume: wider than the data's error alone (by sqrt(11) but
    # for the emulator's own error, which both keep)
    assert width(anchored, 4000) > 1.2 * width(bare, 4000)


def test_the_prediction_cache_never_hands_one_emulator_anothers_predictions():
    """Emulators made and dropped in a loop (CPython reuses a freed object's id at once):
    each posterior grid is evaluated with its own emulator's predictions."""
    import gc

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
        gc.collect()
    assert not any(isinstance(e, Constant) for e in _PREDICTIONS.keys())
