"""Power-spectrum multipoles P0, P2 (and P4) of a survey catalogue against its randoms,
with the local line of sight (docs/survey.md "P0 and P2 in survey geometry").

The estimator (all positions in the observer frame, comoving Mpc/h, observer at the origin):

- FKP field (Feldman, Kaiser & Peacock 1994, eq. 2.1.3):
  F(x) = sum_g w_g delta_D(x - x_g) - alpha sum_r w_r delta_D(x - x_r), with FKP weights
  w = w_sys / (1 + n(x) P_FKP) (eq. 2.3.4) and alpha = sum_g w_g / sum_r w_r (weights
  included, so that F has no mean: its k = 0 mode is zero).
- Normalisation I22 = alpha sum_r n_r w_r^2 ~ int n^2 w^2 d^3x, in (h/Mpc)^3; shot noise
  S = (sum_g w_g^2 + alpha^2 sum_r w_r^2) / I22, in (Mpc/h)^3 (FKP eq. 2.1.10).
- Multipoles with the line of sight x_hat of each point of the field (Yamamoto et al. 2006,
  PASJ 58, 93, eq. 16, the line of sight at one member of each pair):
  P_l(k) = (2l + 1) / I22 < Re[F_l(k) F_0*(k)] > - N_l(k), the mean over the modes of a
  |k| bin, F_l(k) = int F(x) L_l(k_hat . x_hat) e^{-i k.x} d^3x. Expanding L_l in powers of
  k_hat . x_hat (Bianchi et al. 2015, MNRAS 453, L11; Scoccimarro 2015, PRD 92, 083532):
  with A_0 = FFT[F], A_2 = sum_ij k_hat_i k_hat_j FFT[x_hat_i x_hat_j F] (6 FFTs) and
  A_4 = sum_ijlm k_hat_i k_hat_j k_hat_l k_hat_m FFT[x_hat_i x_hat_j x_hat_l x_hat_m F]
  (15 FFTs), F_2 = (3 A_2 - A_0) / 2 and F_4 = (35 A_4 - 30 A_2 + 3 A_0) / 8. As in those
  papers x_hat is that of the mesh cell the field was painted into (of each interlaced
  mesh's own cells): it differs from a galaxy's own by at most half a cell's angle, and the
  difference averages out to second order.
- Mesh: a cube enclosing galaxies and randoms with ``padding`` (a fraction of the extent) on
  each side, ``n_mesh`` cells per side, CIC assignment (the project's one kernel,
  :func:`bullseye.sim._cic.paint`), the window W(k) = prod_i sinc^2(k_i H / 2) divided out
  (Hockney & Eastwood 1981; Jing 2005, ApJ 620, 559), H the cell. With ``interlacing`` a
  second mesh shifted by H / 2 along every axis is averaged in (Sefusatti et al. 2016, MNRAS
  460, 3624), which cancels the aliases whose image index sums to an odd number.
- Shot noise, mode by mode: the Poisson terms of the pairs of a point with itself,
  N_l(k) = (2l + 1) / I22 sum_p w_p^2 L_l(k_hat . x_hat_p) C(k) / W^2(k), over galaxies and
  randoms (alpha^2 w_r^2), x_hat_p each point's own line of sight (through the moments
  sum_p w_p^2 x_hat_i x_hat_j ..., so no extra FFT). C(k) sums the squared window over the
  aliases: prod_i [1 - (2/3) s_i^2] without interlacing (Jing 2005, eq. 20), s_i =
  sin(k_i H / 2), and [prod_i (1 - (2/3) s_i^2) + prod_i c_i (5 + c_i^2) / 6] / 2 with it,
  c_i = cos(k_i H / 2) (the odd-image sum, sum_n (-1)^n sinc^4(x + pi n) =
  cos x (5 + cos^2 x) / 6). N_0 is S C / W^2, S at low k; N_2 and N_4 vanish in a bin whose
  modes sample k_hat evenly, and are taken off as measured.
- Errors: Gaussian, from the FKP variance (FKP eq. 2.4.6): for the monopole
  sigma_0^2 = (V_mesh / N_modes) alpha sum_r n_r^3 w_r^4 (P0 + (1 + alpha) / n_r)^2 / I22^2,
  P0 the bin's own (at least 0), (1 + alpha) the randoms' own noise, N_modes the bin's
  independent mesh modes; for l > 0 the plane-parallel value for an isotropic P,
  (2l + 1) sigma_0^2 (for a Poisson catalogue in a full-sky shell the scatter of P0 and P2
  is 0.8 to 0.9 of these: the modes of neighbouring bins are correlated by the window).
- A fixed ``line_of_sight`` (a unit vector) gives the plane-parallel estimator instead,
  F_l = L_l(k_hat . e) A_0, for comparison.

Cost (docs/survey.md): 2 CIC paints and 2 x 7 FFTs at the default 128^3 with interlacing.
"""

