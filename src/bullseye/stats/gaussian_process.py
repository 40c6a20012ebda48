"""Gaussian-process emulation of one summary component, with leave-box-out errors.

A Gaussian process about a linear mean (least squares in the inputs, so that the GP
models only the curvature and its variance is not spent on the trend; Rasmussen &
Williams 2006, sec. 2.7, with the mean's coefficients fixed at their estimate: 1 + D of
them against hundreds of rows) on inputs scaled to the unit cube, kernel
``amplitude * exp(-|dx / length|^2 / 2) + noise`` with one length per input (automatic
relevance determination; Rasmussen & Williams 2006, eqs. 2.19-2.26 and 5.2). The
hyperparameters are fitted by scikit-learn's marginal-likelihood optimiser (seeded
restarts); prediction and the leave-box-out refits then use the closed forms here with
those hyperparameters fixed, so a refit without one box costs one Cholesky factorisation.

The fitted ``noise`` is the rows' scatter about the smooth mean (box effect and draw
noise); :meth:`GaussianProcess.predict` returns the variance of the *mean* (the latent
function), i.e. the emulator's own error, which is what enters the likelihood beside
the data's noise.
"""

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from threadpoolctl import threadpool_limits

from .._errors import BullseyeError


@dataclass(frozen=True)
class GaussianProcess:
    """A fitted GP: training inputs (unit cube), targets and hyperparameters.

    Attributes
    ----------
    x : ndarray, (n, D)
        Training inputs, scaled to [0, 1] by the prior's bounds.
    y : ndarray, (n,)
        Targets (the component's units).
    center, scale : float
        Offset and scale of the targets: the GP models (y - center - x @ slope) / scale.
    slope : ndarray, (D,)
        The linear mean's slope (the component's units per unit-cube length).
    amplitude, noise : float
        Signal and white-noise variance, in units of scale^2.
    lengths : ndarray, (D,)
        Correlation lengths in unit-cube units.
    """

    x: np.ndarray
    y: np.ndarray
    center: float
    scale: float
    amplitude: float
    noise: float
    lengths: np.ndarray
    slope: np.ndarray
    _factor: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        k = self.covariance(self.x, self.x) + self.noise * np.eye(len(self.x))
        factor = cho_factor(k, lower=True)
        weights = cho_solve(factor, (self.y - self.center - self.x @ self.slope) / self.scale)
        object.__setattr__(self, "_factor", (factor, weights))

    def covariance(self, a, b):
        """The signal kernel between (n, D) and (m, D) inputs (units scale^2)."""
        a, b = a / self.lengths, b / self.lengths
        square = np.sum(a**2, 1)[:, None] + np.sum(b**2, 1)[None, :] - 2.0 * a @ b.T
        return self.amplitude * np.exp(-0.5 * np.maximum(square, 0.0))

    def predict(self, x):
        """Mean and latent variance of the component at (m, D) unit-cube inputs."""
        (lower, _), weights = self._factor
        cross = self._cross_covariance(np.asarray(x, dtype=np.float64))
        mean = self.center + x @ self.slope + self.scale * (cross @ weights)
        # the cross covariance is not needed after this: solved in place, unchecked (the
        # factor is finite by construction, the inputs by the caller's cube)
        v = solve_triangular(lower, cross.T, lower=True, overwrite_b=True, check_finite=False)
        v *= v
        latent = np.maximum(self.amplitude - np.sum(v, axis=0), 0.0)
        return mean, self.scale**2 * latent

    def _cross_covariance(self, x):
        """:meth:`covariance` between (m, D) inputs and the training inputs, as one product
        and in place: -|a - b|^2 / 2 = a.b - |a|^2 / 2 - |b|^2 / 2 from an (m, D + 2) by
        (D + 2, n) matrix product (the estimate's sampler calls it for thousands of points
        per stage; this is 2-3x :meth:`covariance`'s speed, equal to rounding)."""
        a, b = x / self.lengths, self.x / self.lengths
        left = np.column_stack([a, -0.5 * np.sum(a**2, axis=1), np.ones(len(a))])
        right = np.column_stack([b, np.ones(len(b)), -0.5 * np.sum(b**2, axis=1)])
        exponent = left @ right.T
        # held above -700: exp(-700) = 1e-304 is as good as the 0 or subnormal it stands
        # for beside terms of order 1, and numpy's exp takes its slow path below about
        # -708 (4x the time: a fitted length at its 0.01 bound puts most entries there)
        np.clip(exponent, -700.0, 0.0, out=exponent)
        np.exp(exponent, out=exponent)
        exponent *= self.amplitude
        return exponent

    def without(self, mask):
        """The same hyperparameters refitted on the rows where ``mask`` is false."""
        return GaussianProcess(
            self.x[~mask],
            self.y[~mask],
            self.center,
            self.scale,
            self.amplitude,
            self.noise,
            self.lengths,
            self.slope,
        )


def fit_gaussian_process(x, y, seed, restarts=0):
    """Fit a GP with an ARD squared-exponential kernel plus white noise.

    Parameters
    ----------
    x : array, (n, D)
        Inputs in the unit cube.
    y : array, (n,)
        Targets.
    seed : int
        Seeds the optimiser's restarts.
    restarts : int
        Extra optimiser starts from random hyperparameters.

    Returns
    -------
    GaussianProcess
    """
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or len(x) != len(y) or len(x) < 3:
        raise BullseyeError("emulator: needs (n, D) inputs and n >= 3 targets")
    design = np.column_stack([np.ones(len(x)), x])
    coefficients, *_ = np.linalg.lstsq(design, y, rcond=None)
    center, slope = float(coefficients[0]), coefficients[1:]
    scale = float(np.std(y - design @ coefficients, ddof=1)) or 1.0
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(
        np.full(x.shape[1], 0.5), (1e-2, 1e2)
    ) + WhiteKernel(1e-2, (1e-8, 1.0))
    model = GaussianProcessRegressor(kernel, n_restarts_optimizer=restarts, random_state=seed)
    # one thread: the matrices are small, and threads on a shared machine cost 50x here;
    # a length at its upper bound marks an input the component ignores, which ARD expects
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(x, (y - center - x @ slope) / scale)
    fitted = model.kernel_
    return GaussianProcess(
        x,
        y,
        center,
        scale,
        float(fitted.k1.k1.constant_value),
        float(fitted.k2.noise_level),
        np.atleast_1d(np.asarray(fitted.k1.k2.length_scale, dtype=np.float64)),
        slope,
    )


def leave_groups_out(process, groups):
    """Predictions of each row from the GP refitted without the row's whole group.

    Parameters
    ----------
    process : GaussianProcess
    groups : array of int, (n,)
        Group of each training row (the box: draws of a box share its field, so a box
        left out must take all its draws with it).

    Returns
    -------
    mean, latent_variance : ndarray, (n,)
    """
    groups = np.asarray(groups)
    mean, variance = np.empty(len(groups)), np.empty(len(groups))
    for group in np.unique(groups):
        mask = groups == group
        mean[mask], variance[mask] = process.without(mask).predict(process.x[mask])
    return mean, variance
