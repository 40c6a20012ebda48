"""The shipped Lambda-CDM transfer function: a camb table over Omega_m, interpolated.

``data/transfer_camb_planck18.h5`` (made by ``tools/make_camb_transfer.py``) holds camb's
linear total-matter transfer function T(k) for Planck 2018 parameters (h = 0.6766,
omega_b h^2 = 0.02242, n_s = 0.9665, one 0.06 eV neutrino, flat) on a grid of 24 Omega_m
in [0.12, 1.05] and 200 k in [1e-4, 20] h/Mpc. ln T is interpolated by a bicubic spline in
(ln Omega_m, ln k); its largest relative error at the grid's Omega_m midpoints, against
camb itself, is stored with the table (``max_interpolation_error``). Beyond k = 20 h/Mpc T
continues as the end segment's power law (T ~ k^-2 ln k there; the 128^3 boxes' particle
Nyquist is 2.4 h/Mpc). camb is needed only to remake the table, never at run time.
"""

import functools
from importlib import resources

import h5py
import numpy as np

from .._errors import BullseyeError

TABLE = "transfer_camb_planck18.h5"
#: The Planck 2018 h and n_s the table was made with (the spectrum's fixed parameters).
PLANCK18_H = 0.6766
PLANCK18_N_S = 0.9665


def interpolate_transfer(ln_omega_m, ln_k, ln_transfer, omega_m, k, spline=None):
    """T(k) at ``omega_m`` from a table of ln T on (ln Omega_m, ln k) nodes.

    Parameters
    ----------
    ln_omega_m, ln_k : ndarray
        Increasing nodes (ln of dimensionless Omega_m, ln of k in h/Mpc).
    ln_transfer : ndarray, (len(ln_omega_m), len(ln_k))
        ln T at the nodes.
    omega_m : float or array
        Matter density(ies) today, inside the table's range.
    k : array
        Wavenumbers in h/Mpc (> 0), any shape; below the table, T of its first node (1 to
        1e-5 there); past its largest k, a power law.
    spline : RectBivariateSpline, optional
        The bicubic spline of these nodes, when already made.

    Returns
    -------
    ndarray, (n_omega_m, *k.shape) (or k.shape for a scalar ``omega_m``)
        T(k), dimensionless.
    """
    if spline is None:
        spline = _bicubic(ln_omega_m, ln_k, ln_transfer)
    scalar = np.ndim(omega_m) == 0
    x = np.log(np.atleast_1d(np.asarray(omega_m, dtype=np.float64)))
    k = np.asarray(k, dtype=np.float64)
    lnk = np.log(k).ravel()
    inside = np.clip(lnk, ln_k[0], ln_k[-1])
    out = np.empty((x.size, lnk.size))
    for i, xi in enumerate(x):
        out[i] = spline.ev(np.full_like(inside, xi), inside)
        # Power-law continuation past the top end, with the slope of the last segment.
        top = spline.ev(np.full(2, xi), ln_k[-2:])
        slope = (top[1] - top[0]) / (ln_k[-1] - ln_k[-2])
        out[i] += slope * np.maximum(lnk - ln_k[-1], 0.0)
    out = np.exp(out).reshape((x.size, *k.shape))
    return out[0] if scalar else out


@functools.cache
def _table():
    with resources.as_file(resources.files("bullseye") / "data" / TABLE) as path:
        with h5py.File(path, "r") as f:
            nodes = f["omega_m"][()]
            k = f["k"][()]
            transfer = f["transfer"][()]
            error = float(f.attrs["max_interpolation_error"])
    ln_nodes, ln_k, ln_transfer = np.log(nodes), np.log(k), np.log(transfer)
    return ln_nodes, ln_k, ln_transfer, error, _bicubic(ln_nodes, ln_k, ln_transfer)


def _bicubic(ln_omega_m, ln_k, ln_transfer):
    """The interpolating bicubic spline of ln T on its nodes. scipy.interpolate is imported
    here, not with the module: 0.6 s that only a camb spectrum needs."""
    from scipy.interpolate import RectBivariateSpline

    return RectBivariateSpline(ln_omega_m, ln_k, ln_transfer, kx=3, ky=3, s=0)


def table_range():
    """(lowest, highest) Omega_m of the table."""
    ln_omega_m = _table()[0]
    return float(np.exp(ln_omega_m[0])), float(np.exp(ln_omega_m[-1]))


def max_interpolation_error():
    """The table's stated largest relative error of T against camb (dimensionless)."""
    return _table()[3]


def camb_transfer(omega_m, k):
    """camb's Planck 2018 transfer function T(k) at ``omega_m``, from the shipped table.

    Parameters
    ----------
    omega_m : float
        Matter density today (flat), within :func:`table_range`.
    k : array
        Wavenumbers in h/Mpc.

    Returns
    -------
    ndarray
        T(k), dimensionless, 1 as k -> 0.
    """
    lo, hi = table_range()
    if not lo <= omega_m <= hi:
        raise BullseyeError(
            f"omega_m = {omega_m:g}: the camb_planck18 table covers [{lo:g}, {hi:g}]"
        )
    ln_omega_m, ln_k, ln_transfer, _, spline = _table()
    return interpolate_transfer(ln_omega_m, ln_k, ln_transfer, float(omega_m), k, spline)