import math
from dataclasses import dataclass

import numpy as np

from .._errors import BullseyeError
from .._fft import rfftn, wavenumbers
from ..sim._cic import paint
from .catalog import shell_density

#: FKP power P_FKP of the weights 1 / (1 + n P_FKP), (Mpc/h)^3: about P0 of the galaxies near
#: k = 0.1 h/Mpc, where the weights matter most.
FKP_POWER = 1e4

#: Cells per side of the default mesh: 128^3 holds a 300 Mpc/h deep full-sky survey (a
#: 660 Mpc/h cube) at 5.2 Mpc/h cells, Nyquist 0.61 h/Mpc.
N_MESH = 128

#: Empty margin added on each side of the data's extent, as a fraction of it: a pair of
#: points and a periodic image of it are then at least 2 x padding x extent apart.
PADDING = 0.05

#: Width of the default k bins, h/Mpc.
K_BIN = 0.01

#: Columns of :meth:`SurveyMultipoles.columns`, units in their names.
COLUMNS = (
    "k_h_mpc",
    "k_mean_h_mpc",
    "p0_mpc_h3",
    "p2_mpc_h3",
    "p4_mpc_h3",
    "p0_error_mpc_h3",
    "p2_error_mpc_h3",
    "p4_error_mpc_h3",
    "n_modes",
)


@dataclass(frozen=True)
class SurveyMultipoles:
    """P0, P2 (and P4) of a survey catalogue in bins of |k|.

    Attributes
    ----------
    k : (n_bins,) float
        Bin centres, h/Mpc.
    k_mean : (n_bins,) float
        Mean |k| of each bin's modes, h/Mpc.
    p0, p2, p4 : (n_bins,) float
        Monopole, quadrupole, hexadecapole, (Mpc/h)^3, shot noise subtracted; ``p4`` NaN
        unless asked for.
    p0_error, p2_error, p4_error : (n_bins,) float
        Gaussian errors (module docstring), (Mpc/h)^3.
    n_modes : (n_bins,) float
        Independent modes of the mesh in each bin.
    normalisation : float
        I22 = alpha sum_r n_r w_r^2, (h/Mpc)^3.
    shot_noise : float
        S = (sum_g w_g^2 + alpha^2 sum_r w_r^2) / I22, (Mpc/h)^3.
    alpha : float
        sum_g w_g / sum_r w_r.
    fkp_power : float
        P_FKP of the weights, (Mpc/h)^3.
    box_origin : (3,) float
        Observer-frame corner of the mesh, Mpc/h.
    box_size : float
        Mesh side, Mpc/h.
    n_mesh : int
        Cells per side.
    interlacing : bool
        Whether a second, shifted mesh was averaged in.
    line_of_sight : (3,) float or None
        None for the local line of sight, else the fixed unit vector used.
    n_galaxies, n_randoms : int
        Points in the field.
    """

    k: np.ndarray
    k_mean: np.ndarray
    p0: np.ndarray
    p2: np.ndarray
    p4: np.ndarray
    p0_error: np.ndarray
    p2_error: np.ndarray
    p4_error: np.ndarray
    n_modes: np.ndarray
    normalisation: float
    shot_noise: float
    alpha: float
    fkp_power: float
    box_origin: np.ndarray
    box_size: float
    n_mesh: int
    interlacing: bool
    line_of_sight: np.ndarray | None
    n_galaxies: int
    n_randoms: int

    @property
    def cell_size(self):
        """Mesh cell, Mpc/h."""
        return self.box_size / self.n_mesh

    @property
    def nyquist(self):
        """Nyquist wavenumber pi / H of the mesh, h/Mpc."""
        return np.pi / self.cell_size

    def columns(self):
        """The bins as a dict of arrays named with their units (:data:`COLUMNS`)."""
        values = (self.k, self.k_mean, self.p0, self.p2, self.p4)
        values += (self.p0_error, self.p2_error, self.p4_error, self.n_modes)
        return dict(zip(COLUMNS, values, strict=True))


