import dataclasses
import json
import shutil

import numpy as np
import pytest

from _fields import gaussian_field
from _snapshots import lattice_snapshot
from bullseye import BullseyeError
from bullseye._fft import irfftn, rfftn, wavenumbers
from bullseye.fields.box_multipoles import read_box_multipoles
from bullseye.fields.mesh import density_contrast, space_positions
from bullseye.fields.multipoles import beta_from_ratio, kaiser_beta, power_multipoles
from bullseye.inference.kaiser import (
    LEGACY_CACHE_DIR,
    box_kaiser_beta,
    legacy_key,
    snapshot_kaiser_betas,
    study_kaiser_betas,
)
from bullseye.sim.ic import lpt_displacements
from bullseye.snapshots.format import read_snapshot, write_snapshot
from bullseye.study import rundir
from bullseye.study.executor import InlineExecutor
from bullseye.study.tasks import plan


def _linear_spectrum(k, mu2):
    return 1e3 * (k / 0.05) / (1 + (k / 0.05) ** 2)  # (Mpc/h)^3, a smooth CDM-like shape


def _kaiser_twin(delta, box, f, k_max):
    """beta of the exact linear Kaiser field delta_s(k) = delta(k) (1 + f mu^2) on the mesh,
    per axis: what the estimator gives on these very modes (their uneven mu included)."""
    n = delta.shape[0]
    k_full, k_half = wavenumbers(n, box), wavenumbers(n, box, real=True)
    components = [k_full[:, None, None], k_full[None, :, None], k_half[None, None, :]]
    k2 = sum(c**2 for c in components)
    k2[0, 0, 0] = 1.0
    delta_k = rfftn(delta.astype(np.float64))
    betas = []
    for axis in range(3):
        field = irfftn(delta_k * (1 + f * components[axis] ** 2 / k2), delta.shape)
        poles = power_multipoles(field, box, axis, window=None, k_max=k_max)
        betas.append(kaiser_beta(poles, [k_max])["beta_ratio"][0])
    return np.array(betas)


def _zeldovich_box(path, n, box, f):
    """A linear box: lattice particles moved by the Zel'dovich displacement psi of a
    fixed-amplitude field (rms delta 0.01), with velocities f a H psi (Omega_m = 1 at
    a = 1: a H = 100 km/s per Mpc/h), so that redshift space moves them by f psi along
    the line of sight: delta_s = delta (1 + f mu^2) to first order (Kaiser 1987)."""
    delta = gaussian_field(n, box, _linear_spectrum, seed=3, fixed_amplitude=True)
    delta *= 0.01 / delta.std()
    snapshot = lattice_snapshot(delta, box, displacement_scale=1.0)
    psi, _ = lpt_displacements(delta.astype(np.float64), box, lpt_order=1)
    snapshot = dataclasses.replace(snapshot, velocity=(100.0 * f * psi).astype(np.float32))
    write_snapshot(path, snapshot)
    return delta


@pytest.mark.parametrize("f", [0.5, 1.0])
def test_zeldovich_box_gives_the_kaiser_beta_of_its_modes(tmp_path, f):
    box, k_max = 400.0, 0.1
    error = {}
    for n in (32, 64):
        delta = _zeldovich_box(tmp_path / f"za{n}.h5", n, box, f)
        result = box_kaiser_beta(tmp_path / f"za{n}.h5", k_max=k_max)
        twin = _kaiser_twin(delta, box, f, k_max)
        error[n] = abs(result["beta"] - twin.mean())
    # The twin is f up to the uneven mu of the 594 modes' shells (1.3% at f = 0.5).
    assert twin.mean() == pytest.approx(f, rel=0.02)
    # The painted lattice follows psi as the CIC window does only up to (k dx)^2 terms,
    # so the box's beta converges to the twin's as the lattice is refined: at f = 0.5 it
    # is 0.031 off at 12.5 Mpc/h spacing, 0.010 at 6.25 (and 0.003 at 4.2).
    assert error[64] < 0.03 * f and error[64] < 0.5 * error[32]
    assert result["beta"] == pytest.approx(beta_from_ratio(result["ratio"]), rel=1e-12)
    assert result["n_modes"] == 594 and result["k_max"] == k_max
    assert result["n_tracers"] == 64**3
    assert result["number_density"] == pytest.approx(64**3 / box**3, rel=1e-15)
    assert not result["shot_noise_subtracted"]  # a lattice: far below Poisson noise
    assert 0 < result["beta_error"] < 0.5


