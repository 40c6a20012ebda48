"""The Schechter magnitude limit: the incomplete gamma function against brute-force integrals,
the distance modulus against the Einstein-de Sitter closed form, and a mock's n(r) against
the selection it was drawn with."""

import json

import numpy as np
import pytest
from scipy.integrate import quad, simpson

from bullseye import BullseyeError
from bullseye.sim.snapshot import Snapshot
from bullseye.survey.mock import mock_catalog, mock_randoms
from bullseye.survey.selection import (
    Schechter,
    distance_modulus,
    schechter_fraction,
    selection_peak,
    upper_gamma,
)

C_OVER_H0 = 2997.92458  # Mpc/h


@pytest.mark.parametrize("a", [-1.5, -1.0, -0.21, 0.0, 0.79, 2.5])
@pytest.mark.parametrize("x", [0.02, 0.7, 4.0])
def test_upper_gamma_is_the_integral(a, x):
    brute, _ = quad(lambda t: t ** (a - 1) * np.exp(-t), x, np.inf, epsabs=0, epsrel=1e-11)
    assert upper_gamma(a, x) == pytest.approx(brute, rel=1e-8)


@pytest.mark.parametrize("alpha", [-1.21, -0.5])
def test_schechter_density_is_the_magnitude_integral(alpha):
    lf = Schechter(alpha=alpha)

    def phi(m):  # the Schechter function in magnitudes, per mag per (Mpc/h)^3
        x = 10 ** (0.4 * (lf.m_star - m))
        return 0.4 * np.log(10) * lf.phi_star * x ** (alpha + 1) * np.exp(-x)

    for bright, faint in ((-23, -16), (-21, -19.66), (-19, -13)):
        brute, _ = quad(phi, bright, faint, epsabs=0, epsrel=1e-10)
        assert lf.density(bright, faint) == pytest.approx(brute, rel=1e-8)


def test_distance_modulus_in_einstein_de_sitter():
    z = np.array([0.01, 0.05, 0.2])
    comoving = 2 * C_OVER_H0 * (1 - 1 / np.sqrt(1 + z))
    expected = 5 * np.log10((1 + z) * comoving) + 25
    np.testing.assert_allclose(distance_modulus(comoving, 1.0, 0.0), expected, atol=1e-6)


def test_fraction_is_one_near_and_the_luminosity_ratio_far():
    lf = Schechter(mag_limit=14.0)
    r = np.array([2.0, 5.0, 30.0, 60.0])
    fraction = schechter_fraction(r, lf, 1.0, 0.0)
    limit = 14.0 - distance_modulus(r, 1.0, 0.0)
    # nearer than 10 Mpc/h the whole range to -16 is visible
    assert np.all(limit[:2] > -16) and np.all(fraction[:2] == 1.0)
    ratio = lf.density(-23, limit[2:]) / lf.density(-23, -16)
    np.testing.assert_allclose(fraction[2:], ratio, rtol=1e-12)
    assert np.all(np.diff(fraction) <= 0)
    with pytest.raises(BullseyeError, match="bright < faint"):
        Schechter(bright=-16, faint=-20)


def _uniform_snapshot(n=200000, box=100.0, seed=0):
    rng = np.random.default_rng(seed)
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=1.0,
        omega_lambda=0.0,
        h=0.7,
        position=(rng.random((n, 3)) * box).astype(np.float32),
        velocity=rng.normal(0, 300, (n, 3)).astype(np.float32),
        id=np.arange(n, dtype=np.uint64),
    )


def test_mock_n_of_r_follows_the_schechter_fraction():
    snap = _uniform_snapshot()
    lf = Schechter(mag_limit=14.0)
    density = 0.15
    cat = mock_catalog(snap, max_distance=48.0, number_density=density, schechter=lf, seed=4)
    real = mock_catalog(
        snap, max_distance=48.0, number_density=density, schechter=lf, seed=4, space="real"
    )
    assert json.loads(cat.meta["PROVENANCE"])["schechter"]["mag_limit"] == 14.0
    edges = np.linspace(2.0, 46.0, 12)
    # n(r) 4 pi r^2 integrated over each bin (Simpson's rule on 201 points, far below the
    # Poisson error)
    r = np.linspace(edges[:-1], edges[1:], 201, axis=1)
    weight = density * 4 * np.pi * r**2 * schechter_fraction(r, lf, 1.0, 0.0)
    expected = simpson(weight, x=r, axis=1)
    counts, _ = np.histogram(real["DIST_MPCH"], edges)
    chi2 = np.sum((counts - expected) ** 2 / expected)
    # 11 Poisson bins: chi^2 beyond 40 has probability below 1e-4
    assert chi2 < 40 and np.all(np.abs(counts - expected) < 5 * np.sqrt(expected))
    # the same per-particle draw in both spaces: galaxies well inside the depth in both
    inner = set(real["ID"][real["DIST_MPCH"] < 30]) & set(cat["ID"])
    assert len(inner) > 0.9 * np.count_nonzero(real["DIST_MPCH"] < 30)
    randoms = mock_randoms(real, factor=3, seed=2)
    counts_r, _ = np.histogram(randoms["DIST_MPCH"], edges)
    share = expected / expected.sum()
    assert np.all(np.abs(counts_r / counts_r.sum() - share) < 5 * np.sqrt(share / len(randoms)))


def test_selection_peak_of_an_exponential():
    # r^2 exp(-r / 20) peaks at r = 40 Mpc/h; the grid of 2000 points over 100 Mpc/h is 0.05
    assert selection_peak(lambda r: np.exp(-r / 20.0), 100.0) == pytest.approx(40.0, abs=0.05)
