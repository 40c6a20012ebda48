"""Background cosmology, linear growth and the linear power spectrum.

Units: wavenumbers k in h/Mpc, lengths in Mpc/h, power in (Mpc/h)^3, the
Hubble rate in km/s per Mpc/h; the scale factor a is 1 today.

- Background: E(a) = H(a)/H0 = sqrt(omega_m a^-3 + omega_k a^-2 + omega_lambda)
  with omega_k = 1 - omega_m - omega_lambda (open, flat-Lambda and closed alike;
  radiation neglected, as in the paper's simulations).
- Growth: D(a) and the second-order (2LPT) growth D2(a) from the growth ODEs
  (Bouchet et al. 1995, A&A 296, 575, eqs. 13-14; Scoccimarro 1998, MNRAS 299,
  1097), in ln a,

      D'' + (2 + dlnE/dlna) D'  = (3/2) Omega_m(a) D,
      D2'' + (2 + dlnE/dlna) D2' = (3/2) Omega_m(a) (D2 - D^2),

  solved once per cosmology and interpolated. D(1) = 1. Sign convention:
  D2 is negative, D2 = -3/7 D^2 exactly in Einstein-de Sitter, and the 2LPT
  position is x = q + D psi1 + D2 psi2 (see :mod:`bullseye.sim.ic`).
- Spectrum: P(k, a) = A k^n_s T(k)^2 D(a)^2 with the BBKS transfer function
  (Bardeen, Bond, Kaiser & Szalay 1986, ApJ 304, 15, eq. G3) of shape
  q = k / gamma, gamma in h/Mpc (the paper's Gamma*h = 0.15 in 1/Mpc is
  gamma = 0.225 h/Mpc for h = 2/3), or a tabulated P(k) or T(k).
  Or ``spectrum="camb_planck18"``: camb's Lambda-CDM T(k) for Planck 2018
  parameters apart from Omega_m (Planck Collaboration 2020, A&A 641, A6), from a
  shipped table (:mod:`bullseye.sim.camb_table`); :func:`planck18` makes one.
  A is fixed so that the linear top-hat sigma(8 Mpc/h) at a = 1 is sigma8.
"""

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from . import camb_table

#: Transfer functions by name: the BBKS fit, or camb's Planck 2018 table.
SPECTRA = ("bbks", "camb_planck18")

#: Growth is tabulated for a in [A_MIN, A_MAX]; below A_MIN it is Einstein-de
#: Sitter (D proportional to a), which every model with omega_m > 0 approaches.
A_MIN = 1e-6
A_MAX = 4.0

# sigma(R) integrals run over x = kR in [1e-5, 1e4] on a log grid: the
# integrand is below 1e-7 of its peak at both ends for any spectrum with
# -3 < n_eff < 1, and the grid resolves W(x)'s oscillations up to x ~ 1e3.
_SIGMA_LNX = np.linspace(math.log(1e-5), math.log(1e4), 2**15 + 1)


def _as_float(name, value):
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise BullseyeError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise BullseyeError(f"{name} must be finite, got {value!r}")
    return out


def bbks_transfer(q):
    """BBKS cold-dark-matter transfer function (Bardeen et al. 1986, eq. G3).

    T(q) = ln(1 + 2.34 q) / (2.34 q)
           * [1 + 3.89 q + (16.1 q)^2 + (5.46 q)^3 + (6.71 q)^4]^(-1/4).

    Parameters
    ----------
    q : float or array
        Dimensionless wavenumber q = k / gamma (k and gamma both in h/Mpc).

    Returns
    -------
    float or array
        T(q), 1 at q = 0.
    """
    q = np.asarray(q, dtype=np.float64)
    x = 2.34 * q
    small = x < 1e-8
    log_term = np.where(small, 1.0, np.log1p(x) / np.where(small, 1.0, x))
    poly = 1 + 3.89 * q + (16.1 * q) ** 2 + (5.46 * q) ** 3 + (6.71 * q) ** 4
    out = log_term * poly**-0.25
    return out if out.ndim else float(out)


def tophat_window(x):
    """Fourier transform of a spherical top hat, W(x) = 3 (sin x - x cos x) / x^3.

    Uses the series 1 - x^2/10 + x^4/280 below x = 1e-2, where the closed form
    loses digits to cancellation.
    """
    x = np.asarray(x, dtype=np.float64)
    small = x < 1e-2
    xs = np.where(small, 1.0, x)
    closed = 3 * (np.sin(xs) - xs * np.cos(xs)) / xs**3
    series = 1 - x**2 / 10 + x**4 / 280
    out = np.where(small, series, closed)
    return out if out.ndim else float(out)


