"""The engine protocol: a plain-numpy reference engine run through simulate() against
the CPU engine, the CPU engine against its own fused pass, the backend registry and
the config's backend field."""

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.sim import _cic, engine, pm
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.ic import initial_conditions


class ReferenceEngine:
    """The CPU engine's PM force rewritten in plain numpy with float64 meshes.

    CIC paint by :func:`bullseye.sim._cic.paint` at the lattice positions plus the
    CPU engine's shift (half a mesh cell for an odd mesh factor, docs/convergence.md),
    the Fourier Poisson solve with the kernel of the mesh factor (1: the "lattice"
    Green's function K^2 = sum_i k_i sin(k_i h)/h prod_{l != i} cos^2(k_l h/2), floored
    at k^2/2, gradient i k; 2: the 7-point Laplacian and the 2-point difference), and
    an explicit 8-corner CIC readout. Float32 state like every engine, and no fused
    ``kick_drift``: the integrator's separate kick and drift run.
    """

    def __init__(self, cosmology, config):
        self.omega_m = cosmology.omega_m
        self.n_side, self.n_mesh, self.box = config.n_side, config.n_mesh, config.box_size
        self.lattice = config.mesh_factor == 1
        self.shift = 0.5 * self.box / self.n_mesh if config.mesh_factor % 2 else 0.0
        self.kicks = self.drifts = 0

    def set_state(self, displacement, momentum):
        self.displacement, self.momentum = displacement.copy(), momentum.copy()

    def _positions(self):
        n = self.n_side
        q = (np.indices((n,) * 3).reshape(3, -1).T + 0.5) * (self.box / n)
        return (q + self.displacement + self.shift) % self.box

    def _force_k(self, delta_k):
        n, h = self.n_mesh, self.box / self.n_mesh
        k = [np.fft.fftfreq(n, h / (2 * np.pi))] * 2 + [np.fft.rfftfreq(n, h / (2 * np.pi))]
        k = np.meshgrid(*k, indexing="ij")
        k2 = sum(ki**2 for ki in k)
        if self.lattice:
            a = [ki * np.sin(ki * h) / h for ki in k]
            b = [np.cos(0.5 * ki * h) ** 2 for ki in k]
            green = a[0] * b[1] * b[2] + a[1] * b[0] * b[2] + a[2] * b[0] * b[1]
            green = np.maximum(green, 0.5 * k2)
            gradient = [np.where(np.isclose(np.abs(ki) * h, np.pi), 0.0, ki) for ki in k]
        else:
            green = sum((2 * np.sin(0.5 * ki * h) / h) ** 2 for ki in k)
            gradient = [np.sin(ki * h) / h for ki in k]
        green[0, 0, 0] = np.inf  # no force at k = 0
        # F = -grad Psi with laplacian Psi = 1.5 Omega_m delta: F_k = i g 1.5 Omega_m delta / K^2.
        return [1j * g * 1.5 * self.omega_m * delta_k / green for g in gradient]

    def _readout(self, meshes, x):
        n = self.n_mesh
        u = x / (self.box / n) - 0.5  # mesh values sit at the cell centres
        lower = np.floor(u)
        t = u - lower
        lower = lower.astype(np.int64)
        out = np.zeros((len(x), len(meshes)))
        for corner in np.ndindex(2, 2, 2):
            index = tuple((lower[:, d] + corner[d]) % n for d in range(3))
            weight = np.prod([t[:, d] if corner[d] else 1 - t[:, d] for d in range(3)], axis=0)
            out += weight[:, None] * np.stack([m[index] for m in meshes], axis=1)
        return out

    def kick(self, factor):
        x = self._positions()
        counts = _cic.paint(x, self.n_mesh, self.box)
        delta_k = np.fft.rfftn(counts / counts.mean())
        shape = (self.n_mesh,) * 3
        meshes = [np.fft.irfftn(f, shape, axes=(0, 1, 2)) for f in self._force_k(delta_k)]
        self.momentum += (factor * self._readout(meshes, x)).astype(np.float32)
        self.kicks += 1

    def drift(self, factor):
        self.displacement += (factor * self.momentum.astype(np.float64)).astype(np.float32)
        self.drifts += 1

    def state(self):
        return self.displacement, self.momentum


class SpyEngine(engine.CPUEngine):
    """The CPU engine recording the factors the integrator hands it."""

    calls = []

    def kick_drift(self, kick_factor, drift_factor):
        self.calls.append(("kick_drift", kick_factor, drift_factor))
        super().kick_drift(kick_factor, drift_factor)

    def kick(self, factor):
        self.calls.append(("kick", factor))
        super().kick_drift(factor, 0.0)


@pytest.fixture
def registry(monkeypatch):
    """A private copy of the engine registry, so that test engines do not leak."""
    monkeypatch.setattr(engine, "ENGINES", dict(engine.ENGINES))
    return engine.ENGINES


COSMOLOGY = Cosmology(omega_m=0.34)


def _displacement(snapshot, n):
    q = (np.indices((n,) * 3).reshape(3, -1).T + 0.5) * (snapshot.box_size / n)
    s = snapshot.position.astype(np.float64) - q
    return s - snapshot.box_size * np.round(s / snapshot.box_size)