# --- inputs --------------------------------------------------------------------------------


def _points(position, what):
    """(N, 3) float64 observer-frame positions, finite, at least one."""
    p = np.asarray(position, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise BullseyeError(f"{what}: positions must be an (N, 3) array in Mpc/h, got {p.shape}")
    if len(p) == 0:
        raise BullseyeError(f"{what}: none given (an empty catalogue has no power spectrum)")
    if not np.all(np.isfinite(p)):
        raise BullseyeError(f"{what}: a position is not finite")
    return p


def _per_point(value, n, what, positive):
    """A scalar or (n,) array as (n,) float64, finite and positive (or non-negative)."""
    v = np.asarray(value, dtype=np.float64)
    if v.ndim == 0:
        v = np.full(n, float(v))
    if v.shape != (n,):
        raise BullseyeError(f"{what}: need one value per point ({n}), got shape {v.shape}")
    bad = ~np.isfinite(v) | ((v <= 0) if positive else (v < 0))
    if bad.any():
        need = "positive" if positive else "non-negative"
        raise BullseyeError(f"{what}: {np.count_nonzero(bad)} values not finite and {need}")
    return v


def _mesh_box(points, padding, box_origin, box_size):
    """(origin (3,), side) of the cubic mesh, Mpc/h: the data's bounding cube with
    ``padding`` on each side, or the given box, which must hold every point."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    if box_size is None:
        if not padding >= 0:
            raise BullseyeError(f"padding must be a non-negative fraction, got {padding}")
        extent = float((hi - lo).max())
        if not extent > 0:
            raise BullseyeError("the galaxies and randoms occupy a single point")
        side = extent * (1.0 + 2.0 * padding)
        return 0.5 * (lo + hi) - 0.5 * side, side
    side = float(box_size)
    origin = 0.5 * (lo + hi) - 0.5 * side if box_origin is None else np.asarray(box_origin, float)
    if not side > 0 or origin.shape != (3,):
        raise BullseyeError(f"box: need a positive side and a 3-vector origin, got {side}")
    if np.any(lo < origin) or np.any(hi >= origin + side):
        raise BullseyeError(f"box of {side:g} Mpc/h at {origin.tolist()} does not hold all points")
    return origin, side


def _unit_vector(line_of_sight):
    if line_of_sight is None:
        return None
    e = np.asarray(line_of_sight, dtype=np.float64)
    norm = np.sqrt(e @ e) if e.shape == (3,) else 0.0
    if not norm > 0 or not np.isfinite(norm):
        raise BullseyeError(f"line_of_sight must be a non-zero 3-vector, got {line_of_sight!r}")
    return e / norm


# --- the Fourier pieces ----------------------------------------------------------------------

#: The distinct index tuples of the symmetric tensors x_hat_i x_hat_j (l = 2) and
#: x_hat_i x_hat_j x_hat_l x_hat_m (l = 4), each with its multiplicity.
_PAIRS = [((i, j), 1 if i == j else 2) for i in range(3) for j in range(i, 3)]
_QUADS = [
    ((a, b, c, d), m)
    for a in range(3)
    for b in range(a, 3)
    for c in range(b, 3)
    for d in range(c, 3)
    for m in [24 // math.prod(math.factorial((a, b, c, d).count(i)) for i in range(3))]
]


def _legendre(ell, mu):
    if ell == 0:
        return np.ones_like(mu)
    if ell == 2:
        return 1.5 * mu**2 - 0.5
    return (35.0 * mu**4 - 30.0 * mu**2 + 3.0) / 8.0


class _Modes:
    """k_hat components, |k|, window and noise shape of the rfft half mesh, as broadcastable
    (n, 1, 1), (1, n, 1), (1, 1, n/2+1) pieces or full arrays."""

    def __init__(self, n, side, interlacing):
        cell = side / n
        k_full = wavenumbers(n, side)
        k_half = wavenumbers(n, side, real=True)
        self.axes = (k_full[:, None, None], k_full[None, :, None], k_half[None, None, :])
        k2 = self.axes[0] ** 2 + self.axes[1] ** 2 + self.axes[2] ** 2
        self.k = np.sqrt(k2)
        with np.errstate(invalid="ignore", divide="ignore"):
            inverse = np.where(k2 > 0, 1.0 / self.k, 0.0)
        self.unit = [a * inverse for a in self.axes]
        x = [0.5 * a * cell for a in self.axes]
        w2 = np.sinc(x[0] / np.pi) ** 4 * np.sinc(x[1] / np.pi) ** 4 * np.sinc(x[2] / np.pi) ** 4
        even = math.prod(1.0 - (2.0 / 3.0) * np.sin(xi) ** 2 for xi in x)
        if interlacing:
            odd = math.prod(np.cos(xi) * (5.0 + np.cos(xi) ** 2) / 6.0 for xi in x)
            even = 0.5 * (even + odd)
        self.window = np.sqrt(w2)  # W(k), the CIC window of the amplitude
        self.noise_shape = even / w2  # C(k) / W^2(k)
        self.shift_phase = np.exp(0.5j * cell * (self.axes[0] + self.axes[1] + self.axes[2]))
        # independent-mode weights: the k_last = 0 and Nyquist planes hold k and -k
        weight = np.ones(self.k.shape)
        edge = (np.arange(len(k_half)) == 0) | ((n % 2 == 0) & (np.arange(len(k_half)) == n // 2))
        weight[:, :, edge] = 0.5
        special = (np.arange(n) == 0) | ((n % 2 == 0) & (np.arange(n) == n // 2))
        weight[np.ix_(special, special, edge)] = 1.0
        weight[0, 0, 0] = 0.0
        self.weight = weight


def _cell_directions(n, side, origin):
    """x_hat at the cell centres of a mesh whose cell (0, 0, 0) is centred at ``origin`` +
    H / 2 along each axis: three broadcastable pieces and 1 / |x| (0 at the observer)."""
    cell = side / n
    centre = [origin[i] + (np.arange(n) + 0.5) * cell for i in range(3)]
    x = (centre[0][:, None, None], centre[1][None, :, None], centre[2][None, None, :])
    r2 = x[0] ** 2 + x[1] ** 2 + x[2] ** 2
    with np.errstate(divide="ignore"):
        inverse = np.where(r2 > 0, 1.0 / np.sqrt(r2), 0.0)
    return x, inverse


def _field_transforms(mesh, origin, side, modes, ells, fixed):
    """A_0, A_2, A_4 (None where not asked) of one painted mesh whose cell (0, 0, 0) is
    centred at ``origin`` + H / 2; the unnormalised FFT, window not yet divided out."""
    a0 = rfftn(mesh)
    out = {0: a0}
    if fixed is not None:
        mu = sum(fixed[i] * modes.unit[i] for i in range(3))
        for ell in ells[1:]:
            out[ell] = mu**ell * a0  # (k_hat . e)^l A_0: the plane-parallel powers
        return out
    x, inverse = _cell_directions(mesh.shape[0], side, origin)
    hat = [mesh * (xi * inverse) for xi in x]  # x_hat_i F, full meshes
    if 2 in ells:
        a2 = np.zeros_like(a0)
        for (i, j), m in _PAIRS:
            part = rfftn(hat[i] * (x[j] * inverse))
            part *= m * modes.unit[i] * modes.unit[j]
            a2 += part
        out[2] = a2
    if 4 in ells:
        a4 = np.zeros_like(a0)
        for (i, j, l, q), m in _QUADS:
            part = rfftn(hat[i] * (x[j] * x[l] * x[q] * inverse**3))
            part *= m * modes.unit[i] * modes.unit[j] * modes.unit[l] * modes.unit[q]
            a4 += part
        out[4] = a4
    return out


def _direction_moments(points, weight2, fixed, hexadecapole):
    """sum_p w_p^2 of 1, x_hat_i x_hat_j and (with ``hexadecapole``) x_hat_i x_hat_j x_hat_l
    x_hat_m (per :data:`_PAIRS` and :data:`_QUADS`) over all points: the self-pair
    (shot-noise) terms."""
    if fixed is not None:
        hat = np.broadcast_to(fixed, points.shape)
    else:
        r = np.sqrt(np.einsum("ij,ij->i", points, points))
        hat = np.divide(points, r[:, None], out=np.zeros_like(points), where=r[:, None] > 0)
    weighted = [weight2 * hat[:, i] for i in range(3)]
    second = {(i, j): float(weighted[i] @ hat[:, j]) for (i, j), _ in _PAIRS}
    fourth = {}
    if hexadecapole:
        fourth = {
            q: float(weighted[q[0]] @ (hat[:, q[1]] * hat[:, q[2]] * hat[:, q[3]]))
            for q, _ in _QUADS
        }
    return float(np.sum(weight2)), second, fourth


def _noise_legendre(modes, moments, ell):
    """sum_p w_p^2 L_l(k_hat . x_hat_p) on the half mesh, from the moments."""
    total, second, fourth = moments
    if ell == 0:
        return total
    mu2 = sum(m * modes.unit[i] * modes.unit[j] * second[(i, j)] for (i, j), m in _PAIRS)
    if ell == 2:
        return 0.5 * (3.0 * mu2 - total)
    mu4 = sum(
        m * modes.unit[a] * modes.unit[b] * modes.unit[c] * modes.unit[d] * fourth[(a, b, c, d)]
        for (a, b, c, d), m in _QUADS
    )
    return (35.0 * mu4 - 30.0 * mu2 + 3.0 * total) / 8.0


def _bins(k_edges, nyquist, fundamental):
    if k_edges is None:
        width = max(K_BIN, fundamental)
        k_edges = np.arange(0.0, nyquist + 0.5 * width, width)
    edges = np.asarray(k_edges, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0) or edges[0] < 0:
        raise BullseyeError("k_edges must be at least two increasing wavenumbers >= 0, h/Mpc")
    return edges


# --- the estimator ---------------------------------------------------------------------------


def survey_multipoles(
    galaxies,
    randoms,
    galaxy_density,
    random_density,
    galaxy_weight=None,
    random_weight=None,
    fkp_power=FKP_POWER,
    n_mesh=N_MESH,
    padding=PADDING,
    box_size=None,
    box_origin=None,
    k_edges=None,
    interlacing=True,
    hexadecapole=False,
    line_of_sight=None,
):
    """P0, P2 (and P4) of galaxies against randoms, local line of sight (module docstring).

    Parameters
    ----------
    galaxies, randoms : (N, 3), (M, 3) arrays
        Observer-frame comoving positions, Mpc/h (observer at the origin).
    galaxy_density, random_density : float or (N,), (M,) arrays
        The galaxies' expected number density n(x) at each point, (h/Mpc)^3 (for the FKP
        weights, the normalisation and the errors).
    galaxy_weight, random_weight : (N,), (M,) arrays, optional
        Systematic or completeness weights (default 1), multiplied by the FKP weight.
    fkp_power : float
        P_FKP of the weights 1 / (1 + n P_FKP), (Mpc/h)^3; 0 for unit FKP weights.
    n_mesh : int
        Cells per side.
    padding : float
        Margin on each side of the data's bounding cube, a fraction of its extent.
    box_size, box_origin : float, (3,) array, optional
        The mesh cube instead, Mpc/h (origin: its observer-frame corner; default centred on
        the data); every point must lie inside.
    k_edges : array, optional
        Bin edges, h/Mpc; default bins of max(0.01 h/Mpc, 2 pi / box_size) up to the
        Nyquist wavenumber.
    interlacing : bool
        Average in a mesh shifted by half a cell (aliasing suppressed).
    hexadecapole : bool
        Also P4 (15 more FFTs per mesh).
    line_of_sight : (3,) array, optional
        A fixed line of sight (plane-parallel estimator) instead of the local one.

    Returns
    -------
    SurveyMultipoles

    Raises
    ------
    BullseyeError
        One line: no galaxies or no randoms, positions not (N, 3) or not finite, a density
        that is not positive, a negative weight, a box that does not hold the points, bad
        bins or options.
    """
    gal = _points(galaxies, "galaxies")
    ran = _points(randoms, "randoms")
    n_g = _per_point(galaxy_density, len(gal), "galaxy number density", positive=True)
    n_r = _per_point(random_density, len(ran), "random number density", positive=True)
    w_g = _per_point(
        1.0 if galaxy_weight is None else galaxy_weight, len(gal), "galaxy weight", False
    )
    w_r = _per_point(
        1.0 if random_weight is None else random_weight, len(ran), "random weight", False
    )
    if not (np.isfinite(fkp_power) and fkp_power >= 0):
        raise BullseyeError(f"fkp_power must be a non-negative power in (Mpc/h)^3, got {fkp_power}")
    if int(n_mesh) != n_mesh or n_mesh < 8 or n_mesh % 2:
        raise BullseyeError(f"n_mesh must be an even number of cells >= 8, got {n_mesh}")
    n_mesh = int(n_mesh)
    w_g = w_g / (1.0 + n_g * fkp_power)
    w_r = w_r / (1.0 + n_r * fkp_power)
    if not (w_g.sum() > 0 and w_r.sum() > 0):
        raise BullseyeError("the galaxies' or the randoms' weights sum to zero")
    alpha = float(w_g.sum() / w_r.sum())
    norm = float(alpha * np.sum(n_r * w_r**2))
    fixed = _unit_vector(line_of_sight)
    ells = (0, 2, 4) if hexadecapole else (0, 2)

    points = np.concatenate([gal, ran])
    origin, side = _mesh_box(points, padding, box_origin, box_size)
    weights = np.concatenate([w_g, -alpha * w_r])
    weight2 = np.concatenate([w_g**2, alpha**2 * w_r**2])
    shot_noise = float(weight2.sum() / norm)
    modes = _Modes(n_mesh, side, interlacing)
    edges = _bins(k_edges, np.pi * n_mesh / side, 2 * np.pi / side)

    cell = side / n_mesh
    transforms = _field_transforms(
        paint(points - origin, n_mesh, side, weights), origin, side, modes, ells, fixed
    )
    if interlacing:
        # the mesh of the points shifted by +H/2: its cell i is centred at i H, and its
        # transform carries e^{-i k.H/2}, undone here (Sefusatti et al. 2016, eq. 36)
        shifted = _field_transforms(
            paint(points - origin + 0.5 * cell, n_mesh, side, weights),
            origin - 0.5 * cell,
            side,
            modes,
            ells,
            fixed,
        )
        for ell in ells:
            transforms[ell] = 0.5 * (transforms[ell] + modes.shift_phase * shifted[ell])
    for ell in ells:
        transforms[ell] /= modes.window

    moments = _direction_moments(points, weight2, fixed, hexadecapole)
    f0 = transforms[0]
    legendre_fields = {0: f0}
    if 2 in ells:
        legendre_fields[2] = 0.5 * (3.0 * transforms[2] - f0)
    if 4 in ells:
        legendre_fields[4] = (35.0 * transforms[4] - 30.0 * transforms[2] + 3.0 * f0) / 8.0

    which = np.digitize(modes.k, edges) - 1
    inside = (which >= 0) & (which < len(edges) - 1) & (modes.weight > 0)
    index = which[inside]
    weight = modes.weight[inside]
    n_bins = len(edges) - 1
    n_modes = np.bincount(index, weight, n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        k_mean = np.bincount(index, weight * modes.k[inside], n_bins) / n_modes
        poles = {}
        for ell in (0, 2, 4):
            if ell not in ells:
                poles[ell] = np.full(n_bins, np.nan)
                continue
            cross = (legendre_fields[ell] * np.conj(f0)).real
            noise = _noise_legendre(modes, moments, ell) * modes.noise_shape
            per_mode = (2 * ell + 1) * (cross - noise) / norm
            poles[ell] = np.bincount(index, weight * per_mode[inside], n_bins) / n_modes
        errors = _gaussian_errors(poles[0], n_modes, side**3, alpha, n_r, w_r, norm)
    return SurveyMultipoles(
        k=0.5 * (edges[1:] + edges[:-1]),
        k_mean=k_mean,
        p0=poles[0],
        p2=poles[2],
        p4=poles[4],
        p0_error=errors,
        p2_error=np.sqrt(5.0) * errors,
        p4_error=np.sqrt(9.0) * errors if hexadecapole else np.full(n_bins, np.nan),
        n_modes=n_modes,
        normalisation=norm,
        shot_noise=shot_noise,
        alpha=alpha,
        fkp_power=float(fkp_power),
        box_origin=np.asarray(origin, dtype=np.float64),
        box_size=float(side),
        n_mesh=n_mesh,
        interlacing=bool(interlacing),
        line_of_sight=fixed,
        n_galaxies=len(gal),
        n_randoms=len(ran),
    )


def _gaussian_errors(p0, n_modes, volume, alpha, n_r, w_r, norm):
    """FKP's Gaussian error of P0 per bin, (Mpc/h)^3 (module docstring): the randoms stand
    for the integral, int f n d^3x ~ alpha sum_r f(x_r), expanded in powers of P0."""
    power = np.maximum(np.nan_to_num(p0), 0.0)
    noise = 1.0 + alpha  # the galaxies' and the randoms' Poisson noise, in units of 1 / n
    sums = [np.sum(n_r ** (3 - m) * w_r**4) for m in range(3)]
    integral = alpha * (power**2 * sums[0] + 2 * noise * power * sums[1] + noise**2 * sums[2])
    return np.sqrt(volume / n_modes * integral) / norm


def catalog_multipoles(catalog, randoms, footprint, max_distance=None, min_distance=0.0, **options):
    """P0, P2 of a :class:`~bullseye.survey.catalog.SurveyCatalog` against randoms in its
    footprint, n(r) from the catalogue itself.

    n(r) is :func:`~bullseye.survey.catalog.shell_density` of the galaxies' distances (its
    weights, the footprint's solid angle, smoothed by 25 Mpc/h), interpolated linearly at
    the distances of the galaxies and of the randoms; the catalogue's weights are the
    galaxies' systematic weights.

    Parameters
    ----------
    catalog : SurveyCatalog
        The galaxies (observer-frame positions, Mpc/h).
    randoms : (M, 3) array
        Observer-frame positions of the randoms, Mpc/h (e.g.
        :func:`~bullseye.survey.catalog.catalog_randoms`).
    footprint : Footprint
        The sky covered (its solid angle, sr, sets n(r)).
    max_distance, min_distance : float, optional
        Range of n(r), Mpc/h; default the catalogue's farthest galaxy and 0.
    **options
        Of :func:`survey_multipoles`.

    Returns
    -------
    SurveyMultipoles
    """
    ran = _points(randoms, "randoms")
    if catalog.n_galaxies == 0:
        raise BullseyeError("galaxies: none given (an empty catalogue has no power spectrum)")
    edges, density = shell_density(
        catalog.distance,
        footprint.solid_angle(),
        catalog.weight,
        max_distance=max_distance,
        min_distance=min_distance,
    )
    centres = 0.5 * (edges[1:] + edges[:-1])
    n_g = np.interp(catalog.distance, centres, density)
    n_r = np.interp(np.sqrt(np.einsum("ij,ij->i", ran, ran)), centres, density)
    return survey_multipoles(
        catalog.position, ran, n_g, n_r, galaxy_weight=catalog.weight, **options
    )