def _read_table(path, kind):
    """Two-column table (k in h/Mpc, P or T), returned as (ln k, ln value)."""
    try:
        table = np.loadtxt(path, comments="#", ndmin=2, dtype=np.float64)
    except OSError as exc:
        raise BullseyeError(f"cannot read power spectrum file {path}: {exc.strerror}") from None
    except ValueError as exc:
        raise BullseyeError(f"power spectrum file {path} is not numeric: {exc}") from None
    if table.shape[1] != 2:
        raise BullseyeError(
            f"power spectrum file {path} must have two columns (k in h/Mpc, {kind}), "
            f"found {table.shape[1]}"
        )
    if table.shape[0] < 2:
        raise BullseyeError(f"power spectrum file {path} needs at least two rows")
    k, value = table[:, 0], table[:, 1]
    if not np.all(np.isfinite(table)):
        raise BullseyeError(f"power spectrum file {path} has non-finite values")
    if np.any(k <= 0) or np.any(np.diff(k) <= 0):
        raise BullseyeError(
            f"power spectrum file {path}: k (h/Mpc) must be positive and strictly increasing"
        )
    if np.any(value <= 0):
        raise BullseyeError(f"power spectrum file {path}: {kind} values must be positive")
    return np.log(k), np.log(value)


def _loglog_interp(lnk_table, lnv_table, k):
    """Log-log linear interpolation, extended past the table's ends as power
    laws with the slopes of its end segments."""
    lnk = np.log(k)
    out = np.interp(lnk, lnk_table, lnv_table)
    lo_slope = (lnv_table[1] - lnv_table[0]) / (lnk_table[1] - lnk_table[0])
    hi_slope = (lnv_table[-1] - lnv_table[-2]) / (lnk_table[-1] - lnk_table[-2])
    below = lnk < lnk_table[0]
    above = lnk > lnk_table[-1]
    out = np.where(below, lnv_table[0] + lo_slope * (lnk - lnk_table[0]), out)
    out = np.where(above, lnv_table[-1] + hi_slope * (lnk - lnk_table[-1]), out)
    return np.exp(out)


