"""The PM solver against things it cannot fake: the Zel'dovich solution (analytic
linear force), linear growth at tiny amplitude, conservation laws, determinism."""

import numba
import numpy as np
import pytest

from bullseye import _fft
from bullseye.sim import _cic, pm
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.engine import CPUEngine
from bullseye.sim.ic import initial_conditions

#: Tiny amplitude: second-order terms ~0.1% of the lowest modes' displacement, while
#: float32 positions (ulp 8e-6 Mpc/h) still resolve the 2e-3 Mpc/h displacements.
SIGMA8_TINY = 0.003
MODELS = {"high": Cosmology(omega_m=1.0), "low": Cosmology(omega_m=0.34)}

#: The lowest shells: (1,0,0)-type, (1,1,0)-type and (1,1,1)-type modes.
LOWEST_MODES = [
    (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1), (0, 1, 1),
    (1, -1, 0), (1, 1, 1), (1, -1, 1),
]  # fmt: skip


def _lattice_modes(field, n, component=None):
    """Fourier modes of a per-particle field on the Lagrangian grid (id order)."""
    out = []
    for mode in LOWEST_MODES:
        axis = int(np.argmax(np.abs(mode))) if component is None else component
        fk = _fft.rfftn(field[:, axis].astype(np.float64).reshape(n, n, n))
        out.append(fk[mode[0] % n, mode[1] % n, mode[2]])
    return np.array(out)


def _displacement(snapshot, n):
    q = (np.indices((n,) * 3).reshape(3, -1).T + 0.5) * (snapshot.box_size / n)
    s = snapshot.position.astype(np.float64) - q
    return s - snapshot.box_size * np.round(s / snapshot.box_size)


class LinearEngine:
    """The linear force F = 1.5 Omega_m (x - q) on a float64 state; ``fused`` adds
    the optional ``kick_drift``, so both paths of the integrator are run."""

    def __init__(self, omega_m, fused):
        self.omega_m = omega_m
        if fused:
            self.kick_drift = lambda kick, drift: (self.kick(kick), self.drift(drift))

    def set_state(self, displacement, momentum):
        self.displacement, self.momentum = displacement, momentum

    def kick(self, factor):
        self.momentum += factor * 1.5 * self.omega_m * self.displacement

    def drift(self, factor):
        self.displacement += factor * self.momentum

    def state(self):
        return self.displacement, self.momentum


@pytest.mark.parametrize("fused", [False, True])
@pytest.mark.parametrize("model", sorted(MODELS))
@pytest.mark.parametrize("steps", [1, 4, 17])
def test_integrator_with_linear_force_reproduces_zeldovich(model, steps, fused):
    # In linear theory F = 1.5 Omega_m (x - q); the FastPM factors must then give
    # x - q = D psi and p = G_p psi at a = 1 for any number of steps.
    cosmology = MODELS[model]
    rng = np.random.default_rng(5)
    psi = rng.standard_normal((1000, 3))
    a0 = 0.02
    engine = LinearEngine(cosmology.omega_m, fused)
    engine.set_state(cosmology.growth(a0) * psi, pm.momentum_growth(cosmology, a0) * psi)
    pm.integrate(engine, cosmology, np.linspace(a0, 1.0, steps + 1))
    displacement, momentum = engine.state()
    # float64 state: round-off of a few dozen operations.
    np.testing.assert_allclose(displacement, psi, rtol=0, atol=1e-13)
    np.testing.assert_allclose(momentum, pm.momentum_growth(cosmology, 1.0) * psi, atol=1e-13)


def test_integrator_calls_progress_once_per_step():
    calls = []

    class Progress:
        def update(self):
            calls.append(1)

    engine = LinearEngine(1.0, fused=True)
    engine.set_state(np.zeros((4, 3)), np.zeros((4, 3)))
    pm.integrate(engine, MODELS["high"], np.linspace(0.1, 1.0, 6), Progress())
    assert len(calls) == 5


@pytest.mark.parametrize("mesh_factor", [1, 2])
@pytest.mark.parametrize("mode", [(1, 0, 0), (0, 1, 0), (1, 1, 0), (1, -1, 1), (2, 1, 0)])
def test_pm_force_on_a_displaced_lattice_is_linear_force(mesh_factor, mode):
    # A small longitudinal displacement psi of the lattice must feel F = 1.5 Omega_m psi.
    n, box = 16, 100.0
    q = (np.indices((n,) * 3).reshape(3, -1).T + 0.5) * (box / n)
    k = 2 * np.pi * np.array(mode) / box
    psi = 5e-2 * np.outer(np.sin(q @ k + 0.4), k / np.linalg.norm(k)).astype(np.float32)
    force = pm._MeshForce(n, n * mesh_factor, box, omega_m=1.0)
    momentum = np.zeros((n**3, 3), dtype=np.float64)
    force.kick(psi, momentum, 1.0)  # drift 0: psi unchanged
    ratio = np.sum(momentum * psi) / (1.5 * np.sum(psi.astype(np.float64) ** 2))
    # mesh_factor 1 ("lattice" kernel): exact at every k in the linear lattice regime,
    # up to the float32 mesh (measured < 1e-5) and third order in psi / cell = 8e-3.
    # mesh_factor 2 ("fd" kernel): exact for axis modes; off axis an O((k h)^2) error
    # (h = 3.1 Mpc/h here; measured -1.9%, -3.8%, -3.0% for the last three modes).
    on_axis = np.count_nonzero(mode) == 1
    tolerance = 2e-5 if mesh_factor == 1 or on_axis else 0.05
    assert abs(ratio - 1) < tolerance


