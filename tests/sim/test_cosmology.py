"""Tests of bullseye.sim.cosmology against results it cannot fake: exact EdS growth,
the Heath (1977) growth integral, the growth ODE's own residual, hand-computed
BBKS values, and analytic sigma(R) of power-law spectra."""

import dataclasses
import math
import pickle

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.special import gamma as gamma_fn

from bullseye import BullseyeError
from bullseye.sim.cosmology import PAPER_HIGH, PAPER_LOW, Cosmology, bbks_transfer, tophat_window

FLAT_LOW = Cosmology(omega_m=0.34, omega_lambda=0.66)
CLOSED = Cosmology(omega_m=0.5, omega_lambda=0.8)
NON_EDS = [PAPER_LOW, FLAT_LOW, CLOSED]


def heath_growth(cosmo, a):
    """Growing mode for matter + curvature + Lambda (Heath 1977, MNRAS 179, 351):
    D(a) proportional to E(a) Int_0^a da' / (a' E(a'))^3; returns (D/D(1), f)."""

    def integral(x):
        return quad(lambda y: (y * cosmo.efunc(y)) ** -3, 0.0, x, epsabs=0, epsrel=1e-13)[0]

    e = cosmo.efunc(a)
    d = e * integral(a) / (cosmo.efunc(1.0) * integral(1.0))
    # f = dlnD/dlna = dlnE/dlna + 1 / (a^2 E^3 I(a)).
    dlne = (-3 * cosmo.omega_m * a**-3 - 2 * cosmo.omega_k * a**-2) / (2 * e**2)
    f = dlne + 1.0 / (a**2 * e**3 * integral(a))
    return d, f


def test_einstein_de_sitter_growth_is_exact():
    a = np.array([0.01, 0.1, 0.5, 1.0, 2.0])
    assert np.array_equal(PAPER_HIGH.growth(a), a)
    assert np.array_equal(PAPER_HIGH.growth_rate(a), np.ones_like(a))
    assert np.array_equal(PAPER_HIGH.growth2(a), -3 / 7 * a**2)
    assert np.array_equal(PAPER_HIGH.growth_rate2(a), 2 * np.ones_like(a))
    assert PAPER_HIGH.efunc(0.25) == pytest.approx(8.0, rel=1e-15)
    assert PAPER_HIGH.hubble(1.0) == 100.0


def test_growth_ode_reproduces_eds_when_forced_through_the_solver():
    # omega_m a hair above 1 (omega_k = -1e-9) runs the ODE path; it must agree
    # with EdS to ~1e-9 (the curvature) plus the solver's rtol.
    c = Cosmology(omega_m=1 + 1e-9)
    a = np.array([1e-3, 0.1, 0.5, 1.0])
    assert not c.is_einstein_de_sitter
    np.testing.assert_allclose(c.growth(a), a, rtol=1e-8)
    np.testing.assert_allclose(c.growth_rate(a), 1.0, rtol=1e-8)
    np.testing.assert_allclose(c.growth2(a) / a**2, -3 / 7, rtol=1e-8)
    np.testing.assert_allclose(c.growth_rate2(a), 2.0, rtol=1e-8)


@pytest.mark.parametrize("cosmo", NON_EDS, ids=["open", "flat", "closed"])
def test_growth_matches_heath_integral(cosmo):
    # Independent formula by quadrature; the ODE is solved at rtol 1e-12, so
    # 1e-8 leaves room for the dense-output interpolation only.
    assert cosmo.growth(1.0) == pytest.approx(1.0, rel=1e-12)
    for a in (0.02, 0.2, 0.6, 1.0, 1.7):
        d, f = heath_growth(cosmo, a)
        assert cosmo.growth(a) == pytest.approx(d, rel=1e-8)
        assert cosmo.growth_rate(a) == pytest.approx(f, rel=1e-8)


