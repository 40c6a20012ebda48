"""The JAX engine (backend "gpu") against the CPU engine: one force evaluation, a 64^3 run,
the one-line error without JAX, and the backend in the study's config hash.

The tolerances are those of issue 16, what float32 rounding allows and a force 0.1% off
does not: both engines store float32 states and meshes and run float32 FFTs, and differ
only in the order of their roundings (the CPU engine forms coordinates and updates in
float64, sums its CIC paint in a fixed order and runs pocketfft; the JAX engine works in
float32, scatter-adds in any order and runs XLA's FFT).
"""

import dataclasses
import sys

import numpy as np
import pytest

from bullseye import BullseyeError, read_snapshot
from bullseye.cli import main
from bullseye.fields.mesh import density_contrast
from bullseye.fields.multipoles import mode_power
from bullseye.sim import engine, pm
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.ic import initial_conditions
from bullseye.study import config as study_config

COSMOLOGY = Cosmology(omega_m=0.34)


@pytest.fixture(scope="module")
def jax_engine():
    pytest.importorskip("jax")
    from bullseye.sim import jax_engine

    return jax_engine


def _cpu_force(config, displacement):
    """The CPU engine's force at ``displacement``: one kick of factor 1 from p = 0."""
    cpu = engine.CPUEngine(COSMOLOGY, config)
    cpu.set_state(displacement.copy(), np.zeros_like(displacement))
    cpu.kick(1.0)
    return cpu.state()[1].astype(np.float64)


@pytest.mark.parametrize("mesh_factor", [1, 2])
def test_one_force_evaluation_matches_the_cpu_engine(jax_engine, mesh_factor):
    n, box = 32, 64.0
    config = pm.SimulationConfig(n_side=n, box_size=box, mesh_factor=mesh_factor)
    # Evolved-looking positions: the 2LPT displacement extrapolated to a = 1 (rms ~3 cells).
    displacement = initial_conditions(n, box, COSMOLOGY, 3, 1.0, 2).displacement
    displacement = displacement.astype(np.float32)
    expected = _cpu_force(config, displacement)
    got = jax_engine.JaxEngine(COSMOLOGY, config).force(displacement).astype(np.float64)
    relative = np.linalg.norm(got - expected, axis=1) / np.linalg.norm(expected, axis=1)
    # Measured: median 1.4e-7, 99.9th percentile 1.6e-6 (mesh factor 1).
    assert np.median(relative) <= 1e-5
    assert np.percentile(relative, 99.9) <= 1e-3
    # The tolerance catches a force 0.1% off: the same comparison of a scaled force fails.
    scaled = np.linalg.norm(1.001 * got - expected, axis=1) / np.linalg.norm(expected, axis=1)
    assert np.median(scaled) > 1e-5


def _shells(delta_a, delta_b, box, k_max):
    """Per shell below ``k_max`` (h/Mpc): the power of a and b ((Mpc/h)^3) and their
    cross-correlation coefficient r."""
    modes_a = mode_power(delta_a, box, k_max=k_max)
    modes_b = mode_power(delta_b, box, k_max=k_max)
    shell, weight = modes_a["shell"], modes_a["weight"]
    fa, fb = modes_a["delta_k"], modes_b["delta_k"]
    sums = [np.bincount(shell, weight * x) for x in
            (np.abs(fa) ** 2, np.abs(fb) ** 2, (fa * np.conj(fb)).real)]  # fmt: skip
    keep = np.bincount(shell, weight) > 0
    p_a, p_b, cross = (s[keep] for s in sums)
    return p_a, p_b, cross / np.sqrt(p_a * p_b)


def _displacements(snapshot, n):
    q = (np.indices((n,) * 3).reshape(3, -1).T + 0.5) * (snapshot.box_size / n)
    s = snapshot.position.astype(np.float64) - q
    return s - snapshot.box_size * np.round(s / snapshot.box_size)


