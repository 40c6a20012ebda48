"""Sky coordinates and the distance-redshift relation against astropy."""

import numpy as np
import pytest

from bullseye.survey.sky import (
    DistanceRedshift,
    cartesian_from_radec,
    radec_from_cartesian,
    unit_vectors,
)


def test_known_directions():
    position = np.array([[2.0, 0, 0], [0, 3.0, 0], [0, 0, 1.0], [0, 0, -4.0], [-1.0, -1.0, 0]])
    ra, dec, r = radec_from_cartesian(position)
    np.testing.assert_allclose(ra, [0, 90, 0, 0, 225], atol=1e-12)
    np.testing.assert_allclose(dec, [0, 0, 90, -90, 0], atol=1e-12)
    np.testing.assert_allclose(r, [2, 3, 1, 4, np.sqrt(2)])


def test_radec_matches_astropy_cartesian_representation():
    from astropy.coordinates import CartesianRepresentation, SphericalRepresentation

    rng = np.random.default_rng(3)
    position = rng.normal(size=(200, 3)) * 100
    ra, dec, r = radec_from_cartesian(position)
    sph = CartesianRepresentation(*position.T).represent_as(SphericalRepresentation)
    np.testing.assert_allclose(ra, sph.lon.deg, atol=1e-9)
    np.testing.assert_allclose(dec, sph.lat.deg, atol=1e-9)
    np.testing.assert_allclose(r, sph.distance.value, rtol=1e-12)
    np.testing.assert_allclose(cartesian_from_radec(ra, dec, r), position, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(unit_vectors(ra, dec), axis=1), 1.0)


@pytest.mark.parametrize("omega_m, omega_lambda", [(1.0, 0.0), (0.34, 0.0), (0.3, None)])
def test_distance_and_redshift_match_astropy(omega_m, omega_lambda):
    import astropy.units as u
    from astropy.cosmology import LambdaCDM, z_at_value

    relation = DistanceRedshift(omega_m, omega_lambda)
    lam = 1 - omega_m if omega_lambda is None else omega_lambda
    reference = LambdaCDM(H0=100, Om0=omega_m, Ode0=lam, Tcmb0=0)
    z = np.array([0.0, 0.01, 0.05, 0.1, 0.2, 0.35])
    # Tabulated on 8193 steps and interpolated linearly: below 1e-5 Mpc/h at these depths.
    np.testing.assert_allclose(
        relation.distance(z), reference.comoving_distance(z).value, rtol=0, atol=1e-5
    )
    for distance in (10.0, 150.0, 600.0):
        expected = z_at_value(reference.comoving_distance, distance * u.Mpc).value
        assert relation.redshift(np.array([distance]))[0] == pytest.approx(expected, abs=1e-8)
    # low-z limit: cz = 100 km/s per Mpc/h times distance
    assert relation.redshift(np.array([1.0]))[0] * 299792.458 == pytest.approx(100, rel=1e-3)