def test_vectorised_growth_rates_match_heath_and_the_scalar_solver():
    """growth_rates_today: many backgrounds in one solve, each as Cosmology.growth_rate
    and Heath's integral (open, flat, closed, and Einstein-de Sitter exactly 1)."""
    from bullseye.sim.cosmology import growth_rates_today

    cosmologies = [*NON_EDS, PAPER_HIGH, Cosmology(omega_m=0.2, omega_lambda=0.8)]
    got = growth_rates_today(
        [c.omega_m for c in cosmologies], [c.omega_lambda for c in cosmologies]
    )
    for c, f in zip(cosmologies, got, strict=True):
        assert f == pytest.approx(float(c.growth_rate(1.0)), rel=1e-10)
        assert f == pytest.approx(heath_growth(c, 1.0)[1], rel=1e-8)
    assert growth_rates_today(1.0, 0.0) == pytest.approx(1.0, rel=1e-12)
    assert growth_rates_today(np.full((2, 3), 0.3), 0.7).shape == (2, 3)
    with pytest.raises(BullseyeError, match="omega_m must be positive"):
        growth_rates_today([0.3, 0.0], 0.7)


def test_simpson_rule_of_the_sigma_integral_is_scipys():
    """The sigma(R) integral's own composite Simpson rule against scipy's on the same
    uniform grid (scipy.integrate is not imported for it: 0.5 s a command)."""
    from scipy.integrate import simpson

    from bullseye.sim.cosmology import _SIGMA_LNX, _simpson_uniform

    y = np.exp(3 * _SIGMA_LNX) / (1 + np.exp(4 * _SIGMA_LNX))
    assert _simpson_uniform(y, _SIGMA_LNX[1] - _SIGMA_LNX[0]) == pytest.approx(
        simpson(y, x=_SIGMA_LNX), rel=1e-13
    )
    x = np.linspace(0.0, 2.0, 5)  # exact for a cubic
    assert _simpson_uniform(x**3 - x, 0.5) == pytest.approx(2.0, rel=1e-14)
    with pytest.raises(ValueError, match="odd number"):
        _simpson_uniform(np.ones(4), 1.0)


def test_growth_rates_today_refuse_a_bounce():
    from bullseye.sim.cosmology import growth_rates_today

    with pytest.raises(BullseyeError, match="bounces"):
        growth_rates_today(0.1, 2.0)


def test_paper_growth_rates():
    # docs/science.md: f = 0.52 open vs 0.55 flat at a = 1 for omega_m = 0.34; the
    # paper's Omega^0.6 = 0.5235 approximates the open value to ~1.5%.
    f_open = PAPER_LOW.growth_rate(1.0)
    f_flat = FLAT_LOW.growth_rate(1.0)
    assert 0.52 < f_open < 0.535
    assert f_open == pytest.approx(0.34**0.6, rel=0.015)
    assert 0.545 < f_flat < 0.555
    assert f_flat == pytest.approx(0.34**0.55, rel=0.005)  # Linder 2005 gamma = 0.55


@pytest.mark.parametrize("cosmo", NON_EDS, ids=["open", "flat", "closed"])
def test_growth_functions_satisfy_their_odes(cosmo):
    # Finite-difference residual of D'' + (2 + dlnE/dlna) D' = 1.5 Om(a) (D - source)
    # in ln a, using only the public D, f, D2, f2. Step 1e-4 in ln a: the
    # central difference's truncation error (h^2 D'''/6) is ~1e-8 relative, far
    # below what a wrong coefficient would leave (order 1).
    h = 1e-4
    for a in (0.05, 0.3, 1.0):
        la = math.log(a)
        grid = np.exp(la + h * np.array([-1.0, 0.0, 1.0]))
        lg = (-3 * cosmo.omega_m * a**-3 - 2 * cosmo.omega_k * a**-2) / (2 * cosmo.efunc(a) ** 2)
        om = cosmo.omega_m_of_a(a)
        d1 = cosmo.growth(grid)
        d1p = cosmo.growth_rate(grid) * d1
        d2 = cosmo.growth2(grid)
        d2p = cosmo.growth_rate2(grid) * d2
        d1pp = (d1p[2] - d1p[0]) / (2 * h)
        d2pp = (d2p[2] - d2p[0]) / (2 * h)
        res1 = d1pp + (2 + lg) * d1p[1] - 1.5 * om * d1[1]
        res2 = d2pp + (2 + lg) * d2p[1] - 1.5 * om * (d2[1] - d1[1] ** 2)
        assert abs(res1) < 1e-7 * d1[1]
        assert abs(res2) < 1e-7 * d1[1] ** 2


