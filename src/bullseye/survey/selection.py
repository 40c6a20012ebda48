"""A magnitude-limited selection: the fraction of a volume-limited sample that a flux limit
keeps at each distance, from a Schechter luminosity function (docs/survey.md, "Magnitude
limit").

The luminosity function (Schechter 1976) in absolute magnitude M (here M - 5 log10 h):

    phi(M) dM = 0.4 ln 10 phi* x^(alpha + 1) exp(-x) dM,   x = L / L* = 10^(0.4 (M* - M)),

so the number density of galaxies between luminosities x_lo and x_hi (in units of L*) is
phi* [Gamma(alpha + 1, x_lo) - Gamma(alpha + 1, x_hi)], with Gamma the upper incomplete gamma
function. A galaxy at luminosity distance D_L is seen when its apparent magnitude
m = M + 5 log10(D_L / (Mpc/h)) + 25 is at most m_lim: with D_L in Mpc/h (astropy, H0 = 100),
the distance modulus carries the -5 log10 h of M - 5 log10 h. **K-corrections and evolution
are ignored** (a low-z survey: at z = 0.1 a b_J K-correction is about 0.2 mag, which shifts
the limit by that much).

The parent sample is volume-limited between the absolute magnitudes ``bright`` and ``faint``;
at distance r the limit keeps those brighter than min(faint, m_lim - mu(r)), so the fraction
is 1 out to the distance where m_lim - mu = faint and falls beyond it.

Defaults: the 2dFGRS luminosity function of Norberg et al. (2002, MNRAS 336, 907), M* - 5
log10 h = -19.66, alpha = -1.21, phi* = 1.61e-2 (h/Mpc)^3, and its apparent limit
b_J = 19.45; the absolute range -23 to -16 is this module's choice (the parent sample must be
finite at the faint end).
"""

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from .._errors import BullseyeError
from .sky import DistanceRedshift

#: Norberg et al. (2002), 2dFGRS b_J: M* - 5 log10 h, alpha, phi* in (h/Mpc)^3.
NORBERG_M_STAR = -19.66
NORBERG_ALPHA = -1.21
NORBERG_PHI_STAR = 1.61e-2
#: The 2dFGRS apparent magnitude limit, b_J.
TWODF_MAG_LIMIT = 19.45


def upper_gamma(a, x):
    """The upper incomplete gamma function Gamma(a, x) = int_x^inf t^(a - 1) e^-t dt, x > 0,
    for any real a (scipy's ``gammaincc`` takes a > 0 only).

    For a <= 0 it steps up with Gamma(a, x) = (Gamma(a + 1, x) - x^a e^-x) / a (from an
    integration by parts) to a + k > 0, or to a + k = 0 where Gamma(0, x) = E_1(x)."""
    from scipy.special import exp1, gamma, gammaincc

    x = np.asarray(x, dtype=np.float64)
    if np.any(x <= 0):
        raise BullseyeError("the upper incomplete gamma function needs x > 0 here")
    steps = max(int(np.ceil(-a)), 0)
    top = a + steps  # in (0, 1) for a non-integer a <= 0, 0 for a non-positive integer
    value = exp1(x) if abs(top) < 1e-12 else gammaincc(top, x) * gamma(top)
    for k in range(steps, 0, -1):
        b = a + k - 1  # Gamma(b, x) from Gamma(b + 1, x)
        value = (value - x**b * np.exp(-x)) / b
    return value