@pytest.mark.slow
def test_a_64_cubed_run_matches_the_cpu_engine(jax_engine):
    n, box = 64, 128.0
    config = pm.SimulationConfig(n_side=n, box_size=box, seed=5, steps=30)
    cpu = pm.simulate(COSMOLOGY, config)
    gpu = pm.simulate(COSMOLOGY, config, backend="gpu")
    assert gpu.attrs["backend"] == "gpu" and gpu.attrs["device"] == jax_engine.device_name()
    assert np.array_equal(cpu.delta_linear, gpu.delta_linear)  # the same ICs
    cell = box / n
    difference = _displacements(gpu, n) - _displacements(cpu, n)
    rms = np.sqrt(np.mean(np.sum(difference**2, axis=1)))
    # Measured on JAX's CPU backend: rms 1.4e-6 cell (max 1.1e-5), |Delta P/P| <= 1.8e-7,
    # 1 - r <= 1e-13 in the 16 shells below half Nyquist.
    assert rms <= 1e-3 * cell
    # The run moved the particles by many cells: the agreement is not that of the ICs.
    assert np.sqrt(np.mean(np.sum(_displacements(cpu, n) ** 2, axis=1))) > 2 * cell
    k_half_nyquist = 0.5 * np.pi * n / box
    p_cpu, p_gpu, r = _shells(
        density_contrast(cpu.position, box, n), density_contrast(gpu.position, box, n),
        box, k_half_nyquist,
    )  # fmt: skip
    assert len(r) >= n // 4 - 1
    assert np.max(np.abs(p_gpu / p_cpu - 1)) <= 5e-4
    assert np.max(1 - r) <= 1e-5


def test_engine_keeps_the_protocol(jax_engine):
    n = 8
    config = pm.SimulationConfig(n_side=n, box_size=20.0)
    jax_run = jax_engine.JaxEngine(COSMOLOGY, config)
    with pytest.raises(ValueError):
        jax_run.set_state(np.zeros((n**3, 3)), np.zeros((n**3, 3)))  # float64
    rng = np.random.default_rng(1)
    start = [rng.normal(0, 1, (n**3, 3)).astype(np.float32) for _ in range(2)]
    fused, separate = jax_engine.JaxEngine(COSMOLOGY, config), jax_run
    fused.set_state(*(x.copy() for x in start))
    separate.set_state(*(x.copy() for x in start))
    fused.kick_drift(0.3, 0.2)
    separate.kick(0.3)
    separate.drift(0.2)
    for a, b, initial in zip(fused.state(), separate.state(), start, strict=True):
        assert a.dtype == np.float32 and a.flags.writeable
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)
        assert not np.allclose(a, initial)
    # The drift is displacement += factor * momentum, exactly as stated.
    displacement, momentum = fused.state()
    fused.drift(0.5)
    np.testing.assert_allclose(fused.state()[0], displacement + 0.5 * momentum, atol=1e-6)


def test_simulate_command_runs_the_gpu_backend(jax_engine, tmp_path):
    out = tmp_path / "s.h5"
    args = ["simulate", str(out), "--n-side", "8", "--box-size", "20", "--steps", "2",
            "--backend", "gpu", "--quiet"]  # fmt: skip
    assert main(args) == 0
    snapshot = read_snapshot(out)
    assert snapshot.attrs["backend"] == "gpu"
    assert snapshot.attrs["device"] == jax_engine.device_name()
    cpu = pm.simulate(Cosmology(omega_m=1.0), pm.SimulationConfig(n_side=8, box_size=20.0, steps=2))
    difference = snapshot.position.astype(np.float64) - cpu.position
    difference -= 20.0 * np.round(difference / 20.0)  # periodic: a particle may wrap
    assert np.max(np.abs(difference)) < 1e-4  # Mpc/h, in a 2.5 Mpc/h cell


def test_missing_jax_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    # None in sys.modules makes `import jax` fail as it does where JAX is not installed;
    # the engine module is imported afresh.
    monkeypatch.setitem(sys.modules, "jax", None)
    monkeypatch.delitem(sys.modules, "bullseye.sim.jax_engine", raising=False)
    with pytest.raises(BullseyeError, match="pip install"):
        pm.SimulationConfig(backend="gpu")
    out = tmp_path / "s.h5"
    assert main(["simulate", str(out), "--n-side", "4", "--backend", "gpu"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install "bullseye[gpu]"' in err and "jax" in err
    run_dir = tmp_path / "run"
    assert main(["run", "--preset", "tiny", "--backend", "gpu", "--out", str(run_dir)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bullseye[gpu]" in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_backend_enters_the_config_hash(jax_engine, tmp_path):
    paper = study_config.preset("paper")
    on_gpu = dataclasses.replace(
        paper, simulation=dataclasses.replace(paper.simulation, backend="gpu")
    )
    assert on_gpu.hash() != paper.hash()
    assert on_gpu.default_out_dir() != paper.default_out_dir()
    # The default backend keeps the hash a run of 0.5 had.
    on_cpu = dataclasses.replace(
        paper, simulation=dataclasses.replace(paper.simulation, backend="cpu")
    )
    assert on_cpu.hash() == paper.hash()
    # [simulation] backend in a study file is the same setting.
    path = tmp_path / "study.toml"
    path.write_text('[simulation]\nbackend = "gpu"\n')
    loaded = study_config.load(str(path), base=paper)
    assert loaded.simulation.backend == "gpu" and loaded.hash() == on_gpu.hash()
