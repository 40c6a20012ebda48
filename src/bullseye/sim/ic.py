"""Initial conditions: a Gaussian random field and its 2LPT displacements.

Conventions (shared with :mod:`bullseye.sim._cic` and the snapshot format):

- Lattice. Particle (i, j, k) has id ``i*n^2 + j*n + k`` and Lagrangian
  position q = ((i, j, k) + 1/2) * box/n, the centre of CIC cell (i, j, k), so
  the unperturbed lattice paints a uniform mesh and ``delta_linear[i, j, k]``
  is the linear density contrast at particle id ``i*n^2 + j*n + k``. Arrays of
  shape (N, 3) are in id order.
- Fourier convention. For a field f on the n^3 grid of a box of volume V,
  the DFT F_k = sum_x f(x) exp(-i k.x) (numpy's unnormalised forward sign)
  relates to the continuum transform f_k = Int f exp(-i k.x) d^3x by
  f_k = (V/N) F_k, N = n^3. With <|f_k|^2> = V P(k),

      <|F_k|^2> = N^2 P(k) / V.

  White noise w of unit variance per cell has <|W_k|^2> = N, so the field is
  F_k = W_k sqrt(N P(k) / V). Its cell variance is (1/V) sum_k P(k), the
  discrete version of Int P d^3k / (2 pi)^3.
- Noise. One integer seed drives ``numpy.random.Generator(PCG64(seed))``,
  drawing n^3 float32 normals in real space, in id order: single-threaded and
  therefore identical for any thread count; different seeds give independent
  streams (numpy's SeedSequence), hence independent realizations. The FFTs
  (scipy.fft through :mod:`bullseye._fft`) are bit-identical for any worker
  count.
- Modes dropped. k = 0 (the box's mean density is the mean) and, for even n,
  every mode on a Nyquist plane (|k_i| = pi n / box on any axis). A Nyquist
  mode is its own conjugate partner, so i k_i of it is not a real field's
  transform: its gradient is undefined. Zeroing those planes (about 3/n of
  the modes, all at the highest |k|) makes the field band-limited and
  psi1 = -grad phi1 exact for every mode kept, so div psi1 = -delta holds
  to float rounding. The 2LPT source is a product of fields and so has
  Nyquist modes of its own: they are dropped too (and, as in every grid 2LPT
  code, its aliased modes above the Nyquist wavenumber are not removed).
- 2LPT (Scoccimarro 1998, MNRAS 299, 1097, appendix D; Crocce, Pueblas &
  Scoccimarro 2006, MNRAS 373, 369, eqs. 2-5), all fields at a = 1:

      x = q + D1 psi1 + D2 psi2,  psi1 = -grad phi1,  psi2 = +grad phi2,
      laplacian phi1 = delta,     laplacian phi2 = sum_{i<j} (phi1_ii phi1_jj - phi1_ij^2),

  with D1 = D(a), D2 = D2(a) < 0 of :class:`bullseye.sim.cosmology.Cosmology`
  (D2 = -3/7 D1^2 in Einstein-de Sitter). Peculiar velocities are
  v = a dx/dt = a H(a) (f1 D1 psi1 + f2 D2 psi2) in km/s, H in km/s per Mpc/h.
- Precision. The noise, the Fourier field and all displacement transforms
  are single precision (complex64 / float32): the displacements' relative
  rounding, ~1e-7, is far below anything a PM run resolves, and it halves the
  memory (a 256^3 realisation peaks near 0.71 GB inside this module).
"""

from dataclasses import dataclass

import numba
import numpy as np

from .. import _fft
from .._errors import BullseyeError