def test_k_max_below_the_fundamental_is_refused(tmp_path):
    snapshot = lattice_snapshot(np.zeros((8, 8, 8)), 20.0)
    write_snapshot(tmp_path / "s.h5", snapshot)
    with pytest.raises(BullseyeError, match="k_max 0.1 h/Mpc is below"):
        box_kaiser_beta(tmp_path / "s.h5")


class CountingExecutor(InlineExecutor):
    """This process, counting the jobs it is given."""

    def __init__(self):
        self.jobs = 0

    def map_unordered(self, fn, items):
        items = list(items)
        self.jobs += len(items)
        return super().map_unordered(fn, items)


def _same(a, b):
    """Equal results, NaN equal to NaN (the tiny box's 64 Mpc/h has one shell below 0.1
    h/Mpc, where P2/P0 may fall outside Kaiser's range)."""

    def text(x):  # the wall time of a measurement is no result
        rows = [(str(k), {**v, "seconds": 0} if isinstance(v, dict) else v) for k, v in x.items()]
        return json.dumps(sorted(rows), sort_keys=True)

    return text(a) == text(b)


@pytest.fixture
def study_copy(tiny_study, tmp_path):
    run_dir, config = tiny_study
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    return copy, config


def test_betas_come_from_the_multipoles_stage_and_resume(study_copy):
    run_dir, config = study_copy
    first = CountingExecutor()
    betas = study_kaiser_betas(run_dir, config, executor=first)
    # 2 realizations of 3 models, each with its multipoles task: the run made them all
    assert sorted(betas) == [(m, r) for m in ("high", "high_biased", "low") for r in (0, 1)]
    assert first.jobs == 0
    (run_dir / "multipoles/high_biased_r1.npz.done").unlink()  # as if stopped before it
    resumed = CountingExecutor()
    assert _same(study_kaiser_betas(run_dir, config, executor=resumed), betas)
    assert resumed.jobs == 1
    other = CountingExecutor()
    changed = study_kaiser_betas(run_dir, config, executor=other, k_max=0.12)
    assert other.jobs == 0 and changed[("high", 0)]["k_max"] == 0.12  # from the same poles
    with pytest.raises(BullseyeError, match="kept up to 0.2 h/Mpc"):
        study_kaiser_betas(run_dir, config, k_max=0.3)


def _direct_beta(snapshot_path, tags_path):
    """The Kaiser beta as bullseye 0.8.0's inference.kaiser measured it for itself: paint the
    tracers in redshift space per axis, P0, P2 up to 0.2 h/Mpc (the largest k_max it kept),
    P2/P0 at k_max 0.1 averaged over the axes and inverted."""
    snapshot = read_snapshot(snapshot_path)
    tags = None
    if tags_path is not None:
        with np.load(tags_path) as f:
            tags = f["tags"].astype(bool)
    ratios = []
    for axis in "xyz":
        position = space_positions(snapshot, "redshift", axis)
        tracers = position if tags is None else position[tags]
        delta = density_contrast(tracers, snapshot.box_size, snapshot.attrs["n_side"])
        poles = power_multipoles(
            delta, snapshot.box_size, axis, n_particles=len(tracers),
            subtract_shot_noise=tags is not None, k_max=0.2,
        )  # fmt: skip
        ratios.append(kaiser_beta(poles, [0.1, 0.15, 0.2])["ratio"][0])
    return beta_from_ratio(np.mean(ratios))