@pytest.mark.parametrize("model", sorted(MODELS))
@pytest.mark.parametrize("steps", [2, 7])
def test_tiny_amplitude_lowest_modes_grow_exactly(model, steps):
    # sigma8 = 0.003: linear everywhere, so the lowest-k modes of the displacement
    # must equal the 2LPT prediction D psi1 + D2 psi2 at a = 1, and the velocities
    # a H (f D psi1 + f2 D2 psi2), i.e. div v = -a H f delta at linear order, to 0.1%.
    base = MODELS[model]
    cosmology = Cosmology(omega_m=base.omega_m, sigma8=SIGMA8_TINY)
    n, box = 32, 256.0 / 3.0
    config = pm.SimulationConfig(n_side=n, box_size=box, seed=3, a_start=0.05, steps=steps)
    snapshot = pm.simulate(cosmology, config)
    ic = initial_conditions(n, box, cosmology, 3, 1.0, 2)
    expected = _lattice_modes(ic.displacement_at(1.0), n)
    measured = _lattice_modes(_displacement(snapshot, n), n)
    np.testing.assert_allclose((measured / expected).real, 1.0, atol=1e-3)
    assert np.all(np.abs((measured / expected).imag) < 1e-3)
    velocity = _lattice_modes(snapshot.velocity, n)
    expected_velocity = _lattice_modes(ic.velocity_at(1.0), n)
    np.testing.assert_allclose((velocity / expected_velocity).real, 1.0, atol=1e-3)
    # The linear part alone: v = a H f (x - q), up to the 2LPT term (f2 = 2 f).
    aHf = float(cosmology.hubble(1.0) * cosmology.growth_rate(1.0))
    np.testing.assert_allclose((velocity / (aHf * measured)).real, 1.0, atol=1e-2)


def test_run_to_a_end_grows_and_moves_as_linear_theory_at_a_end():
    # A snapshot at a_end = 0.5 (a survey's epoch): the lowest modes equal the 2LPT
    # displacement at a = 0.5 and the velocities a H f psi there, not at a = 1; the
    # snapshot says its epoch, and the run's record names a_end.
    cosmology = Cosmology(omega_m=0.34, omega_lambda=0.66, sigma8=SIGMA8_TINY)
    n, box, a_end = 32, 256.0 / 3.0, 0.5
    config = pm.SimulationConfig(n_side=n, box_size=box, seed=3, steps=7, a_end=a_end)
    snapshot = pm.simulate(cosmology, config)
    assert snapshot.scale_factor == a_end and snapshot.attrs["a_end"] == a_end
    ic = initial_conditions(n, box, cosmology, 3, 1.0, 2)
    measured = _lattice_modes(_displacement(snapshot, n), n)
    expected = _lattice_modes(ic.displacement_at(a_end), n)
    np.testing.assert_allclose((measured / expected).real, 1.0, atol=1e-3)
    velocity = _lattice_modes(snapshot.velocity, n)
    np.testing.assert_allclose(
        (velocity / _lattice_modes(ic.velocity_at(a_end), n)).real, 1, atol=1e-3
    )
    # against a = 1 the displacement differs by D(0.5) / D(1) ~ 0.56: a wrong epoch fails
    growth = float(cosmology.growth(a_end) / cosmology.growth(1.0))
    one = _lattice_modes(ic.displacement_at(1.0), n)
    np.testing.assert_allclose((measured / one).real, growth, atol=1e-3)
    assert "a_end" not in pm.SimulationConfig().record()  # older runs keep their keys