@dataclass(frozen=True, eq=False)
class InitialConditions:
    """Particles on the displaced lattice at ``a_start``, with the a = 1 fields.

    Positions, velocities and ids are computed on access from the stored
    fields (each access allocates a fresh (N, 3) float32 array; keep it
    rather than ask twice). Use :meth:`position_at` / :meth:`velocity_at`
    for another scale factor.

    Attributes
    ----------
    n_side : int
        Particles per side, N = n_side^3.
    box_size : float
        Box side, comoving Mpc/h.
    a_start : float
        Scale factor of the initial conditions.
    cosmology : Cosmology
        The model the field was drawn from.
    lpt_order : int
        1 (Zel'dovich) or 2 (2LPT).
    delta_linear : (n, n, n) float32
        Linear density contrast at a = 1 on the lattice (cell (i, j, k) =
        particle id i*n^2 + j*n + k).
    psi1 : (N, 3) float32
        First-order displacement at unit growth, Mpc/h: -grad phi1.
    psi2 : (N, 3) float32
        Second-order displacement at unit D2, Mpc/h: +grad phi2 (all zeros for
        ``lpt_order == 1``).
    """

    n_side: int
    box_size: float
    a_start: float
    cosmology: object
    lpt_order: int
    delta_linear: np.ndarray
    psi1: np.ndarray
    psi2: np.ndarray

    @property
    def id(self):
        """(N,) uint64 Lagrangian index i*n^2 + j*n + k (the array order)."""
        return np.arange(self.n_side**3, dtype=np.uint64)

    @property
    def displacement(self):
        """(N, 3) float32 x - q at ``a_start`` in Mpc/h (not wrapped)."""
        return self.displacement_at(self.a_start)

    @property
    def position(self):
        """(N, 3) float32 comoving position at ``a_start``, Mpc/h, in [0, box_size)."""
        return self.position_at(self.a_start)

    @property
    def velocity(self):
        """(N, 3) float32 peculiar velocity a dx/dt at ``a_start``, km/s."""
        return self.velocity_at(self.a_start)

    def displacement_at(self, a):
        """D1(a) psi1 + D2(a) psi2 in Mpc/h, (N, 3) float32."""
        d1 = float(self.cosmology.growth(a))
        d2 = float(self.cosmology.growth2(a)) if self.lpt_order == 2 else 0.0
        return _combine(self.psi1, self.psi2, d1, d2)

    def position_at(self, a):
        """Comoving positions q + D1 psi1 + D2 psi2 at scale factor ``a``,
        (N, 3) float32 in Mpc/h, wrapped into [0, box_size)."""
        out = self.displacement_at(a)
        cell = self.box_size / self.n_side
        grid = out.reshape(self.n_side, self.n_side, self.n_side, 3)
        centre = (np.arange(self.n_side) + 0.5) * cell
        for axis, shape in enumerate(((-1, 1, 1), (1, -1, 1), (1, 1, -1))):
            x = grid[..., axis] + centre.reshape(shape)  # float64
            x %= self.box_size
            grid[..., axis] = x
        # A float64 value just below box_size can round up to it in float32.
        out[out >= np.float32(self.box_size)] = 0.0
        return out

    def velocity_at(self, a):
        """Peculiar velocities a H(a) (f1 D1 psi1 + f2 D2 psi2) at scale factor
        ``a``, (N, 3) float32 in km/s."""
        c = self.cosmology
        ah = float(a) * float(c.hubble(a))
        v1 = ah * float(c.growth_rate(a)) * float(c.growth(a))
        v2 = 0.0
        if self.lpt_order == 2:
            v2 = ah * float(c.growth_rate2(a)) * float(c.growth2(a))
        return _combine(self.psi1, self.psi2, v1, v2)


def _combine(psi1, psi2, c1, c2):
    out = np.multiply(psi1, np.float32(c1))
    if c2 != 0.0:
        out += np.float32(c2) * psi2
    return out


def _check_grid(n_side, box_size):
    if isinstance(n_side, bool) or int(n_side) != n_side or n_side < 1:
        raise BullseyeError(f"n_side must be a positive integer, got {n_side!r}")
    try:
        box_size = float(box_size)
    except (TypeError, ValueError):
        raise BullseyeError(f"box_size (Mpc/h) must be a number, got {box_size!r}") from None
    if not np.isfinite(box_size) or box_size <= 0:
        raise BullseyeError(f"box_size (Mpc/h) must be positive, got {box_size!r}")
    return int(n_side), box_size