def test_second_order_growth_against_bouchet_fits():
    # Bouchet et al. (1995) fits: D2 = -3/7 Om^(-2/63) D^2 (open), -3/7 Om^(-1/143) D^2
    # (flat), f2 = 2 Om^(4/7) (open), 2 Om^(6/11) (flat); fits good to < 1%.
    om = 0.34
    assert PAPER_LOW.growth2(1.0) == pytest.approx(-3 / 7 * om ** (-2 / 63), rel=0.01)
    assert FLAT_LOW.growth2(1.0) == pytest.approx(-3 / 7 * om ** (-1 / 143), rel=0.01)
    assert PAPER_LOW.growth_rate2(1.0) == pytest.approx(2 * om ** (4 / 7), rel=0.01)
    assert FLAT_LOW.growth_rate2(1.0) == pytest.approx(2 * om ** (6 / 11), rel=0.01)
    # Early times are Einstein-de Sitter in every model.
    for c in NON_EDS:
        assert c.growth2(1e-4) / c.growth(1e-4) ** 2 == pytest.approx(-3 / 7, rel=1e-3)


def test_bbks_coefficients_pinned():
    # Hand computation at q = 1: ln(3.34)/2.34 = 0.5153721;
    # 1 + 3.89 + 16.1^2 + 5.46^3 + 6.71^4 = 1 + 3.89 + 259.21 + 162.771336 + 2027.169594
    # = 2454.040930, ^(-1/4) = 0.1420789; T = 0.0732235.
    assert bbks_transfer(1.0) == pytest.approx(0.0732235006, rel=1e-8)
    # q = 0.1, 0.01, 10 evaluated by hand the same way (30-digit arithmetic).
    assert bbks_transfer(0.1) == pytest.approx(0.622308291897, rel=1e-10)
    assert bbks_transfer(0.01) == pytest.approx(0.973037993475, rel=1e-10)
    assert bbks_transfer(10.0) == pytest.approx(0.00202987669756, rel=1e-10)
    assert bbks_transfer(0.0) == 1.0
    # q = k / gamma with both in h/Mpc: the paper's shape at k = 0.225 h/Mpc is q = 1.
    assert PAPER_HIGH.transfer(0.225) == pytest.approx(bbks_transfer(1.0), rel=1e-14)


def test_tophat_window_series_and_closed_form_agree():
    x = np.array([1e-3, 9.9e-3, 1.01e-2, 0.5, 3.0])
    closed = 3 * (np.sin(x) - x * np.cos(x)) / x**3
    np.testing.assert_allclose(tophat_window(x)[2:], closed[2:], rtol=1e-14)
    # Below 1e-2 the closed form has lost ~6 digits; compare with the series to 1e-9.
    np.testing.assert_allclose(tophat_window(x)[:2], closed[:2], rtol=1e-6)
    assert tophat_window(0.0) == 1.0


@pytest.mark.parametrize("cosmo", [PAPER_HIGH, PAPER_LOW], ids=["high", "low"])
def test_sigma8_normalisation_by_independent_quadrature(cosmo):
    def integrand(lnk):
        k = math.exp(lnk)
        return k**3 * cosmo.linear_power(k) * tophat_window(8 * k) ** 2 / (2 * math.pi**2)

    # Adaptive quadrature over ln k in decades (the window oscillates above k ~ 1).
    edges = np.log(np.logspace(-6, 3, 19))
    total = sum(
        quad(integrand, lo, hi, epsrel=1e-11, limit=200)[0]
        for lo, hi in zip(edges[:-1], edges[1:], strict=True)
    )
    assert math.sqrt(total) == pytest.approx(cosmo.sigma8, rel=1e-6)
    assert cosmo.sigma_r(8.0) == pytest.approx(cosmo.sigma8, rel=1e-12)
    # Linear theory: sigma scales with D(a).
    assert cosmo.sigma_r(8.0, a=0.5) == pytest.approx(cosmo.sigma8 * cosmo.growth(0.5), rel=1e-12)


