"""What a halo's mass implies about its inside: R_200m, sigma_vir and an NFW profile.

A PM run cannot resolve a halo's inside (R_200m is one 1.333 Mpc/h cell only near 1.7e14
Msun/h, about 840 particles at 128^3 in 170.667 Mpc/h), so the occupation model
(:mod:`bullseye.tracers.hod`) takes a halo's radius, velocity dispersion and density
profile from its mass alone:

- R_200m, the radius inside which the mean density is 200 times the mean matter density,
  M = (4 pi / 3) 200 rho_m R_200m^3, with rho_m = Omega_m rho_crit,0 comoving (so R_200m is
  comoving, Mpc/h);
- sigma_vir, the 1D velocity dispersion of a singular isothermal sphere of that mass and
  radius, V_200m / sqrt(2) with V_200m^2 = G M / (a R_200m) (km/s);
- the NFW profile (Navarro, Frenk & White 1997, ApJ 490, 493) truncated at R_200m, with the
  concentration-mass relation of Duffy et al. (2008, MNRAS 390, L64, Table 1, full sample,
  Delta = 200 mean): c = 10.14 (M / 2e12 Msun/h)^-0.081 (1 + z)^-1.01. Duffy et al. fit
  WMAP5 halos of 1e11-1e15 Msun/h at z <= 2; elsewhere (Omega_m = 1, say) it is an
  extrapolation, which only sets where satellites sit inside a halo.

Masses in Msun/h, lengths comoving Mpc/h, velocities km/s.
"""

import numpy as np
from scipy.special import lambertw

from .._errors import BullseyeError

#: Newton's constant, Mpc (km/s)^2 / Msun (IAU 2015 nominal values).
GRAVITATIONAL_CONSTANT = 4.300917e-9
#: Critical density today, h^2 Msun / Mpc^3 = Msun/h per (Mpc/h)^3: 3 H0^2 / (8 pi G)
#: with H0 = 100 h km/s/Mpc.
CRITICAL_DENSITY = 3.0 * 100.0**2 / (8.0 * np.pi * GRAVITATIONAL_CONSTANT)
#: Overdensity of a halo's radius, in units of the mean matter density.
DELTA_MEAN = 200.0
#: Duffy et al. (2008) Table 1, NFW, full sample, z = 0-2, Delta = 200 mean: A, B, C and
#: the pivot mass (Msun/h) of c = A (M / M_pivot)^B (1 + z)^C.
DUFFY_200M = (10.14, -0.081, -1.01, 2e12)


def _positive_mass(mass):
    mass = np.asarray(mass, dtype=np.float64)
    if not np.all(np.isfinite(mass)) or np.any(mass <= 0):
        raise BullseyeError("halo masses must be positive and finite (Msun/h)")
    return mass


def mean_matter_density(omega_m):
    """Comoving mean matter density Omega_m rho_crit,0, Msun/h per (Mpc/h)^3."""
    return float(omega_m) * CRITICAL_DENSITY


def r200m(mass, omega_m):
    """R_200m of halos of a mass, comoving Mpc/h.

    Parameters
    ----------
    mass : array_like
        Halo mass M_200m, Msun/h.
    omega_m : float
        Matter density today (the comoving mean density is Omega_m rho_crit,0).

    Returns
    -------
    ndarray or float
        R with M = (4 pi / 3) 200 rho_m R^3, comoving Mpc/h.
    """
    mass = _positive_mass(mass)
    volume = mass / (DELTA_MEAN * mean_matter_density(omega_m))
    return np.cbrt(volume / (4.0 * np.pi / 3.0))


def sigma_vir(mass, omega_m, scale_factor=1.0):
    """1D virial velocity dispersion of halos of a mass, km/s.

    The singular isothermal sphere's sigma = V_200m / sqrt(2), V_200m^2 = G M / R_phys with
    the physical radius R_phys = a R_200m (the same in Msun/h and Mpc/h: h cancels).

    Parameters
    ----------
    mass : array_like
        Halo mass, Msun/h.
    omega_m : float
        Matter density today.
    scale_factor : float
        a of the snapshot.

    Returns
    -------
    ndarray or float
        sigma_vir, km/s (peculiar, per Cartesian component).
    """
    radius = float(scale_factor) * r200m(mass, omega_m)
    return np.sqrt(GRAVITATIONAL_CONSTANT * _positive_mass(mass) / (2.0 * radius))


def concentration(mass, scale_factor=1.0):
    """NFW concentration c_200m = R_200m / r_s of Duffy et al. (2008), dimensionless.

    Parameters
    ----------
    mass : array_like
        M_200m, Msun/h.
    scale_factor : float
        a of the snapshot (z = 1/a - 1).
    """
    a_coef, b_coef, c_coef, pivot = DUFFY_200M
    redshift = 1.0 / float(scale_factor) - 1.0
    return a_coef * (_positive_mass(mass) / pivot) ** b_coef * (1.0 + redshift) ** c_coef


def nfw_enclosed(x):
    """NFW enclosed-mass shape mu(x) = ln(1 + x) - x / (1 + x), x = r / r_s."""
    x = np.asarray(x, dtype=np.float64)
    return np.log1p(x) - x / (1.0 + x)


def nfw_enclosed_fraction(radius, halo_radius, c):
    """Fraction of an NFW halo's mass inside ``radius``, truncated at ``halo_radius``.

    mu(c r / R) / mu(c), clipped to [0, 1] (radius and halo_radius in the same unit).
    """
    q = np.clip(np.asarray(radius, dtype=np.float64) / halo_radius, 0.0, 1.0)
    return nfw_enclosed(c * q) / nfw_enclosed(c)


def nfw_radii(u, halo_radius, c):
    """Radii whose enclosed NFW mass fraction is ``u``: the inverse of the profile's CDF.

    Exact, through the Lambert W function (Robotham & Howlett 2018, RNAAS 2, 55): mu(x) = p
    gives x = -1 - 1 / W0(-exp(-1 - p)).

    Parameters
    ----------
    u : array_like
        Enclosed mass fractions in [0, 1] (uniform draws give NFW-distributed radii).
    halo_radius : array_like
        Truncation radius R_200m (any length unit; the result has it).
    c : array_like
        Concentration R_200m / r_s.

    Returns
    -------
    ndarray
        Radii in [0, halo_radius].
    """
    c = np.asarray(c, dtype=np.float64)
    p = np.asarray(u, dtype=np.float64) * nfw_enclosed(c)
    w = lambertw(-np.exp(-1.0 - p), 0).real
    with np.errstate(invalid="ignore", divide="ignore"):
        x = -1.0 - 1.0 / w
    # At the branch point (p -> 0) W loses its digits: there mu(x) = x^2 / 2 + O(x^3).
    small = p < 1e-14
    x = np.where(small, np.sqrt(2.0 * p), x)
    return np.clip(x / c, 0.0, 1.0) * halo_radius
