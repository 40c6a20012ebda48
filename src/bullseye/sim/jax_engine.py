"""The ``"gpu"`` PM engine: the CPU engine's force, in JAX, with the particles on the device.

JAX (not CuPy or numba-cuda) because its CPU backend runs the same jitted code,
so the tests check this engine against the CPU engine on any machine, and XLA
fuses the elementwise work (CIC stencils, the Fourier kernel, the kick and
drift updates) into the scatter, gather and FFT kernels without hand-written
CUDA. The engine runs on JAX's default device: the GPU where JAX sees one, else
the CPU.

The physics is :class:`bullseye.sim.pm._MeshForce`'s, taken from it rather than
restated: the same mesh, the same half-cell shift, the same per-axis factors of
the Green's function, gradient and window (:func:`bullseye.sim.pm._kernels`), the
same K^2 floor and the same CIC rule as :func:`bullseye.sim._cic_reference.cic_weights`.
Per kick: CIC scatter-add of the particles onto the mesh, one real FFT, one
fused Fourier pass forming the three force components, three inverse FFTs, CIC
readout at each particle, and the momentum (and, fused, displacement) update.

Precision: float32 throughout, as the CPU engine stores its state and meshes.
The CPU kernels form a particle's mesh coordinate ``u = i*step + origin +
s/cell`` in float64; here it is split into the exact integer ``i*step +
floor(origin)`` (int32) and the float32 fraction ``(origin - floor(origin)) +
s/cell`` of at most tens of cells, so the CIC weights carry the displacement's
own float32 resolution (~1e-6 cell) rather than that of a coordinate of
hundreds of cells. Mesh indices are int32: meshes up to 1290^3 cells.

The particle state lives in two device arrays from :meth:`JaxEngine.set_state`
to :meth:`JaxEngine.state`; every update donates them, so a step holds one
copy of the state, not two.
"""

import functools
import os
from typing import NamedTuple

# A study may run several worker processes on one GPU: none may take 75% of the
# device's memory up front (JAX's default). Set before jax is imported.
os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from .._errors import BullseyeError  # noqa: E402
from ._cic import _lattice_geometry  # noqa: E402
from .pm import _MeshForce  # noqa: E402

#: Largest mesh side whose flat cell index fits int32.
MAX_MESH = 1290


def device_name(device=None):
    """The device JAX runs on, in words (``"cpu"``, ``"gpu NVIDIA H100 80GB HBM3"``)."""
    device = device or jax.devices()[0]
    kind = str(device.device_kind)
    return device.platform if kind == device.platform else f"{device.platform} {kind}"


class _Geometry(NamedTuple):
    """One mesh and lattice: static sizes (``n_side``, ``n_mesh``, the lattice step and
    first cell in mesh cells) and float32 device values, so that runs of one size share
    their compiled steps whatever the box and cosmology."""

    n_side: int
    n_mesh: int
    step: int
    origin_cell: int
    values: tuple  # (origin fraction, 1/cell, coefficient, K^2 floor) as float32 scalars
    terms: tuple  # terms[name][axis], per-axis Fourier factors (pm._force_components)