def _check_seed(seed):
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise BullseyeError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _kept_modes(n):
    """Index masks (per axis) of the modes kept: all but the Nyquist planes."""
    full = np.ones(n, dtype=bool)
    half = np.ones(n // 2 + 1, dtype=bool)
    if n % 2 == 0:
        full[n // 2] = False
        half[n // 2] = False
    return full, half


def _drop_unresolved(field_k):
    """Zero k = 0 and the Nyquist planes of an rfft array, in place."""
    n = field_k.shape[0]
    field_k[0, 0, 0] = 0
    if n % 2 == 0:
        field_k[n // 2] = 0
        field_k[:, n // 2] = 0
        field_k[:, :, n // 2] = 0
    return field_k


def _mode_integers(n):
    """m = i^2 + j^2 + l^2 in units of the fundamental mode, per axis, int64."""
    index = np.fft.fftfreq(n, 1.0 / n).astype(np.int64)
    half = np.fft.rfftfreq(n, 1.0 / n).astype(np.int64)
    return index**2, half**2


def linear_field_k(n_side, box_size, cosmology, seed):
    """The a = 1 linear density field of one seed, in Fourier space.

    Parameters
    ----------
    n_side : int
        Grid points per side.
    box_size : float
        Box side, Mpc/h.
    cosmology : Cosmology
        Supplies P(k) at a = 1, (Mpc/h)^3 with k in h/Mpc.
    seed : int
        Non-negative integer seed.

    Returns
    -------
    (n, n, n//2 + 1) complex64
        F_k = W_k sqrt(N P(k) / V) (module docstring), with k = 0 and the
        Nyquist planes zeroed.
    """
    n, box = _check_grid(n_side, box_size)
    seed = _check_seed(seed)
    rng = np.random.Generator(np.random.PCG64(seed))
    noise = rng.standard_normal(size=(n, n, n), dtype=np.float32)
    field_k = _fft.rfftn(noise)
    del noise
    # P(k) depends on |k|^2 = (2 pi / box)^2 m for integer m: tabulate the
    # amplitude on m and index it, one slab at a time (no full k array).
    sq_full, sq_half = _mode_integers(n)
    m_all = np.arange(3 * (n // 2) ** 2 + 1)
    k_table = 2 * np.pi / box * np.sqrt(m_all)
    amplitude = np.sqrt(cosmology.linear_power(k_table) * n**3 / box**3).astype(np.float32)
    amplitude[0] = 0.0
    keep_full, keep_half = _kept_modes(n)
    _apply_amplitude(field_k, sq_full, sq_half, amplitude, keep_full, keep_half)
    return field_k


@numba.njit(cache=True, parallel=True)
def _apply_amplitude(field_k, sq_full, sq_half, amplitude, keep_full, keep_half):
    """field_k *= amplitude[m] (m = |k|^2 in fundamental units), times 0 off the kept
    modes; in place, element by element (the thread count cannot change it)."""
    zero = np.float32(0.0)
    for i in numba.prange(field_k.shape[0]):
        for j in range(field_k.shape[1]):
            row = keep_full[i] and keep_full[j]
            m_ij = sq_full[i] + sq_full[j]
            for l in range(field_k.shape[2]):
                a = amplitude[m_ij + sq_half[l]] if row and keep_half[l] else zero
                v = field_k[i, j, l]
                field_k[i, j, l] = complex(v.real * a, v.imag * a)


def linear_field(n_side, box_size, cosmology, seed):
    """Gaussian random linear density contrast at a = 1 on the particle lattice.

    Parameters
    ----------
    n_side : int
        Grid points per side; cell (i, j, k) is centred on
        ((i, j, k) + 1/2) * box_size / n_side.
    box_size : float
        Box side, Mpc/h.
    cosmology : Cosmology
        Linear P(k) at a = 1 (sigma8-normalised).
    seed : int
        Non-negative integer; the same seed gives the same field bit for bit,
        for any FFT thread count.

    Returns
    -------
    (n, n, n) float64
        delta(x) at a = 1 with zero mean; its discrete spectrum is
        <|F_k|^2> = N^2 P(k) / V, Nyquist planes excluded.
    """
    n, _ = _check_grid(n_side, box_size)
    return _fft.irfftn(linear_field_k(n_side, box_size, cosmology, seed), (n, n, n)).astype(
        np.float64
    )


@numba.njit(cache=True, parallel=True)
def _fourier_multiply(field_k, k0, k1, k2, a, b, scale, imaginary, out):
    """out = field_k * scale * K_a * K_b / k^2 (times i if ``imaginary``).

    K_c is k along axis c (h/Mpc), or 1 for c = -1; k = 0 gives 0. One fused,
    element-wise pass (no reduction, so the thread count cannot change it).
    """
    for i in numba.prange(field_k.shape[0]):
        for j in range(field_k.shape[1]):
            for l in range(field_k.shape[2]):
                kv = (k0[i], k1[j], k2[l])
                ksq = kv[0] * kv[0] + kv[1] * kv[1] + kv[2] * kv[2]
                if ksq == 0.0:
                    out[i, j, l] = 0.0
                    continue
                factor = scale / ksq
                if a >= 0:
                    factor *= kv[a]
                if b >= 0:
                    factor *= kv[b]
                value = field_k[i, j, l]
                if imaginary:
                    out[i, j, l] = complex(-factor * value.imag, factor * value.real)
                else:
                    out[i, j, l] = factor * value


def _displacements_from_k(delta_k, box_size, lpt_order):
    """psi1, psi2 (N, 3) float32 from the rfft of delta (k = 0 and Nyquist zeroed)."""
    n = delta_k.shape[0]
    shape = (n, n, n)
    k_full = _fft.wavenumbers(n, box_size)
    k_half = _fft.wavenumbers(n, box_size, real=True)
    work = np.empty_like(delta_k)

    def transform(field_k, a, b, scale, imaginary):
        _fourier_multiply(field_k, k_full, k_full, k_half, a, b, scale, imaginary, work)
        return _fft.irfftn(work, shape, overwrite=True)  # work is scratch

    psi2 = np.zeros((n**3, 3), dtype=np.float32)
    if lpt_order == 2:
        # phi1_ij = irfftn(k_i k_j / k^2 delta_k): the source
        # mu2 = sum_{i<j} (phi1_ii phi1_jj - phi1_ij^2), built from the three
        # diagonals first, then one off-diagonal term at a time.
        diag = [transform(delta_k, i, i, 1.0, False) for i in range(3)]
        source = diag[0] * diag[1]
        source += diag[0] * diag[2]
        source += diag[1] * diag[2]
        del diag
        for i, j in ((0, 1), (0, 2), (1, 2)):
            off = transform(delta_k, i, j, 1.0, False)
            off *= off
            source -= off
            del off
        source_k = _drop_unresolved(_fft.rfftn(source))
        del source
        # psi2 = grad phi2 with phi2_k = -source_k / k^2: psi2_k = -i k source_k / k^2.
        for axis in range(3):
            _set_column(psi2, axis, transform(source_k, axis, -1, -1.0, True).reshape(-1))
        del source_k
    elif lpt_order != 1:
        raise BullseyeError(f"lpt_order must be 1 or 2, got {lpt_order!r}")

    # psi1 = -grad phi1 with phi1_k = -delta_k / k^2: psi1_k = i k delta_k / k^2.
    psi1 = np.empty((n**3, 3), dtype=np.float32)
    for axis in range(3):
        _set_column(psi1, axis, transform(delta_k, axis, -1, 1.0, True).reshape(-1))
    return psi1, psi2


@numba.njit(cache=True, parallel=True)
def _set_column(out, column, values):
    """out[:, column] = values, threaded (numpy's strided copy runs on one core)."""
    for p in numba.prange(values.shape[0]):
        out[p, column] = values[p]


def lpt_displacements(delta, box_size, lpt_order=2):
    """Zel'dovich and second-order displacement fields of a density field.

    Parameters
    ----------
    delta : (n, n, n) array
        Linear density contrast at a = 1 on the lattice (its k = 0 and Nyquist
        modes are ignored).
    box_size : float
        Box side, Mpc/h.
    lpt_order : {1, 2}
        2 adds psi2; with 1 it is returned as zeros.

    Returns
    -------
    psi1, psi2 : (N, 3) float32
        Displacements in Mpc/h at unit D1 and unit D2, id order:
        psi1 = -grad phi1 (laplacian phi1 = delta), psi2 = grad phi2
        (laplacian phi2 = sum_{i<j} phi1_ii phi1_jj - phi1_ij^2).
    """
    delta = np.asarray(delta)
    if delta.ndim != 3 or len(set(delta.shape)) != 1:
        raise BullseyeError(f"delta must be a cubic (n, n, n) grid, got shape {delta.shape}")
    _, box = _check_grid(delta.shape[0], box_size)
    delta_k = _drop_unresolved(_fft.rfftn(delta.astype(np.float32)))
    return _displacements_from_k(delta_k, box, lpt_order)


def initial_conditions(n_side, box_size, cosmology, seed, a_start, lpt_order=2):
    """Gaussian initial conditions on an n_side^3 lattice at ``a_start``.

    Parameters
    ----------
    n_side : int
        Particles per side.
    box_size : float
        Box side, comoving Mpc/h.
    cosmology : Cosmology
        Background, growth and sigma8-normalised linear spectrum.
    seed : int
        Non-negative integer; fixes the realization for any thread count.
    a_start : float
        Scale factor of the initial positions and velocities, in (0, 1].
    lpt_order : {1, 2}
        1: Zel'dovich; 2: second-order LPT.

    Returns
    -------
    InitialConditions
        ``delta_linear`` (a = 1, float32), ``psi1``, ``psi2`` (float32, Mpc/h)
        and, on access, ``position`` (Mpc/h), ``velocity`` (km/s), ``id``.
    """
    n, box = _check_grid(n_side, box_size)
    try:
        a_start = float(a_start)
    except (TypeError, ValueError):
        raise BullseyeError(f"a_start must be a number, got {a_start!r}") from None
    if not 0 < a_start <= 1:
        raise BullseyeError(f"a_start must be in (0, 1], got {a_start}")
    if lpt_order not in (1, 2):
        raise BullseyeError(f"lpt_order must be 1 or 2, got {lpt_order!r}")
    delta_k = linear_field_k(n, box, cosmology, seed)
    delta_linear = _fft.irfftn(delta_k, (n, n, n)).astype(np.float32, copy=False)
    psi1, psi2 = _displacements_from_k(delta_k, box, lpt_order)
    del delta_k
    return InitialConditions(
        n_side=n,
        box_size=box,
        a_start=a_start,
        cosmology=cosmology,
        lpt_order=int(lpt_order),
        delta_linear=delta_linear,
        psi1=psi1,
        psi2=psi2,
    )