@dataclass(frozen=True)
class Cosmology:
    """A Friedmann background with a linear matter power spectrum.

    Parameters
    ----------
    omega_m : float
        Matter density today in units of the critical density, > 0.
    omega_lambda : float
        Cosmological-constant density today; curvature is
        omega_k = 1 - omega_m - omega_lambda (omega_lambda = 0 and
        omega_m < 1 is the paper's open model).
    h : float
        H0 / (100 km/s/Mpc), > 0. Only enters conversions to physical units
        (e.g. Gamma*h in 1/Mpc); all bullseye lengths are in Mpc/h.
    sigma8 : float
        Linear-theory rms density contrast in top-hat spheres of 8 Mpc/h at
        a = 1, > 0.
    gamma : float
        BBKS shape parameter in h/Mpc, > 0: q = k / gamma with k in h/Mpc.
        The paper's "Gamma h = 0.15" is in 1/Mpc; in h/Mpc it is
        0.15 / h = 0.225 for h = 2/3.
    n_s : float
        Primordial spectral index (1 is Harrison-Zel'dovich).
    power_spectrum_file : str or path, optional
        Two-column text file (k in h/Mpc, then P(k) in (Mpc/h)^3 or T(k)),
        ``#`` comments allowed; log-log interpolated and extended as power
        laws beyond its ends. Replaces BBKS. Its amplitude is irrelevant:
        the spectrum is renormalised to ``sigma8``.
    power_spectrum_kind : {"power", "transfer"}
        What the file's second column is. For ``"power"`` the table is the
        whole spectral shape (``n_s`` and ``gamma`` are not used); for
        ``"transfer"``, P = A k^n_s T(k)^2.
    spectrum : {"bbks", "camb_planck18"}
        The transfer function when no file is given: BBKS of shape ``gamma``, or camb's
        for Planck 2018 parameters at this ``omega_m`` (interpolated from the shipped
        table, :mod:`bullseye.sim.camb_table`). ``camb_planck18`` needs the table's
        flat background and its h = 0.6766, n_s = 0.9665: :func:`planck18` sets them.
    """

    omega_m: float = 1.0
    omega_lambda: float = 0.0
    h: float = 2.0 / 3.0
    sigma8: float = 0.93
    gamma: float = 0.225
    n_s: float = 1.0
    power_spectrum_file: str | Path | None = None
    power_spectrum_kind: str = "power"
    spectrum: str = "bbks"
    # Derived tables (growth solution, spectrum amplitude), filled lazily.
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ("omega_m", "omega_lambda", "h", "sigma8", "gamma", "n_s"):
            object.__setattr__(self, name, _as_float(name, getattr(self, name)))
        for name, unit in (
            ("omega_m", ""),
            ("h", " (H0 / 100 km/s/Mpc)"),
            ("sigma8", ""),
            ("gamma", " (BBKS shape in h/Mpc, e.g. 0.225 for Gamma*h = 0.15 in 1/Mpc)"),
        ):
            if getattr(self, name) <= 0:
                raise BullseyeError(f"{name}{unit} must be positive, got {getattr(self, name)}")
        if self.power_spectrum_kind not in ("power", "transfer"):
            raise BullseyeError(
                f"power_spectrum_kind must be 'power' or 'transfer', "
                f"got {self.power_spectrum_kind!r}"
            )
        a = np.geomspace(A_MIN, A_MAX, 2001)
        if np.any(self._e2(a) <= 0):
            raise BullseyeError(
                f"omega_m = {self.omega_m}, omega_lambda = {self.omega_lambda}: "
                f"H^2 becomes non-positive for some a in (0, {A_MAX}] (a bouncing universe)"
            )
        if self.spectrum not in SPECTRA:
            raise BullseyeError(
                f"spectrum must be one of {', '.join(SPECTRA)}, got {self.spectrum!r}"
            )
        if self.spectrum == "camb_planck18":
            self._check_camb()
        if self.power_spectrum_file is not None:
            self._cache["table"] = _read_table(self.power_spectrum_file, self.power_spectrum_kind)

    def _check_camb(self):
        """The camb table holds for its own flat Planck 2018 background only."""
        if self.power_spectrum_file is not None:
            raise BullseyeError("spectrum camb_planck18 takes no power_spectrum_file")
        fixed = {"h": camb_table.PLANCK18_H, "n_s": camb_table.PLANCK18_N_S}
        for name, value in fixed.items():
            if abs(getattr(self, name) - value) > 1e-9:
                raise BullseyeError(
                    f"spectrum camb_planck18 is tabulated at {name} = {value}, got "
                    f"{getattr(self, name):g}: use bullseye.sim.cosmology.planck18(omega_m, sigma8)"
                )
        if abs(self.omega_k) > 1e-9:
            raise BullseyeError(
                f"spectrum camb_planck18 is flat: omega_lambda must be 1 - omega_m = "
                f"{1 - self.omega_m:g}, got {self.omega_lambda:g}"
            )
        lo, hi = camb_table.table_range()
        if not lo <= self.omega_m <= hi:
            raise BullseyeError(
                f"omega_m = {self.omega_m:g}: the camb_planck18 table covers [{lo:g}, {hi:g}]"
            )

    # ------------------------------------------------------------------ background

    @property
    def omega_k(self):
        """Curvature density today, 1 - omega_m - omega_lambda."""
        return 1.0 - self.omega_m - self.omega_lambda

    @property
    def is_einstein_de_sitter(self):
        return self.omega_m == 1.0 and self.omega_lambda == 0.0

    def _e2(self, a):
        return self.omega_m * a**-3 + self.omega_k * a**-2 + self.omega_lambda

    def efunc(self, a):
        """E(a) = H(a) / H0 (dimensionless)."""
        return np.sqrt(self._e2(_check_a(a)))

    def hubble(self, a):
        """H(a) in km/s per Mpc/h, i.e. 100 E(a)."""
        return 100.0 * self.efunc(a)

    def omega_m_of_a(self, a):
        """Matter density parameter at a, omega_m a^-3 / E(a)^2."""
        a = _check_a(a)
        return self.omega_m * a**-3 / self._e2(a)

    def _dlne_dlna(self, a):
        return (-3 * self.omega_m * a**-3 - 2 * self.omega_k * a**-2) / (2 * self._e2(a))

    # ---------------------------------------------------------------------- growth

    def _growth_solution(self):
        """Dense solution of the growth ODEs in u = ln a for g1 = D/a, g2 = D2/a^2.

        With D = a g1 and D2 = a^2 g2 the ODEs of the module docstring become
            g1'' = -(4 + L) g1' - (3 + L - 3/2 Om) g1,
            g2'' = -(6 + L) g2' - (8 + 2L - 3/2 Om) g2 - 3/2 Om g1^2,
        L = dlnE/dlna, Om = Omega_m(a); started at A_MIN on the
        Einstein-de Sitter growing modes g1 = 1, g2 = -3/7.
        """
        sol = self._cache.get("growth")
        if sol is None:
            from scipy.integrate import solve_ivp  # 0.5 s to import: only when D(a) is asked

            def rhs(u, y):
                a = math.exp(u)
                lg = self._dlne_dlna(a)
                om = self.omega_m * a**-3 / self._e2(a)
                g1, dg1, g2, dg2 = y
                return (
                    dg1,
                    -(4 + lg) * dg1 - (3 + lg - 1.5 * om) * g1,
                    dg2,
                    -(6 + lg) * dg2 - (8 + 2 * lg - 1.5 * om) * g2 - 1.5 * om * g1 * g1,
                )

            res = solve_ivp(
                rhs,
                (math.log(A_MIN), math.log(A_MAX)),
                [1.0, 0.0, -3.0 / 7.0, 0.0],
                method="DOP853",
                rtol=1e-12,
                atol=1e-14,
                dense_output=True,
            )
            if not res.success:  # pragma: no cover - smooth ODE, never seen
                raise RuntimeError(f"growth ODE failed: {res.message}")
            g1_today = res.sol(0.0)[0]
            sol = (res.sol, g1_today)
            self._cache["growth"] = sol
        return sol

    def _growth_state(self, a):
        a = _check_a(a)
        sol, g1_today = self._growth_solution()
        u = np.log(np.maximum(a, A_MIN))
        g1, dg1, g2, dg2 = sol(np.atleast_1d(u).ravel())
        shape = np.shape(a)
        return (
            a,
            g1.reshape(shape) / g1_today,
            dg1.reshape(shape) / g1_today,
            g2.reshape(shape) / g1_today**2,
            dg2.reshape(shape) / g1_today**2,
        )

    def growth(self, a):
        """Linear growth factor D(a), normalised to D(1) = 1 (exactly a in EdS)."""
        if self.is_einstein_de_sitter:
            return _scalar_or_array(_check_a(a) * 1.0)
        a, g1, _, _, _ = self._growth_state(a)
        return _scalar_or_array(a * g1)

    def growth_rate(self, a):
        """Linear growth rate f(a) = dlnD/dlna (exactly 1 in EdS)."""
        if self.is_einstein_de_sitter:
            return _scalar_or_array(np.ones_like(_check_a(a)))
        _, g1, dg1, _, _ = self._growth_state(a)
        return _scalar_or_array(1.0 + dg1 / g1)

    def growth2(self, a):
        """Second-order (2LPT) growth factor D2(a) <= 0, with D(1) = 1.

        Convention: D2 = -3/7 D^2 in Einstein-de Sitter (close to
        -3/7 Omega_m^(-2/63) D^2 open and -3/7 Omega_m^(-1/143) D^2 flat;
        Bouchet et al. 1995) and positions x = q + D psi1 + D2 psi2.
        """
        if self.is_einstein_de_sitter:
            return _scalar_or_array(-3.0 / 7.0 * _check_a(a) ** 2)
        a, _, _, g2, _ = self._growth_state(a)
        return _scalar_or_array(a**2 * g2)

    def growth_rate2(self, a):
        """Second-order growth rate f2(a) = dlnD2/dlna (exactly 2 in EdS)."""
        if self.is_einstein_de_sitter:
            return _scalar_or_array(2.0 * np.ones_like(_check_a(a)))
        _, _, _, g2, dg2 = self._growth_state(a)
        return _scalar_or_array(2.0 + dg2 / g2)

    # -------------------------------------------------------------------- spectrum

    def transfer(self, k):
        """Transfer function T(k), k in h/Mpc: BBKS with q = k / gamma, camb's
        Planck 2018 table at ``omega_m``, or the tabulated T(k) of a ``"transfer"`` file."""
        k = np.asarray(k, dtype=np.float64)
        if self.spectrum == "camb_planck18":
            out = camb_table.camb_transfer(self.omega_m, np.maximum(k, 1e-300))
            return out if out.ndim else float(out)
        if self.power_spectrum_file is None:
            return bbks_transfer(k / self.gamma)
        if self.power_spectrum_kind != "transfer":
            raise BullseyeError(
                f"transfer(k) is undefined: {self.power_spectrum_file} tabulates P(k), not T(k)"
            )
        out = _loglog_interp(*self._cache["table"], np.maximum(k, 1e-300))
        return out if out.ndim else float(out)

    def _shape(self, k):
        """Unnormalised P(k) at a = 1, k > 0 in h/Mpc."""
        if self.power_spectrum_file is not None and self.power_spectrum_kind == "power":
            return _loglog_interp(*self._cache["table"], k)
        return k**self.n_s * np.asarray(self.transfer(k)) ** 2

    def _amplitude(self):
        amp = self._cache.get("amplitude")
        if amp is None:
            amp = self.sigma8**2 / self._sigma2_shape(8.0, tophat_window)
            self._cache["amplitude"] = amp
        return amp

    def _sigma2_shape(self, radius, window):
        x = np.exp(_SIGMA_LNX)
        k = x / radius
        integrand = k**3 * self._shape(k) * window(x) ** 2
        return _simpson_uniform(integrand, _SIGMA_LNX[1] - _SIGMA_LNX[0]) / (2 * math.pi**2)

    def linear_power(self, k, a=1.0):
        """Linear matter power spectrum P(k, a) in (Mpc/h)^3, k in h/Mpc.

        P(k, a) = A k^n_s T(k)^2 D(a)^2 (or A P_table(k) D(a)^2), with A fixed
        by the top-hat sigma(8 Mpc/h, a = 1) = sigma8. P(0) = 0.
        """
        k = np.asarray(k, dtype=np.float64)
        if np.any(k < 0):
            raise BullseyeError("wavenumbers k (h/Mpc) must be non-negative")
        positive = k > 0
        kk = np.where(positive, k, 1.0)
        d = np.asarray(self.growth(a))
        out = np.where(positive, self._amplitude() * self._shape(kk), 0.0) * d**2
        return out if out.ndim else float(out)

    def sigma_r(self, radius, a=1.0, window="tophat"):
        """Linear rms density contrast in spheres of radius R (Mpc/h).

        sigma^2(R) = (1 / 2 pi^2) Int k^2 P(k, a) W(kR)^2 dk with the top hat
        W(x) = 3 (sin x - x cos x) / x^3 or the Gaussian W(x) = exp(-x^2 / 2)
        (smoothing kernel exp(-r^2 / 2R^2)).

        Parameters
        ----------
        radius : float or array
            R in Mpc/h, > 0.
        a : float
            Scale factor.
        window : {"tophat", "gaussian"}

        Returns
        -------
        float or array
            sigma(R) (dimensionless).
        """
        windows = {"tophat": tophat_window, "gaussian": lambda x: np.exp(-0.5 * x * x)}
        if window not in windows:
            raise BullseyeError(f"window must be 'tophat' or 'gaussian', got {window!r}")
        radius = np.asarray(radius, dtype=np.float64)
        if np.any(radius <= 0) or not np.all(np.isfinite(radius)):
            raise BullseyeError("smoothing radius R (Mpc/h) must be positive")
        d = float(self.growth(a))
        sig2 = np.array([self._sigma2_shape(r, windows[window]) for r in radius.ravel()]).reshape(
            radius.shape
        )
        out = np.sqrt(self._amplitude() * sig2) * d
        return out if out.ndim else float(out)

    def summary(self):
        """One line describing the model, with the shape in both unit systems."""
        spectrum = (
            f"camb Planck 2018 transfer (table), n_s = {self.n_s:g}"
            if self.spectrum == "camb_planck18"
            else f"BBKS gamma = {self.gamma:g} h/Mpc (Gamma*h = {self.gamma * self.h:g} 1/Mpc), "
            f"n_s = {self.n_s:g}"
            if self.power_spectrum_file is None
            else f"{self.power_spectrum_kind} table {self.power_spectrum_file}"
        )
        return (
            f"omega_m = {self.omega_m:g}, omega_lambda = {self.omega_lambda:g}, "
            f"h = {self.h:g}, sigma8 = {self.sigma8:g}, {spectrum}"
        )


