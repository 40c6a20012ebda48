"""Robustness of the estimator: the precision table, the bias model the calibration never
saw, and the sensitivity finite differences.

The FoF groups and the density threshold are tested with their tracer kinds
(tests/tracers/test_fof_members.py, test_density.py); the precision table against the 1/sqrt(V)
scaling the covariance implies (exact without the emulator error, slower with it), and
the finite differences against a synthetic linear case. The precision table runs on the
tiny calibration grid of tests/inference/test_chain.py (one module-scoped fixture).
"""

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.inference import bias_models, robustness


def test_the_finite_differences_recover_a_synthetic_slope():
    rng = np.random.default_rng(11)
    slopes = {"f": 0.8, "omega_m": -1.5, "f_sigma8": 0.3}
    low, high = 0.4, 0.6
    estimates = {low: {}, high: {}}
    for box in range(6):
        base = {q: 0.5 + 0.05 * rng.standard_normal() for q in slopes}
        for x in (low, high):
            estimates[x][(box, "joint", False)] = {
                q: base[q] + slopes[q] * x + 0.001 * rng.standard_normal() for q in slopes
            }
    rows = robustness.finite_differences("smoothing_fraction", low, high, estimates)
    by_quantity = {r["quantity"]: r for r in rows}
    for q, slope in slopes.items():
        row = by_quantity[q]
        assert np.sign(row["derivative"]) == np.sign(slope)
        # paired differences cancel the box-to-box scatter (0.05): only the 0.001 noise
        assert row["derivative"] == pytest.approx(slope, abs=5 * row["derivative_error"])
        assert row["derivative_error"] < 0.02 and row["n_boxes"] == 6
    with pytest.raises(BullseyeError, match="low < high"):
        robustness.finite_differences("gamma", 0.25, 0.25, {0.25: {}})


# --- on the tiny calibration grid (slow: the grid runs once for the module) ---------------


@pytest.fixture(scope="module")
def tiny_calibration(tiny_grid):
    """(root, calibration) of the session's tiny grid (tests/inference/conftest.py)."""
    from bullseye.inference.calibration import read_calibration

    root, _, path = tiny_grid
    return root, read_calibration(path)


@pytest.mark.slow
def test_precision_shrinks_as_one_over_root_volume_until_the_emulator_floor(tiny_calibration):
    from bullseye.inference.calibration import model_of

    _, calibration = tiny_calibration
    box = calibration.setup.box_size
    small, large = 1e3, 4e3  # volume factors where every set used is far from its prior
    volumes = {"small": small * box**3, "large": large * box**3}
    sets = (("joint", True), ("bullseye", True))
    rows = robustness.precision_rows(model_of(calibration), box, volumes=volumes, sets=sets)
    by = {(r["volume"], r["statistics"]): r for r in rows}
    assert by[("large", "joint")]["volume_factor"] == pytest.approx(large)
    for statistics, _ in sets:
        a, b = by[("small", statistics)], by[("large", statistics)]
        for q in ("f_sigma8", "omega_m"):
            # no emulator error: the likelihood is self-similar in sqrt(V) * residual, so the
            # intervals scale as 1/sqrt(V) (to the grid's quantisation, ~1% at 49 points)
            ratio = a[f"sigma_{q}_no_emulator"] / b[f"sigma_{q}_no_emulator"]
            assert ratio == pytest.approx(np.sqrt(large / small), rel=0.03), (statistics, q)
            # with it, the emulator's variance does not shrink: slower than 1/sqrt(V), and
            # never below the intervals without it
            kept = a[f"sigma_{q}"] / b[f"sigma_{q}"]
            assert 1.0 - 0.03 <= kept < ratio
            assert b[f"sigma_{q}"] > b[f"sigma_{q}_no_emulator"]
        assert "emulator error kept" in a["scaling"]


@pytest.mark.slow
def test_alternative_bias_tracers_are_estimated_against_the_truth(tiny_calibration):
    from bullseye.inference import grid as grid_module
    from bullseye.study.pipeline import run

    root, calibration = tiny_calibration
    spec = grid_module.load_spec(root / "calibration.toml")
    config = grid_module.held_out_config(spec)
    run(config, root / "held", quiet=True, collect=False)
    out = bias_models.alternative_bias_shifts(
        root / "held", config, calibration, out_dir=root / "alt", min_group_size=10
    )
    rows = out["boxes"]
    assert {r["tracers"] for r in rows} == {"fof", "density"}
    fof = [r for r in rows if r["tracers"] == "fof"]
    density = [r for r in rows if r["tracers"] == "density"]
    # the density threshold takes the FoF tracers' fraction, and both are biased
    assert density[0]["tracer_fraction"] == pytest.approx(fof[0]["tracer_fraction"], abs=1e-6)
    assert fof[0]["b_measured"] > 1.2 and density[0]["b_measured"] > 1.2
    for r in rows:
        if r["setup"] == "accepted":
            assert r["omega_m_true"] == 0.45
            assert r["f_shift"] == pytest.approx(r["f_median"] - r["f_true"])
    summary = {(r["tracers"], r["statistics"], r["b_known"]): r for r in out["summary"]}
    assert summary[("fof", "joint", False)]["n_boxes"] + summary[("fof", "joint", False)][
        "n_refused"
    ] == len({r["box"] for r in fof})
