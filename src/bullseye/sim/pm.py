"""Particle-mesh N-body solver: kick-drift-kick leapfrog with FastPM factors.

Equations of motion (comoving x in Mpc/h, time variable a, H0 = 1 units):

    dx/da = p / (a^3 E(a)),        dp/da = F(x) / (a^2 E(a)),
    F = -grad Psi,                 laplacian Psi = (3/2) Omega_m delta,

with the canonical momentum p = a^2 dx/dt / H0 in Mpc/h; the peculiar velocity
is v = a dx/dt = 100 p / a km/s.

In linear theory x = q + D(a) psi(q), so F = (3/2) Omega_m D psi and
p = G_p(a) psi with G_p = a^3 E dD/da = a^2 E f D. The growth equation reads
dG_p/da = (3/2) Omega_m D / (a^2 E). The FastPM time-step factors (Feng et al.
2016, arXiv:1603.00476, eqs. 19-22) replace the integrals of the leapfrog by
the ratios that are exact for this linear solution:

    drift a0 -> a1 with p(ac):  x += p (D(a1) - D(a0)) / G_p(ac),
    kick  a0 -> a1 with F(ac):  p += F (G_p(a1) - G_p(a0)) / ((3/2) Omega_m D(ac)),

so large scales grow exactly as D(a) at any number of steps. Steps are linear
in a from ``a_start`` to 1; momenta live at the half steps.

State: float32 displacements from the Lagrangian lattice (not positions) and
float32 momenta, in Lagrangian particle order. A displacement of tens of
Mpc/h keeps a float32 resolution of ~1e-6 Mpc/h, 30x finer than a float32
position in a 341 Mpc/h box. Positions and momentum updates are formed in
float64 inside the kernels; CIC weights in the float32 of the meshes. The
order never changes, so the particle id is the array index. The state lives in
an engine (:mod:`bullseye.sim.engine`, chosen by ``SimulationConfig.backend``),
which computes the force and applies the kicks and drifts that :func:`integrate`
asks for; the default CPU engine is the force below and the fused kick and drift
of :func:`bullseye.sim._cic.kick_drift_lattice`.

Force (see docs/convergence.md for the derivation and the measurements behind
the choice): CIC paint on a mesh shifted half a cell, the lattice Green's
function of :func:`_kernels` with the exact gradient i k (zero on the Nyquist
planes), no window deconvolution, CIC readout. One Fourier pass forms all three
components; three inverse FFTs bring them to the mesh.
"""

from dataclasses import replace

import numba
import numpy as np

from .. import _fft
from . import _cic
from .config import DEFAULT_BOX_SIZE, SimulationConfig  # noqa: F401 (re-exported)

# SimulationConfig lives in .config (light: no numba), re-exported here.


# --- time-step factors (Feng et al. 2016) ------------------------------------


def momentum_growth(cosmology, a):
    """G_p(a) = a^3 E(a) dD/da = a^2 E f D: momentum of the linear mode, per unit psi.

    Dimensionless (p in Mpc/h per Mpc/h of displacement at a = 1).
    """
    a = np.asarray(a, dtype=np.float64)
    return a**2 * cosmology.efunc(a) * cosmology.growth_rate(a) * cosmology.growth(a)


def drift_factor(cosmology, a0, a1, ac):
    """FastPM drift factor (D(a1) - D(a0)) / G_p(ac); x += factor * p, in Mpc/h per Mpc/h."""
    return (cosmology.growth(a1) - cosmology.growth(a0)) / momentum_growth(cosmology, ac)


def kick_factor(cosmology, a0, a1, ac):
    """FastPM kick factor (G_p(a1) - G_p(a0)) / (1.5 Omega_m D(ac)); p += factor * F.

    F is the force of ``laplacian Psi = 1.5 Omega_m delta`` (Mpc/h); the factor is
    dimensionless.
    """
    dg = momentum_growth(cosmology, a1) - momentum_growth(cosmology, a0)
    return dg / (1.5 * cosmology.omega_m * cosmology.growth(ac))


def momentum_from_velocity(velocity, a):
    """Canonical momentum p = a v / 100 (Mpc/h) from peculiar velocity v in km/s."""
    return np.asarray(velocity, dtype=np.float64) * (a / 100.0)


# --- kernels --------------------------------------------------------------------


@numba.njit(cache=True, parallel=True)
def _lpt_state(psi1, psi2, d1, d2, p1, p2):
    """In place: psi1 <- d1 psi1 + d2 psi2 (displacement), psi2 <- p1 psi1 + p2 psi2
    (momentum), in float64 arithmetic."""
    for p in numba.prange(psi1.shape[0]):
        for d in range(3):
            a = np.float64(psi1[p, d])
            b = np.float64(psi2[p, d])
            psi1[p, d] = d1 * a + d2 * b
            psi2[p, d] = p1 * a + p2 * b