def _check_a(a):
    a = np.asarray(a, dtype=np.float64)
    if np.any(~(a > 0)) or np.any(a > A_MAX):
        raise BullseyeError(f"scale factor a must be in (0, {A_MAX}], got {a}")
    return a


def _scalar_or_array(x):
    x = np.asarray(x, dtype=np.float64)
    return x if x.ndim else float(x)


#: The paper's high-density model: Einstein-de Sitter, BBKS Gamma*h = 0.15 1/Mpc.
PAPER_HIGH = Cosmology(omega_m=1.0)
#: The paper's low-density model: open, omega_m = 0.34, omega_lambda = 0.
PAPER_LOW = Cosmology(omega_m=0.34)


def planck18(omega_m, sigma8):
    """A flat Lambda-CDM :class:`Cosmology` with camb's Planck 2018 spectrum.

    Planck 2018 parameters (h = 0.6766, n_s = 0.9665, omega_b h^2 = 0.02242; Planck
    Collaboration 2020, A&A 641, A6) apart from ``omega_m`` and ``sigma8``, as the galaxy
    calibration's design uses (issue 26).

    Parameters
    ----------
    omega_m : float
        Matter density today (omega_lambda = 1 - omega_m), in the table's range.
    sigma8 : float
        Linear rms in top-hat spheres of 8 Mpc/h at a = 1.
    """
    return Cosmology(
        omega_m=omega_m,
        omega_lambda=1.0 - float(omega_m),
        h=camb_table.PLANCK18_H,
        sigma8=sigma8,
        n_s=camb_table.PLANCK18_N_S,
        spectrum="camb_planck18",
    )