@pytest.mark.slow
def test_big_box_fundamental_modes_linear_at_sigma8_093():
    # 1000 Mpc/h at 32^3: k_f = 0.006 h/Mpc is linear at sigma8 = 0.93, so the
    # evolved density at the lowest shells equals the linear field of the same seed.
    # Measurement: CIC paint on a mesh shifted by half a cell (the final particles
    # are still near the lattice points, where unshifted CIC has a kink), window
    # divided out, shell-averaged cross ratio (single modes scatter by ~1-4% from
    # mode coupling to the 31 Mpc/h cells; the shell averages by 0.5%).
    n, box = 32, 1000.0
    cosmology = Cosmology(omega_m=1.0)
    snapshot = pm.simulate(cosmology, pm.SimulationConfig(n_side=n, box_size=box, seed=11))
    offset = 0.5 * box / n
    counts = _cic.paint(snapshot.position.astype(np.float64) + offset, n, box)
    evolved = _fft.rfftn(counts / counts.mean() - 1)
    linear = _fft.rfftn(snapshot.delta_linear.astype(np.float64))
    for shell in (1, 2, 3):
        cross = power = 0.0
        for mode in LOWEST_MODES:
            if np.sum(np.abs(mode)) != shell:
                continue
            k = 2 * np.pi * np.array(mode) / box
            window = np.prod(np.sinc(k * box / n / (2 * np.pi)) ** 2)
            index = (mode[0] % n, mode[1] % n, mode[2])
            shifted = evolved[index] * np.exp(1j * k.sum() * offset) / window
            cross += (shifted * np.conj(linear[index])).real
            power += abs(linear[index]) ** 2
        assert cross / power == pytest.approx(1.0, abs=0.01), shell


def test_mass_and_momentum_conserved():
    n, box = 16, 64.0
    cosmology = Cosmology(omega_m=1.0)
    ic = initial_conditions(n, box, cosmology, 7, 0.1, 2)
    # The state of the CPU engine: float32, as simulate() hands it over.
    displacement = ic.displacement.astype(np.float32)
    momentum = (ic.velocity * (0.1 / 100)).astype(np.float32)
    config = pm.SimulationConfig(n_side=n, box_size=box, a_start=0.1, steps=10)
    engine = CPUEngine(cosmology, config)
    engine.set_state(displacement, momentum)
    p_rms = np.sqrt(np.mean(momentum.astype(np.float64) ** 2))
    pm.integrate(engine, cosmology, config.scale_factors())
    displacement, momentum = engine.state()
    # Mass: every particle's weights sum to 1 (float32 mesh, ~1e-7 per cell).
    density = engine.force.density(displacement)
    assert density.sum(dtype=np.float64) == pytest.approx(n**3, rel=1e-5)
    # Momentum: paint/readout adjoint and an odd gradient kernel give zero net force,
    # up to float32 mesh and FFT round-off (~1e-6 of the rms per kick).
    momentum = momentum.astype(np.float64)
    p_rms_end = np.sqrt(np.mean(momentum**2))
    assert np.all(np.abs(momentum.mean(axis=0)) < 1e-5 * p_rms_end)
    assert p_rms_end > 2 * p_rms  # the run did something


def test_bit_identical_for_threads_and_reruns():
    cosmology = Cosmology(omega_m=0.34)
    config = pm.SimulationConfig(n_side=16, box_size=40.0, seed=2, steps=3)
    saved_numba, saved_fft = numba.get_num_threads(), _fft.workers()
    runs = []
    try:
        for threads in (1, 2, 2):
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            _fft.set_workers(threads)
            runs.append(pm.simulate(cosmology, config))
    finally:
        numba.set_num_threads(saved_numba)
        _fft.set_workers(saved_fft)
    for other in runs[1:]:
        assert np.array_equal(runs[0].position, other.position)
        assert np.array_equal(runs[0].velocity, other.velocity)


def test_snapshot_contract():
    cosmology = Cosmology(omega_m=0.34, sigma8=0.8, gamma=0.2)
    config = pm.SimulationConfig(n_side=8, box_size=30.0, seed=1, steps=2, mesh_factor=2)
    snap = pm.simulate(cosmology, config)
    assert snap.position.dtype == np.float32 and snap.position.shape == (512, 3)
    assert snap.position.min() >= 0 and snap.position.max() < np.float32(30.0)
    assert snap.velocity.dtype == np.float32
    assert np.array_equal(snap.id, np.arange(512, dtype=np.uint64))
    assert snap.delta_linear.shape == (8, 8, 8) and snap.scale_factor == 1.0
    assert snap.attrs == {
        "sigma8": 0.8, "gamma": 0.2, "n_s": 1.0, "n_side": 8, "seed": 1, "a_start": 0.05,
        "steps": 2, "mesh_factor": 2, "lpt_order": 2, "backend": "cpu",
    }  # fmt: skip
    assert (snap.omega_m, snap.omega_lambda, snap.source) == (0.34, 0.0, "bullseye")


@pytest.mark.parametrize(
    "kwargs", [{"n_side": 0}, {"n_side": 2.5}, {"box_size": -1.0}, {"steps": 0},
               {"a_start": 1.5}, {"mesh_factor": 0}, {"lpt_order": 3}, {"seed": -1},
               {"backend": "nope"}, {"backend": 3}, {"a_end": 0.01}, {"a_end": 1.2}],
)  # fmt: skip
def test_config_rejects_bad_values(kwargs):
    from bullseye import BullseyeError

    with pytest.raises(BullseyeError):
        pm.SimulationConfig(**kwargs)