@numba.njit(cache=True, parallel=True)
def _force_components(delta_k, terms, coefficient, floor, out_x, out_y):
    """The Fourier force of all three axes in one pass (zero at k = 0):
    ``out_x``, ``out_y`` and, in place, ``delta_k`` receive
    coefficient * i g_axis w delta_k / K^2.

    ``terms[name, axis, index]`` holds per-axis factors: name 0 the true k, 1 the
    gradient g, 2 and 3 the factors a and b of K^2 = sum_i a_i prod_{l != i} b_l,
    4 a window correction w (K^2 is divided by prod w). K^2 is kept above
    ``floor * k^2``.
    """
    nx, ny, nz = delta_k.shape
    for i in numba.prange(nx):
        kx, ax, bx, gx = terms[0, 0, i], terms[2, 0, i], terms[3, 0, i], terms[1, 0, i]
        for j in range(ny):
            ky, ay, by, gy = terms[0, 1, j], terms[2, 1, j], terms[3, 1, j], terms[1, 1, j]
            kxy = kx * kx + ky * ky
            wxy = coefficient * terms[4, 0, i] * terms[4, 1, j]
            for l in range(nz):
                kz, az, bz = terms[0, 2, l], terms[2, 2, l], terms[3, 2, l]
                k2 = kxy + kz * kz
                green = ax * by * bz + ay * bx * bz + az * bx * by
                green = max(green, floor * k2)
                if k2 == 0.0:
                    green = np.inf  # no force at k = 0
                scale = wxy * terms[4, 2, l] / green
                # i * scale * delta in real arithmetic, not as complex128 products
                # (docs/benchmarks.md).
                d = delta_k[i, j, l]
                re, im = -d.imag * scale, d.real * scale
                out_x[i, j, l] = complex(re * gx, im * gx)
                out_y[i, j, l] = complex(re * gy, im * gy)
                gz = terms[1, 2, l]
                delta_k[i, j, l] = complex(re * gz, im * gz)