def test_stage_betas_are_the_direct_measurement_bit_for_bit(study_copy):
    run_dir, config = study_copy
    betas = study_kaiser_betas(run_dir, config)
    for model, tags in (("high", None), ("high_biased", "bias/high_biased_r0.npz")):
        snapshot = run_dir / "snapshots/high_r0.h5"
        direct = _direct_beta(snapshot, None if tags is None else run_dir / tags)
        # bit for bit (NaN alike): the calibration's numbers do not move with the stage
        assert np.array_equal(betas[(model, 0)]["beta"], direct, equal_nan=True), model


def test_tagged_boxes_are_the_bias_tasks_tracers(study_copy):
    run_dir, config = study_copy
    betas = study_kaiser_betas(run_dir, config, models=["high_biased"])
    assert sorted(betas) == [("high_biased", 0), ("high_biased", 1)]
    for r in (0, 1):
        record = rundir.read_record(run_dir / f"bias/high_biased_r{r}.npz.done")
        beta = betas[("high_biased", r)]
        assert beta["n_tracers"] == record["result"]["n_tagged"]
        assert beta["shot_noise_subtracted"]
        alone = box_kaiser_beta(
            run_dir / f"snapshots/high_r{r}.h5", run_dir / f"bias/high_biased_r{r}.npz"
        )
        assert _same({0: alone["beta_axes"]}, {0: beta["beta_axes"]})
        # the stage records the shot-noise-free b beside the bias task's b_sigma8
        _, scalars = read_box_multipoles(run_dir / f"multipoles/high_biased_r{r}.npz")
        assert scalars["b_cross"] == pytest.approx(record["result"]["b_cross"], rel=1e-12)
        assert scalars["shot_noise_subtracted"] and scalars["k_max_h_mpc"] == 0.2


def test_deleted_snapshots_use_the_old_cache_and_are_not_remade(study_copy):
    run_dir, config = study_copy
    tasks = plan(config)
    betas = study_kaiser_betas(run_dir, config)
    task = tasks["multipoles/high_biased/r0"]
    old = dict(betas[("high_biased", 0)], beta=0.123)  # marked: read, not measured
    key = legacy_key(0.1, ("x", "y", "z"), [tasks[ref].key for ref in task.inputs])
    cache = run_dir / LEGACY_CACHE_DIR / "high_biased_r0.json"
    cache.parent.mkdir(parents=True)
    cache.write_text(json.dumps({"key": key, "result": old}))
    (run_dir / task.output).unlink()  # a directory of before the stage, snapshots deleted
    (run_dir / "snapshots/high_r0.h5").unlink()
    again = study_kaiser_betas(run_dir, config)
    assert again[("high_biased", 0)]["beta"] == 0.123
    assert again[("high", 1)]["beta"] == betas[("high", 1)]["beta"]
    (run_dir / tasks["multipoles/high/r0"].output).unlink()  # and no cache for it
    with pytest.raises(BullseyeError, match="multipoles/high/r0: its snapshot or tags are gone"):
        study_kaiser_betas(run_dir, config, models=["high"])
    cache.write_text(json.dumps({"key": key[::-1], "result": old}))  # another key: not used
    with pytest.raises(BullseyeError, match="high_biased/r0: its snapshot"):
        study_kaiser_betas(run_dir, config, models=["high_biased"])


def test_tags_of_another_snapshot_are_refused(study_copy, tmp_path):
    run_dir, _ = study_copy
    with np.load(run_dir / "bias/high_biased_r0.npz") as f:
        tags, ids = f["tags"], f["id"]
    np.savez(tmp_path / "t.npz", tags=tags[:-1], id=ids[:-1] + 1)
    with pytest.raises(BullseyeError, match="not those of the snapshot"):
        snapshot_kaiser_betas(run_dir / "snapshots/high_r0.h5", [tmp_path / "t.npz"])