def _simpson_uniform(values, step):
    """Composite Simpson rule of samples on a uniform grid of an odd number of points."""
    values = np.asarray(values, dtype=np.float64)
    if values.size % 2 != 1 or values.size < 3:
        raise ValueError("Simpson's rule needs an odd number (>= 3) of samples")
    return (
        step
        / 3.0
        * (values[0] + values[-1] + 4.0 * values[1:-1:2].sum() + 2.0 * values[2:-1:2].sum())
    )


#: Gauss-Legendre nodes and weights on t in [0, 1] for :func:`growth_rates_today`.
_HEATH_X, _HEATH_WX = np.polynomial.legendre.leggauss(96)
_HEATH_T, _HEATH_W = 0.5 * (_HEATH_X + 1.0), 0.5 * _HEATH_WX


def growth_rates_today(omega_m, omega_lambda):
    """Linear growth rate f = dlnD/dlna at a = 1 for many backgrounds at once.

    Heath's (1977, MNRAS 179, 351) growing mode of matter, curvature and Lambda,
    D(a) proportional to E(a) I(a) with I(a) = int_0^a da' / (a' E(a'))^3, so that at
    a = 1 (E = 1)

        f = dlnE/dlna + 1 / I(1),   dlnE/dlna = -(3 omega_m + 2 omega_k) / 2.

    With a = t^2, I(1) = int_0^1 2 t^4 (omega_m + omega_k t^2 + omega_lambda t^6)^(-3/2) dt,
    a smooth integrand (no bounce before today), by 96-point Gauss-Legendre quadrature:
    exact to rounding, what the estimator's posterior grid needs (49 Omega_m values)
    without an ODE solver. Agrees with the growth ODE of :meth:`Cosmology.growth_rate`
    to about 1e-11 (tests/sim/test_cosmology.py).

    Parameters
    ----------
    omega_m, omega_lambda : array_like
        Matter and Lambda densities today (broadcast together); omega_k = 1 - both.

    Returns
    -------
    numpy.ndarray
        f at a = 1 (dimensionless), the broadcast shape.
    """
    omega_m, omega_lambda = np.broadcast_arrays(
        np.asarray(omega_m, dtype=np.float64), np.asarray(omega_lambda, dtype=np.float64)
    )
    shape = omega_m.shape
    om, ol = omega_m.ravel()[:, None], omega_lambda.ravel()[:, None]
    if not np.all(om > 0):
        raise BullseyeError("omega_m must be positive")
    ok = 1.0 - om - ol
    t = _HEATH_T[None, :]
    cubic = om + ok * t**2 + ol * t**6  # (a E)^2 a with a = t^2
    if not np.all(cubic > 0):
        raise BullseyeError("the background bounces before a = 1 (E^2 <= 0): no growing mode")
    integral = np.sum(_HEATH_W * 2.0 * t**4 * cubic**-1.5, axis=1)
    dlne = -(3.0 * om[:, 0] + 2.0 * ok[:, 0]) / 2.0
    return (dlne + 1.0 / integral).reshape(shape)
