"""Power-spectrum multipoles P0, P2, P4 and the Kaiser beta: the standard estimator.

For a periodic density contrast delta on an n^3 mesh of side L (Mpc/h):

- delta_k = (L/n)^3 FFT(delta), P(k) = |delta_k|^2 / L^3 in (Mpc/h)^3, k in h/Mpc;
- the CIC window W(k) = prod_i sinc^2(k_i H / 2) (H the cell) is divided out of P (Hockney &
  Eastwood 1981; Jing 2005, ApJ 620, 559);
- the Poisson shot noise of N particles, 1/nbar = L^3/N, appears in each window-deconvolved
  mode as C(k) / (nbar W^2(k)) with C(k) = prod_i [1 - (2/3) sin^2(k_i H / 2)] (Jing 2005,
  eq. 20), which is 1/nbar at low k. It is reported, and subtracted mode by mode on request:
  right for sparse subsets such as tagged particles, an overestimate at low k for particle
  sets that started on a lattice (their noise is sub-Poisson);
- P_l(k) = (2l + 1) < P(k, mu) L_l(mu) > over the independent modes of a shell, mu = k_los /
  |k|, shells of width the fundamental k_f = 2 pi / L centred on multiples of k_f, up to the
  Nyquist frequency. A real field's modes k and -k are one mode: the rfft half-space stores
  one of each pair except in its k_last = 0 and Nyquist planes, whose modes get weight 1/2
  (self-conjugate modes weight 1), so ``n_modes`` counts each independent mode once.
- Errors are Gaussian (Feldman, Kaiser & Peacock 1994): each independent mode has variance
  P_total(k, mu)^2, P_total the shell's model P0 + P2 L2 + P4 L4 plus the noise if it was
  subtracted, giving the (P0, P2, P4) covariance of each shell.

beta = f / b follows from the linear Kaiser (1987) relation, in two ways: inverting P2/P0 =
(4/3 beta + 4/7 beta^2) / (1 + 2/3 beta + 1/5 beta^2) over the shells below k_max, and
fitting P(k, mu) = A(k) (1 + beta mu^2)^2 D(k mu sigma_p) to P0 and P2 jointly, with a free
amplitude per shell and a Fingers-of-God damping D of free dispersion sigma_p (Mpc/h):
Lorentzian 1 / (1 + x^2 / 2) (exponential pairwise velocities) or Gaussian exp(-x^2)
(Peacock & Dodds 1994). The fit evaluates the model on each shell's actual modes, so the
few, unevenly spread mu of the lowest shells are taken exactly.
"""

import csv
import math
from dataclasses import dataclass

import numba
import numpy as np

from .._errors import BullseyeError
from .._fft import rfftn, wavenumbers
from .._io import atomic_path
from .._version import __version__
from .rsd import axis_index

#: Column names of the multipole CSV (a contract; units in its header comment).
COLUMNS = ("k", "p0", "p2", "p4", "n_modes")

#: Fingers-of-God damping of P(k, mu) as a function of x = k mu sigma_p.
DAMPING = {
    "lorentzian": lambda x2: 1.0 / (1.0 + 0.5 * x2),
    "gaussian": lambda x2: np.exp(-x2),
}


#: d D / d y of each damping, y = (k mu sigma_p)^2.
_DAMPING_SLOPE = {
    "lorentzian": lambda x2: -0.5 / (1.0 + 0.5 * x2) ** 2,
    "gaussian": lambda x2: -np.exp(-x2),
}


def _legendre2(mu2):
    return 1.5 * mu2 - 0.5


@dataclass
class Multipoles:
    """Shell-averaged power-spectrum multipoles of one field.

    Attributes
    ----------
    k : (n_shells,) float
        Mean |k| of each shell's modes, h/Mpc.
    p0, p2, p4 : (n_shells,) float
        Monopole, quadrupole, hexadecapole in (Mpc/h)^3.
    n_modes : (n_shells,) int
        Independent modes per shell.
    covariance : (n_shells, 3, 3) float
        Gaussian covariance of (p0, p2, p4) per shell, (Mpc/h)^6.
    shot_noise : float
        Poisson shot noise 1/nbar in (Mpc/h)^3 (NaN when no particle count given).
    shot_noise_subtracted : bool
        Whether the noise was taken off each mode.
    box_size : float
        Mpc/h.
    n_mesh : int
        Cells per side.
    line_of_sight_axis : int
        0, 1 or 2: mu is measured from this axis.
    """

    k: np.ndarray
    p0: np.ndarray
    p2: np.ndarray
    p4: np.ndarray
    n_modes: np.ndarray
    covariance: np.ndarray
    shot_noise: float
    shot_noise_subtracted: bool
    box_size: float
    n_mesh: int
    line_of_sight_axis: int

    @property
    def fundamental(self):
        """k_f = 2 pi / L in h/Mpc: the shell width."""
        return 2 * np.pi / self.box_size