def _power_law_file(tmp_path, n):
    k = np.logspace(-3, 2, 11)
    path = tmp_path / f"power_{n}.txt"
    np.savetxt(path, np.column_stack([k, k**n]), header="k [h/Mpc]  P [(Mpc/h)^3]")
    return path


def _tophat_integral(n):
    # Int_0^inf x^(n+2) W(x)^2 dx = (9 pi / 2) Int t^(n-1) J_{3/2}(t)^2 dt, and
    # Int t^-l J_v^2 dt = G(l) G(v + (1-l)/2) / (2^l G((1+l)/2)^2 G(v + (1+l)/2))
    # (Gradshteyn & Ryzhik 6.574.2) with l = 1 - n, v = 3/2, valid for -3 < n < 1.
    lam, nu = 1 - n, 1.5
    bessel = (
        gamma_fn(lam)
        * gamma_fn(nu + (1 - lam) / 2)
        / (2**lam * gamma_fn((1 + lam) / 2) ** 2 * gamma_fn(nu + (1 + lam) / 2))
    )
    return 4.5 * math.pi * bessel


@pytest.mark.parametrize("n", [-1.0, -2.0, -1.5])
def test_sigma_r_of_power_law_spectrum_is_analytic(tmp_path, n):
    # P = A k^n exactly (log-log interpolation and its power-law extension are
    # exact for a power law). Then sigma_TH^2(R) = A/(2 pi^2) R^-(3+n) I_TH(n) and
    # sigma_G^2(R) = A/(2 pi^2) R^-(3+n) Gamma((3+n)/2) / 2.
    assert _tophat_integral(-2.0) == pytest.approx(3 * math.pi / 5, rel=1e-14)
    cosmo = Cosmology(power_spectrum_file=_power_law_file(tmp_path, n), sigma8=0.8)
    amp = 0.8**2 * 2 * math.pi**2 * 8.0 ** (3 + n) / _tophat_integral(n)
    for radius in (2.0, 5.0, 20.0):
        gauss = math.sqrt(amp / (2 * math.pi**2) * radius ** -(3 + n) * gamma_fn((3 + n) / 2) / 2)
        tophat = 0.8 * (8.0 / radius) ** ((3 + n) / 2)
        # 1e-5: the grid's truncation at x = 1e-5 and 1e4 (smaller than 1e-6 for
        # these slopes) and Simpson's rule on the under-resolved x > 1e3 tail.
        assert cosmo.sigma_r(radius, window="gaussian") == pytest.approx(gauss, rel=1e-5)
        assert cosmo.sigma_r(radius) == pytest.approx(tophat, rel=1e-5)
    assert cosmo.linear_power(1.0) == pytest.approx(amp, rel=1e-5)
    assert cosmo.linear_power(0.0) == 0.0


def test_tabulated_transfer_reproduces_bbks(tmp_path):
    k = np.logspace(-5, 3, 2000)
    path = tmp_path / "transfer.txt"
    np.savetxt(path, np.column_stack([k, bbks_transfer(k / 0.225)]))
    tab = Cosmology(power_spectrum_file=str(path), power_spectrum_kind="transfer")
    probe = np.array([1e-3, 0.02, 0.1, 0.5, 2.0])
    # Log-log interpolation error over a step dlnk = 0.0092: ~ (dlnk)^2 / 8 times
    # the log-curvature of T, below 1e-5.
    np.testing.assert_allclose(tab.transfer(probe), PAPER_HIGH.transfer(probe), rtol=1e-5)
    np.testing.assert_allclose(tab.linear_power(probe), PAPER_HIGH.linear_power(probe), rtol=2e-5)