@dataclass(frozen=True)
class Schechter:
    """A Schechter luminosity function and an apparent magnitude limit.

    Attributes
    ----------
    m_star : float
        M* - 5 log10 h (mag).
    alpha : float
        Faint-end slope.
    mag_limit : float
        Apparent magnitude limit m_lim (mag).
    bright, faint : float
        Absolute magnitude range of the volume-limited parent sample, M - 5 log10 h.
    phi_star : float
        Normalisation, (h/Mpc)^3 (only the densities use it; the fraction does not).
    """

    m_star: float = NORBERG_M_STAR
    alpha: float = NORBERG_ALPHA
    mag_limit: float = TWODF_MAG_LIMIT
    bright: float = -23.0
    faint: float = -16.0
    phi_star: float = NORBERG_PHI_STAR

    def __post_init__(self):
        values = asdict(self)
        if not all(np.isfinite(v) for v in values.values()):
            raise BullseyeError(f"Schechter parameters must be finite, got {values}")
        if not self.bright < self.faint:
            raise BullseyeError(
                f"the absolute magnitude range needs bright < faint, got {self.bright:g} "
                f"and {self.faint:g}"
            )
        if not self.phi_star > 0:
            raise BullseyeError(f"phi* must be positive, got {self.phi_star:g} (h/Mpc)^3")

    def _x(self, magnitude):
        return 10.0 ** (0.4 * (self.m_star - np.asarray(magnitude, dtype=np.float64)))

    def density(self, bright, faint):
        """Number density of galaxies with bright <= M - 5 log10 h <= faint, (h/Mpc)^3:
        phi* [Gamma(alpha + 1, x(faint)) - Gamma(alpha + 1, x(bright))]; 0 where faint <=
        bright."""
        bright, faint = np.broadcast_arrays(
            np.asarray(bright, dtype=np.float64), np.asarray(faint, dtype=np.float64)
        )
        faint = np.maximum(faint, bright)
        a = self.alpha + 1.0
        return self.phi_star * (upper_gamma(a, self._x(faint)) - upper_gamma(a, self._x(bright)))

    def attributes(self):
        """The parameters as a dict (provenance)."""
        return {k: float(v) for k, v in asdict(self).items()}


@lru_cache(maxsize=8)
def _background(omega_m, omega_lambda):
    """(DistanceRedshift, astropy cosmology) of a background, built once: an astropy
    cosmology takes 0.1 s to make, and the rings evaluate the selection per wedge."""
    relation = DistanceRedshift(omega_m, omega_lambda)
    return relation, relation.astropy()


def distance_modulus(distance, omega_m, omega_lambda=None):
    """mu - 5 log10 h = 5 log10(D_L / (Mpc/h)) + 25 (mag) at comoving distances (Mpc/h) in the
    model's background (astropy.cosmology, H0 = 100 km/s/Mpc)."""
    distance = np.asarray(distance, dtype=np.float64)
    if np.any(distance <= 0):
        raise BullseyeError("a distance modulus needs positive distances")
    relation, cosmology = _background(float(omega_m), omega_lambda)
    z = relation.redshift(distance.ravel())
    luminosity = cosmology.luminosity_distance(z).value.reshape(distance.shape)
    return 5.0 * np.log10(luminosity) + 25.0


def schechter_fraction(distance, schechter, omega_m, omega_lambda=None):
    """The fraction phi(r) of a volume-limited sample (``bright`` to ``faint``) brighter than
    the apparent limit at comoving distance r (Mpc/h); K-corrections ignored.

    Parameters
    ----------
    distance : array
        Comoving distances, Mpc/h (positive).
    schechter : Schechter
        The luminosity function, limit and absolute range.
    omega_m, omega_lambda : float
        The background (omega_lambda None: flat).

    Returns
    -------
    array
        phi(r) in [0, 1], the shape of ``distance``.
    """
    limit = schechter.mag_limit - distance_modulus(distance, omega_m, omega_lambda)
    faint = np.minimum(limit, schechter.faint)
    total = schechter.density(schechter.bright, schechter.faint)
    return np.clip(schechter.density(schechter.bright, faint) / total, 0.0, 1.0)


def schechter_selection(number_density, schechter, omega_m, omega_lambda=None):
    """n(r) = ``number_density`` phi(r) ((h/Mpc)^3 at Mpc/h): a volume-limited density thinned
    by the magnitude limit (:func:`schechter_fraction`; r = 0 counts as fully seen)."""

    def selection(r):
        r = np.asarray(r, dtype=np.float64)
        seen = schechter_fraction(np.maximum(r, 1e-6), schechter, omega_m, omega_lambda)
        return float(number_density) * seen

    return selection


def selection_peak(selection, max_distance, points=2000):
    """Distance (Mpc/h) where galaxies per unit distance, r^2 n(r), peak in (0, max_distance],
    on a grid of ``points``."""
    r = np.linspace(max_distance / points, max_distance, points)
    return float(r[np.argmax(r**2 * selection(r))])