@pytest.mark.parametrize("mesh_factor", [1, 2])
def test_reference_engine_matches_cpu_engine(registry, mesh_factor):
    engine.register_engine("reference", ReferenceEngine)
    n = 16
    config = pm.SimulationConfig(n_side=n, box_size=40.0, seed=4, steps=5, mesh_factor=mesh_factor)
    cpu = pm.simulate(COSMOLOGY, config)
    reference = pm.simulate(COSMOLOGY, config, backend="reference")
    assert (cpu.attrs["backend"], reference.attrs["backend"]) == ("cpu", "reference")
    s_cpu, s_ref = _displacement(cpu, n), _displacement(reference, n)
    # Float32 rounding, nothing more: the CPU force meshes are float32 (round-off
    # ~1e-7 of the rms force), the reference's float64, and both store float32
    # states every step and float32 positions (ulp 3.8e-6 Mpc/h at 40 Mpc/h) at the
    # end. Measured max differences, mesh factor 1 / 2: displacement 2.5e-6 / 1.3e-6
    # of its rms (2 / 1 position ulps), velocity 6.0e-6 / 5.2e-6 of its rms.
    scale = np.sqrt(np.mean(s_cpu**2))
    np.testing.assert_allclose(s_ref, s_cpu, rtol=0, atol=1e-5 * scale)
    v_scale = np.sqrt(np.mean(cpu.velocity.astype(np.float64) ** 2))
    np.testing.assert_allclose(reference.velocity, cpu.velocity, rtol=0, atol=1e-5 * v_scale)
    # The run moved the particles far beyond that tolerance from their ICs.
    ic = initial_conditions(n, 40.0, COSMOLOGY, 4, 1.0, 2)
    assert np.max(np.abs(s_cpu - ic.displacement_at(1.0))) > 1e3 * 1e-5 * scale


def test_default_backend_is_cpu_and_runs_the_integrator_factors(registry):
    config = pm.SimulationConfig(n_side=8, box_size=30.0, seed=1, steps=3)
    assert config.backend == "cpu" and engine.ENGINES["cpu"] is engine.CPUEngine
    engine.register_engine("spy", SpyEngine)
    SpyEngine.calls = []
    spy = pm.simulate(COSMOLOGY, config, backend="spy")
    default = pm.simulate(COSMOLOGY, config)
    # Bit-identical: the default is the CPU engine, driven by the same calls.
    assert np.array_equal(spy.position, default.position)
    assert np.array_equal(spy.velocity, default.velocity)
    a = config.scale_factors()
    h = 0.5 * (a[1:] + a[:-1])
    expected = [("kick_drift", pm.kick_factor(COSMOLOGY, a[0], h[0], a[0]),
                 pm.drift_factor(COSMOLOGY, a[0], a[1], h[0]))]  # fmt: skip
    for i in (1, 2):
        expected.append(
            ("kick_drift", pm.kick_factor(COSMOLOGY, h[i - 1], h[i], a[i]),
             pm.drift_factor(COSMOLOGY, a[i], a[i + 1], h[i]))
        )  # fmt: skip
    expected.append(("kick", pm.kick_factor(COSMOLOGY, h[2], a[3], a[3])))
    assert SpyEngine.calls == [(c[0], *map(float, c[1:])) for c in expected]


def test_cpu_engine_kick_then_drift_is_its_fused_pass():
    n, box = 16, 40.0
    config = pm.SimulationConfig(n_side=n, box_size=box)
    ic = initial_conditions(n, box, COSMOLOGY, 2, 0.3, 2)
    start = ic.displacement.astype(np.float32), (ic.velocity * (0.3 / 100)).astype(np.float32)
    fused, separate = engine.CPUEngine(COSMOLOGY, config), engine.CPUEngine(COSMOLOGY, config)
    fused.set_state(*(x.copy() for x in start))
    separate.set_state(*(x.copy() for x in start))
    fused.kick_drift(0.3, 0.2)
    separate.kick(0.3)
    separate.drift(0.2)
    for a, b, initial in zip(fused.state(), separate.state(), start, strict=True):
        assert np.array_equal(a, b)
        assert not np.array_equal(a, initial)


def test_unknown_backend_is_a_one_line_error(registry):
    config = pm.SimulationConfig(n_side=8, box_size=30.0, steps=1)
    for make in (
        lambda: pm.SimulationConfig(backend="tpu"),
        lambda: pm.simulate(COSMOLOGY, config, backend="tpu"),
    ):
        with pytest.raises(BullseyeError) as error:
            make()
        message = str(error.value)
        assert "\n" not in message and "'tpu'" in message and "cpu, gpu" in message
    engine.register_engine("tpu", ReferenceEngine)
    assert pm.SimulationConfig(backend="tpu").backend == "tpu"


def test_register_engine_rejects_bad_registrations(registry):
    for name, factory in (("cpu", ReferenceEngine), ("", ReferenceEngine), ("x", None)):
        with pytest.raises(ValueError):
            engine.register_engine(name, factory)
    assert set(registry) == {"cpu", "gpu"}