def _mode_geometry(n, box_size, line_of_sight_axis, k_max=None, compact=False):
    """Per stored rfft mode: |k| (h/Mpc), mu^2, weight, shell index, and the
    per-axis k_i H / 2 (for windows), for modes in shells 1 .. n/2 (below k_max).

    With ``compact`` only the rfft indices that can reach a kept shell are
    visited (same modes, same order; ``keep`` then refers to that sub-grid)."""
    k_f = 2 * np.pi / box_size
    top = n // 2 if k_max is None else min(n // 2, int(np.floor(k_max / k_f + 0.5)))
    index = np.arange(n)
    index_half = np.arange(n // 2 + 1)
    if compact:
        # |k_i| <= |k| < (top + 1/2) k_f: each index within top of zero.
        index = index[np.minimum(index, n - index) <= top]
        index_half = index_half[index_half <= top]
    k_full = wavenumbers(n, box_size)[index]
    k_half = wavenumbers(n, box_size, real=True)[index_half]
    kx = k_full[:, None, None]
    ky = k_full[None, :, None]
    kz = k_half[None, None, :]
    k2 = kx**2 + ky**2 + kz**2
    shell = np.floor(np.sqrt(k2) / k_f + 0.5).astype(np.int64)
    keep = (shell >= 1) & (shell <= top)
    # weights: the k_last = 0 and Nyquist planes hold both k and -k
    weight = np.ones(k2.shape)
    edge = (index_half == 0) | ((n % 2 == 0) & (index_half == n // 2))
    weight[:, :, edge] = 0.5
    special = (index == 0) | ((n % 2 == 0) & (index == n // 2))
    weight[np.ix_(special, special, edge)] = 1.0  # self-conjugate
    k_los = (kx, ky, kz)[line_of_sight_axis]
    with np.errstate(invalid="ignore", divide="ignore"):
        mu2 = np.broadcast_to(k_los**2, k2.shape)[keep] / k2[keep]
    half_cell = 0.5 * box_size / n
    half = [np.broadcast_to(c * half_cell, k2.shape)[keep] for c in (kx, ky, kz)]
    return np.sqrt(k2[keep]), mu2, weight[keep], shell[keep], keep, half


def _checked_inputs(delta, box_size, line_of_sight_axis, window, n_particles, subtract):
    """Validate a multipole request; returns the float64 mesh, n, the line-of-sight
    column, box (Mpc/h), volume ((Mpc/h)^3) and the shot noise 1/nbar ((Mpc/h)^3, NaN
    without a particle count)."""
    delta = np.asarray(delta, dtype=np.float64)
    n = delta.shape[0]
    if delta.ndim != 3 or delta.shape != (n, n, n):
        raise BullseyeError(f"density mesh must be a cube, got shape {delta.shape}")
    if window not in ("cic", None):
        raise BullseyeError(f"window must be 'cic' or None, got {window!r}")
    los = axis_index(line_of_sight_axis)
    box = float(box_size)
    volume = box**3
    shot_noise = np.nan
    if n_particles is not None:
        if not int(n_particles) > 0:
            raise BullseyeError(f"particle count must be positive, got {n_particles}")
        shot_noise = volume / int(n_particles)
    if subtract and not np.isfinite(shot_noise):
        raise BullseyeError("subtracting shot noise needs the particle count")
    return delta, n, los, box, volume, shot_noise


def mode_power(
    delta,
    box_size,
    line_of_sight_axis="z",
    n_particles=None,
    subtract_shot_noise=False,
    window="cic",
    k_max=None,
):
    """Window-deconvolved power of each Fourier mode in shells 1 .. n/2 of a mesh.

    The per-mode layer under :func:`power_multipoles` (same parameters), also
    used by :mod:`bullseye.fields.bias` for sigma8 and low-k power ratios.

    Returns
    -------
    dict
        ``k`` (h/Mpc), ``mu2`` (mu^2 about the line of sight), ``weight``
        (independent-mode weight, 1/2 for modes stored with their conjugate),
        ``shell`` (shell number, |k| / k_f rounded), ``delta_k`` (continuum
        transform (V/N) FFT / W, (Mpc/h)^3), ``power`` (|delta_k|^2 / V,
        (Mpc/h)^3, noise removed when asked), ``noise`` (the Poisson noise of
        each deconvolved mode, zeros without a particle count) and
        ``shot_noise`` (1/nbar, NaN without a particle count).
    """
    delta, n, los, box, volume, shot_noise = _checked_inputs(
        delta, box_size, line_of_sight_axis, window, n_particles, subtract_shot_noise
    )

    k, mu2, weight, shell, keep, half = _mode_geometry(n, box, los, k_max)
    fk = rfftn(delta)[keep] * (volume / float(n) ** 3)
    noise = np.zeros(len(k))
    if window == "cic":
        w2 = np.ones(len(k))
        for h in half:
            w2 *= np.sinc(h / np.pi) ** 4  # sinc^2 per axis, squared for the power
        fk /= np.sqrt(w2)
        if np.isfinite(shot_noise):
            c = np.ones(len(k))
            for h in half:
                c *= 1.0 - (2.0 / 3.0) * np.sin(h) ** 2
            noise = shot_noise * c / w2
    elif np.isfinite(shot_noise):
        noise[:] = shot_noise
    power = (fk.real**2 + fk.imag**2) / volume
    if subtract_shot_noise:
        power -= noise
    return {
        "k": k,
        "mu2": mu2,
        "weight": weight,
        "shell": shell,
        "delta_k": fk,
        "power": power,
        "noise": noise,
        "shot_noise": float(shot_noise),
    }


def _axis_factors(k, half_cell):
    """Per-axis factors of the squared CIC window, sinc^4(k H / 2), and of the
    noise shape, 1 - (2/3) sin^2(k H / 2), for wavenumbers ``k`` (h/Mpc)."""
    h = k * half_cell
    return np.sinc(h / np.pi) ** 4, 1.0 - (2.0 / 3.0) * np.sin(h) ** 2


@numba.njit(cache=True, nogil=True, inline="always")
def _mode_terms(i, j, l, n, k_full, k_half, k_f, top, los, window, shot_noise):
    """Shell, weight, |k|, mu^2, squared CIC window and Poisson noise of one
    stored rfft mode, as :func:`_mode_geometry` and :func:`mode_power` compute
    them; shell -1 for modes outside 1 .. top. ``window``: the per-axis
    factors of :func:`_axis_factors` (rows: window full, window half axis,
    noise full, noise half axis), or an empty array for no window."""
    kx = k_full[i]
    ky = k_full[j]
    kz = k_half[l]
    k2 = kx**2 + ky**2 + kz**2
    shell = int(math.floor(math.sqrt(k2) / k_f + 0.5))
    if shell < 1 or shell > top:
        return -1, 0.0, 0.0, 0.0, 1.0, 0.0
    even = n % 2 == 0
    weight = 0.5 if (l == 0 or (even and l == n // 2)) else 1.0
    if (
        (i == 0 or (even and i == n // 2))
        and (j == 0 or (even and j == n // 2))
        and (l == 0 or (even and l == n // 2))
    ):
        weight = 1.0  # self-conjugate
    k_los = kx if los == 0 else (ky if los == 1 else kz)
    mu2 = k_los**2 / k2
    w2 = 1.0
    noise = 0.0
    if window.shape[0]:
        w2 = 1.0 * window[0, i] * window[0, j] * window[1, l]
        if math.isfinite(shot_noise):
            c = 1.0 * window[2, i] * window[2, j] * window[3, l]
            noise = shot_noise * c / w2
    elif math.isfinite(shot_noise):
        noise = shot_noise
    return shell, weight, math.sqrt(k2), mu2, w2, noise


@numba.njit(cache=True, nogil=True)
def _shell_sums(fk, n, k_full, k_half, k_f, top, los, window, shot_noise, subtract, scale, volume):
    """One pass over the stored modes: per shell the summed weight, weight |k|
    and weight P L_l (l = 0, 2, 4), in the modes' row-major order (as
    ``numpy.bincount`` over :func:`mode_power`'s arrays sums them)."""
    n_shells = top + 1
    counts = np.zeros(n_shells)
    k_sum = np.zeros(n_shells)
    sums = np.zeros((3, n_shells))
    for i in range(fk.shape[0]):
        for j in range(fk.shape[1]):
            for l in range(fk.shape[2]):
                shell, weight, k, mu2, w2, noise = _mode_terms(
                    i, j, l, n, k_full, k_half, k_f, top, los, window, shot_noise
                )
                if shell < 0:
                    continue
                root_w2 = math.sqrt(w2)
                re = fk[i, j, l].real * scale / root_w2
                im = fk[i, j, l].imag * scale / root_w2
                power = (re**2 + im**2) / volume
                if subtract:
                    power -= noise
                counts[shell] += weight
                k_sum[shell] += weight * k
                wp = weight * power
                sums[0, shell] += wp
                sums[1, shell] += wp * (1.5 * mu2 - 0.5)
                sums[2, shell] += wp * ((35.0 * mu2 * mu2 - 30.0 * mu2 + 3.0) / 8.0)
    return counts, k_sum, sums


@numba.njit(cache=True, nogil=True)
def _covariance_sums(n, k_full, k_half, k_f, top, los, window, shot_noise, subtract, p0, r2, r4):
    """Per shell, sum of weight P_total^2 L_a L_b over modes (a, b in 0, 2, 4)."""
    out = np.zeros((top + 1, 3, 3))
    for i in range(n):
        for j in range(n):
            for l in range(n // 2 + 1):
                shell, weight, k, mu2, w2, noise = _mode_terms(
                    i, j, l, n, k_full, k_half, k_f, top, los, window, shot_noise
                )
                if shell < 0:
                    continue
                legendre = (1.0, 1.5 * mu2 - 0.5, (35.0 * mu2 * mu2 - 30.0 * mu2 + 3.0) / 8.0)
                total = p0[shell] * (1 + r2[shell] * legendre[1] + r4[shell] * legendre[2])
                if subtract:
                    total += noise
                wt = weight * total**2
                for a in range(3):
                    for b in range(a, 3):
                        out[shell, a, b] += wt * legendre[a] * legendre[b]
    return out


def power_multipoles(
    delta,
    box_size,
    line_of_sight_axis,
    n_particles=None,
    subtract_shot_noise=False,
    window="cic",
    k_max=None,
):
    """P0, P2, P4 of a periodic density-contrast mesh.

    Parameters
    ----------
    delta : (n, n, n) array
        Density contrast (dimensionless).
    box_size : float
        Box side in Mpc/h.
    line_of_sight_axis : {"x", "y", "z"} or int
        Axis mu is measured from.
    n_particles : int, optional
        Particles painted into ``delta``: gives the shot noise 1/nbar.
    subtract_shot_noise : bool
        Take the Poisson noise off each mode (needs ``n_particles``).
    window : {"cic", None}
        Mass-assignment window to divide out; None for a field given on the mesh.
    k_max : float, optional
        Last shell (h/Mpc); default the Nyquist frequency pi n / L.

    Returns
    -------
    Multipoles
    """
    delta, n, los, box, volume, shot_noise = _checked_inputs(
        delta, box_size, line_of_sight_axis, window, n_particles, subtract_shot_noise
    )
    # The modes of mode_power, each computed on the fly in one compiled pass
    # (no per-mode arrays): the same sums in the same order.
    k_f = 2 * np.pi / box
    top = n // 2 if k_max is None else min(n // 2, int(np.floor(k_max / k_f + 0.5)))
    k_full = wavenumbers(n, box)
    k_half = wavenumbers(n, box, real=True)
    factors = np.empty((0, 0))
    if window == "cic":
        full, half = _axis_factors(k_full, 0.5 * box / n), _axis_factors(k_half, 0.5 * box / n)
        factors = np.zeros((4, n))
        factors[0], factors[2] = full
        factors[1, : len(k_half)], factors[3, : len(k_half)] = half
    noise = float(shot_noise), bool(subtract_shot_noise)
    geometry = (n, k_full, k_half, k_f, top, los, factors, *noise)
    counts, k_sum, sums = _shell_sums(rfftn(delta), *geometry, volume / float(n) ** 3, volume)
    present = counts > 0
    norm = np.where(present, counts, 1.0)
    ell = np.array([1.0, 5.0, 9.0])
    poles = ell[:, None] * sums / norm
    # Gaussian covariance: independent modes, variance P_total(k, mu)^2. The
    # shell's own P2 and P4 are too noisy for this (their noise, squared, would
    # inflate the variance of the few-mode shells), so the anisotropy comes from
    # the ratios P2/P0 and P4/P0 averaged over at least _COVARIANCE_MODES modes
    # of neighbouring shells.
    ratios = _smoothed_ratios(poles, counts)
    s = _covariance_sums(*geometry, poles[0], ratios[0], ratios[1])
    covariance = np.empty((top + 1, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            covariance[:, i, j] = covariance[:, j, i] = ell[i] * ell[j] * s[:, i, j] / norm**2
    sel = np.flatnonzero(present)  # shell 0 (k = 0) is never kept
    return Multipoles(
        k=(k_sum / norm)[sel],
        p0=poles[0, sel],
        p2=poles[1, sel],
        p4=poles[2, sel],
        n_modes=np.rint(counts[sel]).astype(np.int64),
        covariance=covariance[sel],
        shot_noise=float(shot_noise),
        shot_noise_subtracted=bool(subtract_shot_noise),
        box_size=box,
        n_mesh=n,
        line_of_sight_axis=los,
    )


#: Modes pooled to measure the anisotropy used in the covariance.
_COVARIANCE_MODES = 500


def _smoothed_ratios(poles, counts):
    """Mode-weighted P2/P0 and P4/P0 of each shell over a symmetric window of
    shells holding at least ``_COVARIANCE_MODES`` modes (or all of them)."""
    n_shells = len(counts)
    c = np.concatenate([[0.0], np.cumsum(counts)])
    s = [np.concatenate([[0.0], np.cumsum(counts * poles[i])]) for i in range(3)]
    out = np.zeros((2, n_shells))
    for b in range(n_shells):
        lo, hi = b, b + 1
        while c[hi] - c[lo] < _COVARIANCE_MODES and (lo > 0 or hi < n_shells):
            lo, hi = max(lo - 1, 0), min(hi + 1, n_shells)
        p0 = s[0][hi] - s[0][lo]
        if p0 != 0:
            out[:, b] = [(s[1][hi] - s[1][lo]) / p0, (s[2][hi] - s[2][lo]) / p0]
    return out


# --- beta ------------------------------------------------------------------------


def kaiser_ratio(beta):
    """Linear Kaiser P2/P0 = (4/3 beta + 4/7 beta^2) / (1 + 2/3 beta + 1/5 beta^2)."""
    beta = np.asarray(beta, dtype=np.float64)
    return (4 / 3 * beta + 4 / 7 * beta**2) / (1 + 2 / 3 * beta + 1 / 5 * beta**2)


def _kaiser_ratio_slope(beta):
    num = 4 / 3 * beta + 4 / 7 * beta**2
    den = 1 + 2 / 3 * beta + 1 / 5 * beta**2
    return ((4 / 3 + 8 / 7 * beta) * den - num * (2 / 3 + 2 / 5 * beta)) / den**2


#: The inversion searches beta in this range, where P2/P0 rises monotonically
#: from -1.31 to 2.83 (it tends to 20/7 as beta -> infinity).
_BETA_RANGE = (-0.9, 100.0)


def beta_from_ratio(ratio):
    """Invert :func:`kaiser_ratio`: beta for a measured P2/P0 = R (NaN outside its range),
    the root in :data:`_BETA_RANGE` of a beta^2 + b beta + R = 0, a = R/5 - 4/7 < 0, b = 2R/3
    - 4/3: 2 R / (-b + sqrt(b^2 - 4 a R)), exact to 1e-14 over the range (tested)."""
    ratio = float(ratio)
    lo, hi = _BETA_RANGE
    if not np.isfinite(ratio) or not kaiser_ratio(lo) < ratio < kaiser_ratio(hi):
        return np.nan
    a, b = ratio / 5 - 4 / 7, 2 * ratio / 3 - 4 / 3
    return float(2 * ratio / (-b + np.sqrt(b * b - 4 * a * ratio)))


def _ratio_estimate(poles, upto):
    """P2/P0 over shells ``upto`` (mode-weighted), its error, beta and beta's error."""
    n = poles.n_modes[upto].astype(np.float64)
    s0 = np.sum(n * poles.p0[upto])
    s2 = np.sum(n * poles.p2[upto])
    cov = poles.covariance[upto]
    var0 = np.sum(n**2 * cov[:, 0, 0])
    var2 = np.sum(n**2 * cov[:, 1, 1])
    cov02 = np.sum(n**2 * cov[:, 0, 1])
    ratio = s2 / s0
    ratio_error = np.sqrt(max(var2 - 2 * ratio * cov02 + ratio**2 * var0, 0.0)) / abs(s0)
    beta = beta_from_ratio(ratio)
    beta_error = ratio_error / _kaiser_ratio_slope(beta) if np.isfinite(beta) else np.nan
    return ratio, ratio_error, beta, beta_error


def _fit_kaiser(poles, upto, geometry, damping):
    """Joint (P0, P2) fit of A_shell (1 + beta mu^2)^2 D(k mu sigma_p); see module doc."""
    import scipy.optimize  # here: bullseye estimate reads betas, not fits (0.1-0.2 s)

    k, mu2, weight, shell_index = geometry
    shells = np.arange(len(poles.k))[upto]
    n_shells = len(shells)
    if n_shells < 3:
        return (np.nan,) * 6
    # shell index of each mode -> row of this fit (modes outside the fit dropped)
    row = np.full(shell_index.max() + 1, -1)
    row[_shell_numbers(poles)[shells]] = np.arange(n_shells)
    r = row[shell_index]
    use = r >= 0
    k, mu2, weight, r = k[use], mu2[use], weight[use], r[use]
    norm = np.bincount(r, weights=weight, minlength=n_shells)
    l2 = _legendre2(mu2)
    data = np.stack([poles.p0[upto], poles.p2[upto]], axis=1)
    whiten = np.linalg.inv(np.linalg.cholesky(poles.covariance[upto][:, :2, :2]))
    damp, damp_slope = DAMPING[damping], _DAMPING_SLOPE[damping]
    k2mu2 = k * k * mu2

    # parameters: beta, v = sigma_p^2 (Mpc/h)^2 (the damping is smooth in v at
    # v = 0, so the fit and its errors stay regular there), one amplitude per shell
    def shell_sums(per_mode):
        m0 = np.bincount(r, weights=weight * per_mode, minlength=n_shells) / norm
        m2 = 5 * np.bincount(r, weights=weight * per_mode * l2, minlength=n_shells) / norm
        return np.stack([m0, m2], axis=1)

    def residuals(params):
        beta, v = params[:2]
        model = params[2:, None] * shell_sums((1 + beta * mu2) ** 2 * damp(k2mu2 * v))
        return np.einsum("sij,sj->si", whiten, data - model).ravel()

    def jacobian(params):
        beta, v = params[:2]
        kaiser = 1 + beta * mu2
        shape = shell_sums(kaiser**2 * damp(k2mu2 * v))
        d_beta = shell_sums(2 * mu2 * kaiser * damp(k2mu2 * v))
        d_v = shell_sums(kaiser**2 * damp_slope(k2mu2 * v) * k2mu2)
        jac = np.zeros((n_shells, 2, n_shells + 2))
        jac[:, :, 0] = -np.einsum("sij,sj->si", whiten, params[2:, None] * d_beta)
        jac[:, :, 1] = -np.einsum("sij,sj->si", whiten, params[2:, None] * d_v)
        jac[np.arange(n_shells), :, 2 + np.arange(n_shells)] = -np.einsum(
            "sij,sj->si", whiten, shape
        )
        return jac.reshape(2 * n_shells, n_shells + 2)

    start = np.concatenate([[0.5, 1.0], poles.p0[upto]])
    lower = np.concatenate([[_BETA_RANGE[0], 0.0], np.full(n_shells, -np.inf)])
    upper = np.concatenate([[_BETA_RANGE[1], np.inf], np.full(n_shells, np.inf)])
    scale = np.concatenate([[1.0, 1.0], np.abs(poles.p0[upto]) + 1e-30])
    fit = scipy.optimize.least_squares(
        residuals, start, jac=jacobian, bounds=(lower, upper), x_scale=scale, xtol=1e-12, ftol=1e-12
    )
    chi2 = float(np.sum(fit.fun**2))
    try:
        errors = np.sqrt(np.diag(np.linalg.inv(fit.jac.T @ fit.jac))[:2])
    except np.linalg.LinAlgError:
        errors = np.full(2, np.nan)
    beta, v = fit.x[:2]
    sigma_p = np.sqrt(v)
    # sigma_p's error: the upward 1-sigma step of v mapped to sigma_p, which is
    # error(v) / (2 sigma_p) far from 0 and the upper bound sqrt(error(v)) at v = 0
    sigma_p_error = np.sqrt(v + errors[1]) - sigma_p
    return beta, errors[0], sigma_p, sigma_p_error, chi2, n_shells - 2


def _shell_numbers(poles):
    """Shell number (multiple of k_f) of each row of ``poles``."""
    return np.floor(poles.k / poles.fundamental + 0.5).astype(np.int64)


def check_k_max(k_max_values, box_size, name="k_max"):
    """``k_max_values`` (h/Mpc, one or more) as a float64 array, or a one-line
    :class:`BullseyeError` starting with ``name`` for one below the fundamental
    mode k_f = 2 pi / L (Mpc/h): the first shell is centred on k_f, so such a
    k_max holds no shell and its beta would be a row of NaN."""
    values = np.atleast_1d(np.asarray(k_max_values, dtype=np.float64)).ravel()
    k_f = 2 * np.pi / float(box_size)
    low = values[~(values * (1 + 1e-12) >= k_f)]  # kaiser_beta's shell test; NaN is low
    if len(low) or not len(values):
        below = f"{low[0]:g} h/Mpc is below" if len(low) else "has no value above"
        raise BullseyeError(f"{name} {below} the box's fundamental mode 2 pi / L = {k_f:.3g} h/Mpc")
    return values


def kaiser_beta(poles, k_max_values=None, damping="lorentzian", fit=True):
    """beta from P2/P0 and from a Kaiser x Fingers-of-God fit, against k_max.

    Parameters
    ----------
    poles : Multipoles
        Redshift-space multipoles (shot noise subtracted when it matters).
    k_max_values : array of float, optional
        Upper ends in h/Mpc; a shell is used when its centre (a multiple of
        k_f) is at most k_max, so none may lie below k_f (:func:`check_k_max`).
        Default 0.05, 0.1, ... up to 0.5 h/Mpc or half the Nyquist frequency,
        whichever is lower (beyond, neither linear Kaiser nor a one-parameter
        damping describes the field), less those below k_f (k_f alone if none
        is left).
    damping : {"lorentzian", "gaussian"}
        Fingers-of-God factor of the fit.
    fit : bool
        Make the Kaiser x Fingers-of-God fit (without it, its columns are NaN).

    Returns
    -------
    dict of arrays, one entry per k_max
        ``k_max`` (h/Mpc), ``n_modes``, ``ratio`` and ``ratio_error`` (P2/P0),
        ``beta_ratio`` and ``beta_ratio_error`` (Kaiser inversion),
        ``beta_fit``, ``beta_fit_error``, ``sigma_p`` and ``sigma_p_error``
        (Mpc/h), ``chi2`` and ``dof`` of the fit (NaN with fewer than 3 shells).
    """
    if damping not in DAMPING:
        raise BullseyeError(f"damping must be one of {', '.join(DAMPING)}, got {damping!r}")
    nyquist = np.pi * poles.n_mesh / poles.box_size
    if k_max_values is None:
        k_max_values = np.arange(0.05, min(0.5, 0.5 * nyquist) + 1e-9, 0.05)
        k_max_values = k_max_values[k_max_values * (1 + 1e-12) >= poles.fundamental]
        if not len(k_max_values):
            k_max_values = [poles.fundamental]
    k_max_values = check_k_max(k_max_values, poles.box_size)
    centres = _shell_numbers(poles) * poles.fundamental
    if fit:  # (k, mu2, weight, shell) of the modes
        geometry = _mode_geometry(
            poles.n_mesh, poles.box_size, poles.line_of_sight_axis, k_max_values.max(), compact=True
        )[:4]
    names = (
        "k_max n_modes ratio ratio_error beta_ratio beta_ratio_error "
        "beta_fit beta_fit_error sigma_p sigma_p_error chi2 dof"
    ).split()
    out = {name: np.full(len(k_max_values), np.nan) for name in names}
    for i, k_max in enumerate(k_max_values):
        upto = centres <= k_max * (1 + 1e-12)
        out["k_max"][i] = k_max
        out["n_modes"][i] = poles.n_modes[upto].sum()
        if not upto.any():
            continue
        fitted = _fit_kaiser(poles, upto, geometry, damping) if fit else (np.nan,) * 6
        estimates = _ratio_estimate(poles, upto) + fitted
        for name, value in zip(names[2:], estimates, strict=True):
            out[name][i] = value
    return out


# --- snapshots and files -----------------------------------------------------------


def snapshot_multipoles(
    snapshot, space, axis, tags=None, cell_size=None, subtract_shot_noise=False, k_max=None
):
    """Multipoles of a snapshot's (or its tagged particles') CIC density field.

    Parameters
    ----------
    snapshot : Snapshot
        The particles.
    space : {"real", "redshift"}
        Real or redshift space.
    axis : {"x", "y", "z"}
        Line of sight (mu is measured from it in either space).
    tags : (N,) bool array, optional
        Only these particles.
    cell_size : float, optional
        Mesh cell in Mpc/h; default the particle grid.
    subtract_shot_noise : bool
        Subtract the Poisson noise of the painted particles.
    k_max : float, optional
        Last shell, h/Mpc.

    Returns
    -------
    Multipoles
    """
    from .mesh import snapshot_mesh

    mesh, _ = snapshot_mesh(snapshot, space, axis, tags=tags, cell_size=cell_size)
    n_particles = snapshot.n_particles if tags is None else int(np.count_nonzero(tags))
    return power_multipoles(
        mesh,
        snapshot.box_size,
        axis,
        n_particles=n_particles,
        subtract_shot_noise=subtract_shot_noise,
        k_max=k_max,
    )


def write_multipoles(path, poles, header=()):
    """Write ``k, p0, p2, p4, n_modes`` as CSV, atomically, units in '#' header lines.

    ``header`` adds further comment lines (without the '#').
    """
    lines = [
        f"bullseye {__version__} power-spectrum multipoles",
        "k: mean |k| of the shell's modes, h/Mpc; p0, p2, p4: (Mpc/h)^3; "
        "n_modes: independent modes in the shell",
        f"shells of width k_f = {poles.fundamental:.8g} h/Mpc; box_size = {poles.box_size:.8g} "
        f"Mpc/h; n_mesh = {poles.n_mesh}; line of sight = {'xyz'[poles.line_of_sight_axis]}",
        f"shot_noise = {poles.shot_noise:.8g} (Mpc/h)^3; "
        f"shot_noise_subtracted = {poles.shot_noise_subtracted}",
        *header,
    ]
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        for line in lines:
            f.write(f"# {line}\n")
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        for row in zip(poles.k, poles.p0, poles.p2, poles.p4, poles.n_modes, strict=True):
            writer.writerow([f"{v:.10g}" for v in row[:4]] + [int(row[4])])


def read_multipoles_csv(path):
    """Read a multipole CSV back as a dict of column arrays (for checks and plots)."""
    try:
        with open(path) as f:
            rows = [line for line in f if not line.startswith("#")]
    except FileNotFoundError:
        raise BullseyeError(f"{path}: no such file") from None
    reader = csv.reader(rows)
    header = next(reader, None)
    if header is None or tuple(header) != COLUMNS:
        raise BullseyeError(f"{path}: expected columns {', '.join(COLUMNS)}, got {header}")
    values = np.array([[float(v) for v in row] for row in reader]).reshape(-1, len(COLUMNS))
    return {name: values[:, i] for i, name in enumerate(COLUMNS)}