@numba.njit(cache=True, parallel=True)
def _positions(displacement, n_side, cell, box_size, out):
    n2 = n_side * n_side
    for p in numba.prange(displacement.shape[0]):
        index = (p // n2, (p // n_side) % n_side, p % n_side)
        for d in range(3):
            x = (index[d] + 0.5) * cell + np.float64(displacement[p, d])
            x = x % box_size
            value = np.float32(x)
            if value >= np.float32(box_size):
                value = np.float32(0.0)
            out[p, d] = value


def lattice_positions(displacement, n_side, box_size, out=None):
    """Positions (float32, Mpc/h, wrapped into [0, box_size)) of lattice-displaced particles.

    ``out`` may be ``displacement`` itself (float32): converted in place.
    """
    if out is None:
        out = np.empty((len(displacement), 3), dtype=np.float32)
    _positions(displacement, int(n_side), box_size / n_side, float(box_size), out)
    return out


def _kernels(n_mesh, box_size, kernel, deconvolve):
    """Per-axis factors of the Fourier force kernel (see :func:`_force_components`).

    ``"lattice"`` (default): exact gradient i k and
    K^2 = sum_i k_i s_i prod_{l != i} c_l^2, s = sin(k h)/h, c = cos(k h/2), h the
    cell: the linear response of a CIC-painted, CIC-read particle lattice that sits
    half a cell off the mesh nodes, so that the force on a slightly displaced
    lattice is exactly (3/2) Omega_m psi at every k (docs/convergence.md).
    ``"exact"``: -1/k^2 and i k. ``"fd"``: the 7-point discrete Laplacian
    (2 sin(k h/2)/h)^2 and the 2-point central difference sin(k h)/h.
    ``deconvolve`` CIC windows (0, 1 or 2) are divided out.
    """
    cell = box_size / n_mesh
    terms = np.ones((5, 3, n_mesh), dtype=np.float64)
    for axis, real in enumerate((False, False, True)):
        k = _fft.wavenumbers(n_mesh, box_size, real=real)
        m = len(k)
        g = k.copy()
        if n_mesh % 2 == 0:
            # The Nyquist plane has no real-valued i k: zero it.
            g[np.isclose(np.abs(k) * cell, np.pi)] = 0.0
        if kernel == "lattice":
            a = k * np.sin(k * cell) / cell
            b = np.cos(0.5 * k * cell) ** 2
        elif kernel == "exact":
            a = k**2
            b = np.ones(m)
        elif kernel == "fd":
            g = np.sin(k * cell) / cell
            a = (2 * np.sin(0.5 * k * cell) / cell) ** 2
            b = np.ones(m)
        else:
            raise ValueError(f"unknown force kernel {kernel!r}")
        terms[0, axis, :m] = k
        terms[1, axis, :m] = g
        terms[2, axis, :m] = a
        terms[3, axis, :m] = b
        terms[4, axis, :m] = np.sinc(k * cell / (2 * np.pi)) ** (-2.0 * deconvolve)
    return terms


class _MeshForce:
    """The PM force: CIC paint, Fourier Poisson solve and gradient, CIC readout.

    Memory (n = n_mesh, float32 reals of 4 n^3 bytes, complex64 half meshes of
    8 n^2 (n/2 + 1) bytes): the density mesh lives until its FFT; one Fourier
    pass turns the transform into the z force in place and fills two more half
    meshes with the x and y forces; each is inverse-transformed in its own
    memory (no temporary copy) and freed as soon as its real mesh exists; the
    three real force components are read at one CIC stencil per particle. The
    meshes are not kept from kick to kick: the time saved did not pay for the
    memory at the peak (docs/benchmarks.md).
    """

    def __init__(self, n_side, n_mesh, box_size, omega_m, kernel=None, deconvolve=0):
        self.n_side = n_side
        self.n_mesh = n_mesh
        self.box_size = box_size
        self.omega_m = omega_m
        mesh_factor = n_mesh // n_side
        if kernel is None:
            kernel = "lattice" if mesh_factor == 1 else "fd"
        self.kernel = kernel
        self.terms = _kernels(n_mesh, box_size, kernel, deconvolve)
        self.floor = 0.5 if kernel == "lattice" else 0.0
        # With an odd mesh factor the lattice points fall on mesh nodes, where the
        # CIC weights have a kink; painting on a mesh shifted by half a cell keeps
        # the lattice's response linear.
        self.shift = 0.5 * box_size / n_mesh if mesh_factor % 2 else 0.0

    def density(self, displacement):
        """Particle count per cell (float32 mesh) on the shifted mesh."""
        return _cic.paint_lattice(
            displacement, self.n_side, self.n_mesh, self.box_size, offset=self.shift
        )

    def forces(self, displacement):
        """The three real force meshes F = -grad Psi, laplacian Psi = 1.5 Omega_m delta (Mpc/h)."""
        shape = (self.n_mesh,) * 3
        force_z = _fft.rfftn(self.density(displacement))
        # delta = count / mean - 1; the -1 only touches k = 0, which has no force.
        mean = self.n_side**3 / self.n_mesh**3
        force_k = [np.empty_like(force_z), np.empty_like(force_z), force_z]
        del force_z
        _force_components(
            force_k[2], self.terms, 1.5 * self.omega_m / mean, self.floor, force_k[0], force_k[1]
        )
        # Each half mesh is transformed in its own memory and freed as soon as its
        # real mesh exists.
        return tuple(_fft.irfftn(force_k.pop(0), shape, overwrite=True) for _ in range(3))

    def kick(self, displacement, momentum, factor, drift=0.0):
        """momentum += factor * F(x), then displacement += drift * momentum (one pass)."""
        force = self.forces(displacement)
        _cic.kick_drift_lattice(
            force, displacement, self.n_side, self.box_size, momentum, factor, drift, self.shift
        )


def integrate(engine, cosmology, scale_factors, progress=None):
    """Kick-drift-kick integration with FastPM factors of the state an engine holds.

    The integrator forms the factors; the engine (:class:`bullseye.sim.engine.Engine`)
    owns the particles, computes the force and applies each kick and drift, so the
    particle arrays never pass through here.

    Parameters
    ----------
    engine : Engine
        Holds the state at ``scale_factors[0]`` (displacement from the Lagrangian
        lattice and canonical momentum p = a^2 dx/dt / H0, both Mpc/h). Its fused
        ``kick_drift(kick_factor, drift_factor)`` is used where it has one.
    cosmology : Cosmology
        Provides ``growth``, ``growth_rate``, ``efunc`` and ``omega_m``.
    scale_factors : (steps + 1,) array
        Step boundaries; positions are synchronised at each, momenta at the midpoints
        in between (and at the last boundary on return).
    progress : object with ``update()``, optional
        Called once per step.
    """
    a = np.asarray(scale_factors, dtype=np.float64)
    half = 0.5 * (a[1:] + a[:-1])
    steps = len(a) - 1
    kick_drift = getattr(engine, "kick_drift", None)
    # K(a0 -> h0) D(a0 -> a1) | K(h0 -> h1) D(a1 -> a2) | ... | K(h_{s-1} -> a_s),
    # kick i with the force at a_i.
    for i in range(steps + 1):
        start = a[0] if i == 0 else half[i - 1]
        end = half[i] if i < steps else a[-1]
        factor = float(kick_factor(cosmology, start, end, a[i]))
        if i == steps:
            engine.kick(factor)
        else:
            drift = float(drift_factor(cosmology, a[i], a[i + 1], half[i]))
            if kick_drift is not None:
                kick_drift(factor, drift)
            else:
                engine.kick(factor)
                engine.drift(drift)
        if progress is not None and i > 0:
            progress.update()


def _run_attributes(cosmology, config):
    """The snapshot's record of the run: spectrum (gamma in h/Mpc) and settings."""
    # A non-BBKS spectrum is named, so that snapshot.cosmology() rebuilds it; BBKS runs
    # keep the attributes they always had.
    spectrum = {} if cosmology.spectrum == "bbks" else {"spectrum": str(cosmology.spectrum)}
    return {
        **spectrum,
        "sigma8": float(cosmology.sigma8),
        "gamma": float(cosmology.gamma),
        "n_s": float(cosmology.n_s),
        "n_side": int(config.n_side),
        "seed": int(config.seed),
        "a_start": float(config.a_start),
        "steps": int(config.steps),
        "mesh_factor": int(config.mesh_factor),
        "lpt_order": int(config.lpt_order),
        "backend": str(config.backend),
        **({} if config.a_end == 1.0 else {"a_end": float(config.a_end)}),
    }


def simulate(cosmology, config, progress=None, backend=None):
    """Run a particle-mesh simulation from initial conditions at ``a_start`` to ``a_end``
    (default a = 1).

    Parameters
    ----------
    cosmology : Cosmology
        Background and linear spectrum (sigma8 at a = 1, BBKS shape gamma in h/Mpc).
    config : SimulationConfig
        Particles, box, seed, start, steps, mesh, backend.
    progress : object with ``update()``, optional
        Called once per step (e.g. :class:`bullseye._progress.Progress`).
    backend : str, optional
        Engine to run (:data:`bullseye.sim.engine.ENGINES`), in place of
        ``config.backend``; the snapshot records the one that ran.

    Returns
    -------
    Snapshot
        Particles at ``a_end`` (positions Mpc/h, velocities km/s, Lagrangian ids;
        ``scale_factor`` a_end), ``delta_linear`` at a = 1 (the linear field's shape, as
        Lagrangian tagging uses it), source ``"bullseye"``, and the run attributes
        (with the engine's ``provenance()``, e.g. the JAX engine's ``device``).
    """
    from .engine import make_engine
    from .ic import initial_conditions
    from .snapshot import Snapshot

    if backend is not None:
        config = replace(config, backend=backend)
    engine = make_engine(cosmology, config)  # an unknown backend fails before the ICs
    n = config.n_side
    box = float(config.box_size)
    ic = initial_conditions(n, box, cosmology, config.seed, config.a_start, config.lpt_order)
    a0 = config.a_start
    d2 = float(cosmology.growth2(a0)) if config.lpt_order == 2 else 0.0
    # p = a v / 100 with v = a H (f D psi1 + f2 D2 psi2) km/s (H in km/s per Mpc/h).
    p_per_v = a0 * a0 * float(cosmology.hubble(a0)) / 100.0
    p2 = p_per_v * float(cosmology.growth_rate2(a0)) * d2 if config.lpt_order == 2 else 0.0
    # psi1 becomes the displacement x - q (float32, not wrapped), psi2 the momentum:
    # no copies of the (N, 3) fields.
    displacement, momentum = ic.psi1, ic.psi2
    _lpt_state(
        displacement,
        momentum,
        float(cosmology.growth(a0)),
        d2,
        p_per_v * float(cosmology.growth_rate(a0) * cosmology.growth(a0)),
        p2,
    )
    delta_linear = np.asarray(ic.delta_linear, dtype=np.float32)
    del ic
    engine.set_state(displacement, momentum)
    del displacement, momentum
    integrate(engine, cosmology, config.scale_factors(), progress)
    displacement, momentum = engine.state()
    attrs = {**_run_attributes(cosmology, config), **getattr(engine, "provenance", dict)()}
    del engine
    position = lattice_positions(displacement, n, box, out=displacement)
    del displacement
    a_end = float(config.a_end)
    momentum *= np.float32(100.0 / a_end)  # v = 100 p / a km/s, in place
    return Snapshot(
        box_size=box,
        scale_factor=a_end,
        omega_m=float(cosmology.omega_m),
        omega_lambda=float(cosmology.omega_lambda),
        h=float(cosmology.h),
        position=position,
        velocity=momentum,
        id=np.arange(n**3, dtype=np.uint64),
        delta_linear=delta_linear,
        source="bullseye",
        attrs=attrs,
    )