def test_power_file_amplitude_is_irrelevant(tmp_path):
    k = np.logspace(-4, 2, 400)
    p = k * bbks_transfer(k / 0.225) ** 2
    for scale in (1.0, 1e6):
        np.savetxt(tmp_path / "p.txt", np.column_stack([k, scale * p]))
        c = Cosmology(power_spectrum_file=tmp_path / "p.txt")
        assert c.linear_power(0.1) == pytest.approx(PAPER_HIGH.linear_power(0.1), rel=1e-4)
    with pytest.raises(BullseyeError, match="tabulates P"):
        c.transfer(0.1)


@pytest.mark.parametrize(
    "content, message",
    [
        ("0.1 1 2\n0.2 1 2\n", "two columns"),
        ("0.2 1\n0.1 1\n", "strictly increasing"),
        ("0.1 1\n0.2 -1\n", "positive"),
        ("0.1 1\nabc def\n", "not numeric"),
        ("0.1 1\n", "two rows"),
        ("0.1 1\n0.2 nan\n", "non-finite"),
    ],
)
def test_bad_power_spectrum_files(tmp_path, content, message):
    path = tmp_path / "bad.txt"
    path.write_text(content)
    with pytest.raises(BullseyeError, match=message):
        Cosmology(power_spectrum_file=path)


def test_missing_power_spectrum_file(tmp_path):
    with pytest.raises(BullseyeError, match="cannot read"):
        Cosmology(power_spectrum_file=tmp_path / "absent.txt")


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"omega_m": 0.0}, "omega_m"),
        ({"omega_m": -0.3}, "omega_m"),
        ({"h": 0.0}, "h"),
        ({"sigma8": -1.0}, "sigma8"),
        ({"gamma": 0.0}, "gamma"),
        ({"omega_m": "abc"}, "omega_m"),
        ({"n_s": float("nan")}, "n_s"),
        ({"power_spectrum_kind": "spline"}, "power_spectrum_kind"),
        ({"omega_m": 0.1, "omega_lambda": 2.0}, "non-positive"),
    ],
)
def test_invalid_parameters_are_one_line_errors(kwargs, name):
    with pytest.raises(BullseyeError, match=name) as info:
        Cosmology(**kwargs)
    assert "\n" not in str(info.value)


def test_scale_factor_validated_and_shapes_kept():
    with pytest.raises(BullseyeError, match="scale factor"):
        PAPER_LOW.growth(0.0)
    with pytest.raises(BullseyeError, match="scale factor"):
        PAPER_LOW.growth(10.0)
    assert isinstance(PAPER_LOW.growth(0.5), float)
    assert PAPER_LOW.growth(np.ones((2, 3)) * 0.5).shape == (2, 3)
    assert PAPER_LOW.sigma_r(np.array([4.0, 8.0])).shape == (2,)


def test_frozen_hashable_and_cache_not_compared():
    a = Cosmology(omega_m=0.34)
    a.growth(0.5)  # fills the cache
    assert a == PAPER_LOW and hash(a) == hash(PAPER_LOW)
    with pytest.raises(AttributeError):
        a.omega_m = 0.3
    assert "gamma = 0.225 h/Mpc (Gamma*h = 0.15 1/Mpc)" in PAPER_HIGH.summary()


def test_pickle_and_replace_keep_the_model():
    # The executor ships cosmologies to worker processes; replace() must not
    # carry another model's cached growth table.
    PAPER_LOW.growth(0.5)
    clone = pickle.loads(pickle.dumps(PAPER_LOW))
    assert clone == PAPER_LOW and clone.growth(0.5) == PAPER_LOW.growth(0.5)
    other = dataclasses.replace(PAPER_LOW, omega_m=0.3)
    assert other.growth(0.5) == pytest.approx(heath_growth(other, 0.5)[0], rel=1e-8)
