"""Robustness of the estimator: the precision table, the bias model the calibration never
saw, and the sensitivity finite differences.

The FoF groups are held against a brute-force twin (every periodic pair distance), the
density threshold against its own count, the precision table against the 1/sqrt(V)
scaling the covariance implies (exact without the emulator error, slower with it), and
the finite differences against a synthetic linear case. The precision table runs on the
tiny calibration grid of tests/inference/test_chain.py (one module-scoped fixture).
"""

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from bullseye import BullseyeError
from bullseye.inference import bias_models, robustness
from bullseye.sim.snapshot import Snapshot


def _brute_force_labels(position, box_size, linking_length):
    """Groups from every pair's minimum-image distance (O(N^2))."""
    d = position[:, None, :] - position[None, :, :]
    d -= box_size * np.round(d / box_size)
    friends = np.sqrt(np.sum(d**2, axis=-1)) < linking_length
    return connected_components(friends, directed=False)[1]


def _same_partition(a, b):
    """True when two labelings put the same particles together."""
    pairs = {(x, y) for x, y in zip(a.tolist(), b.tolist(), strict=True)}
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


def test_fof_groups_match_a_brute_force_twin_across_the_periodic_boundary():
    rng = np.random.default_rng(3)
    box = 10.0
    # clumps straddling the faces and corners, and a uniform background
    centres = np.array([[0.1, 5.0, 5.0], [9.9, 9.9, 0.05], [5.0, 5.0, 5.0]])
    clumps = [c + 0.3 * rng.standard_normal((40, 3)) for c in centres]
    position = np.concatenate([*clumps, rng.uniform(0, box, (300, 3))]) % box
    for linking in (0.2, 0.5, 0.9):
        fast = bias_models.fof_labels(position, box, linking)
        slow = _brute_force_labels(position, box, linking)
        assert _same_partition(fast, slow), linking
    # a clump cut by a face is one group only with the periodic wrap
    labels = bias_models.fof_labels(position, box, 0.5)
    assert len(set(labels[:40].tolist())) < 5


def _snapshot(position, box):
    n = len(position)
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=0.3,
        omega_lambda=0.7,
        h=0.7,
        position=position.astype(np.float32),
        velocity=np.zeros((n, 3), np.float32),
        id=np.arange(n, dtype=np.uint64),
        attrs={"n_side": 16},
    )


def test_fof_tracers_keep_the_groups_above_the_size():
    rng = np.random.default_rng(5)
    box = 32.0
    clump = 16.0 + 0.05 * rng.standard_normal((30, 3))  # one tight group of 30
    lattice = (np.indices((16, 16, 16)).reshape(3, -1).T + 0.5) * 2.0  # spacing 2 > 0.2 * 2
    snapshot = _snapshot(np.concatenate([clump, lattice]) % box, box)
    tags = bias_models.fof_tracers(snapshot, min_group_size=20)
    assert tags[:30].all() and not tags[30:].any()
    assert not bias_models.fof_tracers(snapshot, min_group_size=31).any()


def test_the_density_threshold_keeps_the_fraction_of_densest_particles():
    rng = np.random.default_rng(7)
    box = 32.0
    clump = 8.0 + 1.0 * rng.standard_normal((500, 3))
    snapshot = _snapshot(np.concatenate([clump, rng.uniform(0, box, (3596, 3))]) % box, box)
    density = bias_models.particle_density(snapshot)
    for fraction in (0.05, 0.1, 0.3):
        tags = bias_models.density_tracers(snapshot, fraction)
        assert tags.sum() == round(fraction * snapshot.n_particles)
        assert density[tags].min() >= density[~tags].max()
    # the densest tenth lies in the clump, which holds an eighth of the particles
    assert bias_models.density_tracers(snapshot, 0.1)[:500].mean() > 0.75
    with pytest.raises(BullseyeError, match="tracer fraction"):
        bias_models.density_tracers(snapshot, 0.0)


def test_the_smoothed_density_conserves_the_mean():
    rng = np.random.default_rng(9)
    snapshot = _snapshot(rng.uniform(0, 32.0, (4096, 3)), 32.0)
    # the CIC readout of a smoothed mesh of zero mean averages to about zero over
    # uniformly placed particles (their own shot noise aside)
    assert abs(bias_models.particle_density(snapshot).mean()) < 0.05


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
    from bullseye.inference.calibrate import model_of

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