def _geometry(force):
    """The :class:`_Geometry` of a :class:`~bullseye.sim.pm._MeshForce`."""
    n_side, n_mesh = int(force.n_side), int(force.n_mesh)
    step, origin, inv_cell = _lattice_geometry(n_side, n_mesh, force.box_size, force.shift)
    if step != round(step):
        raise ValueError("the lattice step must be a whole number of mesh cells")
    # delta = count / mean - 1; the -1 only touches k = 0, which has no force.
    coefficient = 1.5 * force.omega_m / (n_side**3 / n_mesh**3)
    values = (origin - np.floor(origin), inv_cell, coefficient, force.floor)
    shapes = ((-1, 1, 1), (1, -1, 1), (1, 1, -1))
    lengths = (n_mesh, n_mesh, n_mesh // 2 + 1)
    # terms[name, axis]: 0 k (h/Mpc), 1 gradient, 2 and 3 the factors a, b of K^2,
    # 4 the window correction (pm._force_components).
    terms = tuple(
        tuple(jnp.asarray(force.terms[name, axis, :m].reshape(shape), dtype=jnp.float32)
              for axis, (m, shape) in enumerate(zip(lengths, shapes, strict=True)))
        for name in range(5)
    )  # fmt: skip
    return _Geometry(
        n_side, n_mesh, int(round(step)), int(np.floor(origin)),
        tuple(jnp.float32(v) for v in values), terms,
    )  # fmt: skip


def _stencils(g, displacement):
    """Per axis, the CIC cells (int32, lower and upper) and weights (float32, lower
    and upper) of every particle, as (n, n, n) arrays in lattice order; the rule of
    :func:`~bullseye.sim._cic_reference.cic_weights`."""
    n = g.n_side
    shape = (n, n, n)
    s = displacement.reshape(n, n, n, 3)
    origin_fraction, inv_cell = g.values[:2]
    axes = []
    for axis in range(3):
        lattice = jax.lax.broadcasted_iota(jnp.int32, shape, axis)
        u = origin_fraction + s[..., axis] * inv_cell
        f = jnp.floor(u)
        upper_weight = u - f  # exact in float32
        lower = jnp.remainder(lattice * g.step + g.origin_cell + f.astype(jnp.int32), g.n_mesh)
        upper = jnp.where(lower == g.n_mesh - 1, 0, lower + 1)
        axes.append(((lower, upper), (1 - upper_weight, upper_weight)))
    return axes


def _corners(g, displacement):
    """The 8 flat cell indices (int32) and CIC weights (float32) of every particle,
    each of shape (N, 8)."""
    (x, wx), (y, wy), (z, wz) = _stencils(g, displacement)
    m = g.n_mesh
    cells, weights = [], []
    for a in range(2):
        for b in range(2):
            row = (x[a] * m + y[b]) * m
            plane = wx[a] * wy[b]
            for c in range(2):
                cells.append(row + z[c])
                weights.append(plane * wz[c])
    return (
        jnp.stack(cells, axis=-1).reshape(-1, 8),
        jnp.stack(weights, axis=-1).reshape(-1, 8),
    )


def _paint(g, displacement):
    """Particle count per cell (float32, (n_mesh,)*3) by CIC scatter-add."""
    cells, weights = _corners(g, displacement)
    mesh = jnp.zeros(g.n_mesh**3, dtype=jnp.float32)
    mesh = mesh.at[cells.reshape(-1)].add(weights.reshape(-1), mode="promise_in_bounds")
    return mesh.reshape((g.n_mesh,) * 3)


def _fourier_force(g, delta_k):
    """The three Fourier force components coefficient * i g_axis w delta_k / K^2
    (zero at k = 0), the kernel of :func:`bullseye.sim.pm._force_components`."""
    k, gradient, a, b, window = g.terms
    coefficient, floor = g.values[2:]
    k2 = k[0] * k[0] + k[1] * k[1] + k[2] * k[2]
    green = a[0] * b[1] * b[2] + a[1] * b[0] * b[2] + a[2] * b[0] * b[1]
    green = jnp.maximum(green, floor * k2)
    scale = coefficient * window[0] * window[1] * window[2] / green
    scale = jnp.where(k2 == 0, jnp.float32(0), scale)
    re, im = -jnp.imag(delta_k) * scale, jnp.real(delta_k) * scale
    return [jax.lax.complex(re * gradient[axis], im * gradient[axis]) for axis in range(3)]


def _force(g, displacement):
    """F = -grad Psi (Mpc/h), laplacian Psi = 1.5 Omega_m delta, read by CIC at every
    particle: (N, 3) float32."""
    shape = (g.n_mesh,) * 3
    delta_k = jnp.fft.rfftn(_paint(g, displacement))
    meshes = [jnp.fft.irfftn(f, s=shape).reshape(-1) for f in _fourier_force(g, delta_k)]
    cells, weights = _corners(g, displacement)
    # The cells are in bounds by construction: no bounds test in the gathers (it
    # halves the readout time of XLA's CPU backend).
    return jnp.stack(
        [jnp.sum(mesh.at[cells].get(mode="promise_in_bounds") * weights, axis=-1)
         for mesh in meshes],
        axis=-1,
    )  # fmt: skip


def _static(function):
    """``function(g, ...)`` jitted with the sizes of ``g`` static, the state donated."""

    def split(sizes, arrays, *args):
        return function(_Geometry(*sizes, *arrays), *args)

    jitted = jax.jit(split, static_argnums=0, donate_argnums=(2, 3))
    return lambda g, *args: jitted(tuple(g[:4]), tuple(g[4:]), *args)


@_static
def _kick_drift(g, displacement, momentum, kick, drift):
    momentum = momentum + kick * _force(g, displacement)
    return displacement + drift * momentum, momentum


@functools.partial(jax.jit, donate_argnums=(0, 1))
def _drift(displacement, momentum, drift):
    return displacement + drift * momentum, momentum


@functools.partial(jax.jit, static_argnums=0)
def _force_only(sizes, arrays, displacement):
    return _force(_Geometry(*sizes, *arrays), displacement)


class JaxEngine:
    """The PM engine of backend ``"gpu"``: :class:`bullseye.sim.pm._MeshForce`'s force
    in JAX on its default device, the state in device memory for the whole run.

    Parameters
    ----------
    cosmology : Cosmology
        Provides ``omega_m``.
    config : SimulationConfig
        ``n_side``, ``box_size`` (Mpc/h) and the mesh (``n_mesh`` cells per side).
    """

    def __init__(self, cosmology, config):
        if config.n_mesh > MAX_MESH:
            raise BullseyeError(
                f"the gpu backend takes meshes of at most {MAX_MESH}^3 cells, got {config.n_mesh}^3"
            )
        self.n_side = int(config.n_side)
        force = _MeshForce(self.n_side, config.n_mesh, float(config.box_size), cosmology.omega_m)
        self.geometry = _geometry(force)
        self.device = jax.devices()[0]
        self.displacement = self.momentum = None

    def set_state(self, displacement, momentum):
        """Take the initial state (float32 (N, 3), Mpc/h) to the device."""
        shape = (self.n_side**3, 3)
        for name, array in (("displacement", displacement), ("momentum", momentum)):
            if array.shape != shape or array.dtype != np.float32:
                raise ValueError(f"{name} must be float32 of shape {shape}")
        self.displacement = jax.device_put(displacement, self.device)
        self.momentum = jax.device_put(momentum, self.device)

    def kick_drift(self, kick_factor, drift_factor):
        """``momentum += kick_factor * F(x)``, then ``displacement += drift_factor *
        momentum``, in one jitted pass (factors as in :class:`~bullseye.sim.engine.Engine`)."""
        self.displacement, self.momentum = _kick_drift(
            self.geometry, self.displacement, self.momentum,
            np.float32(kick_factor), np.float32(drift_factor),
        )  # fmt: skip

    def kick(self, factor):
        """``momentum += factor * F(x)`` (dimensionless FastPM kick factor)."""
        # The fused step with no drift (displacement + 0 * momentum is the
        # displacement): one compiled step, not two.
        self.kick_drift(factor, 0.0)

    def drift(self, factor):
        """``displacement += factor * momentum`` (FastPM drift factor, Mpc/h per Mpc/h)."""
        self.displacement, self.momentum = _drift(
            self.displacement, self.momentum, np.float32(factor)
        )

    def force(self, displacement):
        """The force F (Mpc/h, float32 (N, 3) numpy) at lattice displacements
        ``displacement`` (Mpc/h), without touching the state."""
        g = self.geometry
        displacement = jax.device_put(displacement, self.device)
        return np.asarray(_force_only(tuple(g[:4]), tuple(g[4:]), displacement))

    def block_until_ready(self):
        """Wait for the device to finish the queued steps (for timing)."""
        jax.block_until_ready((self.displacement, self.momentum))

    def provenance(self):
        """Snapshot attributes naming where the run was computed: ``{"device": ...}``."""
        return {"device": device_name(self.device)}

    def state(self):
        """``(displacement, momentum)``: writable float32 numpy copies, Mpc/h."""
        return np.array(self.displacement), np.array(self.momentum)
