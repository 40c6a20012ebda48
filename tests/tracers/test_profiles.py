"""R_200m, sigma_vir and the NFW profile against independent twins: astropy's constants
and units for the physical scales, numerical integrals and root finding for the profile."""

import numpy as np
import pytest
from astropy import constants, units
from scipy.integrate import quad
from scipy.optimize import brentq

from bullseye import BullseyeError
from bullseye.tracers import profiles


def test_the_critical_density_is_astropys():
    h = 0.7
    rho = 3 * (100 * h * units.km / units.s / units.Mpc) ** 2 / (8 * np.pi * constants.G)
    expected = rho.to(units.Msun / units.Mpc**3).value / h**2  # Msun/h per (Mpc/h)^3
    # the constants' digits (IAU nominal G M_sun against CODATA G and M_sun): 1e-4
    assert profiles.CRITICAL_DENSITY == pytest.approx(expected, rel=1e-4)


@pytest.mark.parametrize("omega_m, a", [(0.3, 1.0), (1.0, 1.0), (0.34, 0.5)])
def test_r200m_and_sigma_vir_follow_from_the_mass_in_physical_units(omega_m, a):
    h = 0.7
    mass = np.array([1e12, 3e13, 1e15])  # Msun/h
    radius = profiles.r200m(mass, omega_m)
    rho_m = (
        omega_m * 3 * (100 * h * units.km / units.s / units.Mpc) ** 2 / (8 * np.pi * constants.G)
    )
    m_physical = mass / h * units.Msun
    r_comoving = ((m_physical / (4 / 3 * np.pi * 200 * rho_m)) ** (1 / 3)).to(units.Mpc)
    np.testing.assert_allclose(radius, r_comoving.value * h, rtol=1e-4)  # constants' digits
    v2 = constants.G * m_physical / (a * r_comoving)
    sigma = np.sqrt(v2 / 2).to(units.km / units.s).value
    np.testing.assert_allclose(profiles.sigma_vir(mass, omega_m, a), sigma, rtol=1e-4)


def test_the_concentration_is_duffys_at_the_pivot():
    # Duffy et al. 2008 Table 1 (full sample, Delta = 200 mean): A = 10.14 at 2e12 Msun/h, z = 0
    assert profiles.concentration(2e12) == pytest.approx(10.14, rel=1e-12)
    assert profiles.concentration(2e14) == pytest.approx(10.14 * 100**-0.081, rel=1e-12)
    assert profiles.concentration(2e12, 0.5) == pytest.approx(10.14 * 2**-1.01, rel=1e-12)


def test_the_enclosed_mass_is_the_integral_of_the_nfw_density():
    for x in (0.01, 0.5, 3.0, 20.0):
        integral = quad(lambda s: s**2 / (s * (1 + s) ** 2), 0, x, epsabs=0, epsrel=1e-12)[0]
        assert profiles.nfw_enclosed(x) == pytest.approx(integral, rel=1e-9)


@pytest.mark.parametrize("c", [2.0, 8.0, 25.0])
def test_nfw_radii_invert_the_enclosed_fraction(c):
    u = np.array([0.0, 1e-6, 0.01, 0.3, 0.5, 0.9, 0.999999, 1.0])
    radius = profiles.nfw_radii(u, 2.0, c)
    for fraction, r in zip(u[1:-1], radius[1:-1], strict=True):
        root = brentq(
            lambda s, f=fraction: profiles.nfw_enclosed_fraction(s, 2.0, c) - f, 0, 2.0, xtol=1e-14
        )
        # the Lambert W inverse near u = 0 (the branch point) loses digits: 1e-6 relative
        assert r == pytest.approx(root, rel=1e-6)
    assert radius[0] == 0 and radius[-1] == pytest.approx(2.0, rel=1e-9)


def test_a_non_positive_mass_is_one_line():
    with pytest.raises(BullseyeError, match="positive"):
        profiles.r200m([1e12, 0.0], 0.3)
    with pytest.raises(BullseyeError, match="positive"):
        profiles.sigma_vir(-1.0, 0.3)
