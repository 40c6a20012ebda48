"""Gaussian-process emulation of one summary component, with leave-box-out errors.

A Gaussian process about a linear mean (least squares in the inputs, so that the GP
models only the curvature and its variance is not spent on the trend; Rasmussen &
Williams 2006, sec. 2.7, with the mean's coefficients fixed at their estimate: 1 + D of
them against hundreds of rows) on inputs scaled to the unit cube. Between training rows
i and j the covariance is

    K_ij = amplitude * exp(-|(x_i - x_j) / length|^2 / 2)          the signal (ARD)
         + group_variance * [g_i == g_j]                           a box's random effect
         + (noise + shot_noise * q_i) * [i == j]                   the draw's own noise

with one length per input (automatic relevance determination; Rasmussen & Williams 2006,
eqs. 2.19-2.26 and 5.2), g_i the row's group (the design box: a box's tracer draws share
one density field, so their scatter about the smooth mean is correlated; a random effect,
e.g. Searle, Casella & McCulloch 1992, ch. 3) and q_i >= 0 a known weight of the row's
shot noise (1 / n_g over its mean: a sparser draw is noisier). Without groups (one row
per box) the group term cannot be told from the white noise and is left out; without
weights the noise is the same for every row.

The hyperparameters maximise the marginal likelihood (Rasmussen & Williams 2006, eqs. 2.30
and 5.9: its analytic gradient) times a log-normal prior on the lengths
(:data:`LENGTH_PRIOR_WIDTH`), by L-BFGS-B in their logarithms within fixed bounds,
from a fixed start and seeded random restarts. Prediction and the leave-box-out refits then
use the closed forms with the hyperparameters fixed, so a refit without one box costs one
Cholesky factorisation.

:meth:`GaussianProcess.predict` returns the variance of the *mean* (the latent function)
at inputs of a box the GP has not seen: the emulator's own error, which is what enters the
likelihood beside the data's noise. A white-noise-only kernel fitted to rows whose draws
share a box explains the box's shared offset as structure of the mean (short lengths,
noise near 0), so the box's noise turns up in the latent variance, which no data volume
shrinks (docs/estimate.md, "Covariance check"); the group term keeps it in the noise.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from .._errors import BullseyeError

#: Bounds of the hyperparameters (variances in units of the scale squared; lengths in
#: unit-cube units): (low, high).
BOUNDS = {
    "amplitude": (1e-3, 1e3),
    "length": (1e-2, 1e2),
    "group_variance": (1e-8, 1.0),
    "noise": (1e-8, 1.0),
    "shot_noise": (1e-8, 1.0),
}

#: Width of the one-sided (half) log-normal prior on each length below 1, the prior's
#: range: a length of 0.37 costs half a nat, 0.14 eight; longer lengths are free, so that
#: ARD can still switch an input off. Lengths far below the rows' spacing (400 uniform rows
#: in 9 dimensions have their nearest neighbour at a median 0.5, 200 in 3 at 0.1) make a
#: signal kernel that decorrelates between all rows: white noise in disguise, which the
#: marginal likelihood cannot tell from the noise, and which would return the noise as
#: emulator error at every new box (docs/estimate.md, "Covariance check"). The prior
#: decides where the likelihood is flat and yields where the data ask for short lengths
#: (a penalised, MAP fit; cf. the boundary-avoiding length priors of Gelman et al. 2013,
#: Bayesian Data Analysis, 3rd ed., sec. 21.1).
LENGTH_PRIOR_WIDTH = 0.5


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
    amplitude, noise : float
        Signal and white-noise variance, in units of scale^2.
    lengths : ndarray, (D,)
        Correlation lengths in unit-cube units.
    slope : ndarray, (D,)
        The linear mean's slope (the component's units per unit-cube length).
    group_variance : float
        Variance of the random effect a group's rows share (units scale^2; 0 without
        groups).
    shot_noise : float
        Coefficient of the rows' shot weights q in their noise (units scale^2; 0 without
        weights).
    groups : ndarray of int, (n,), optional
        Each row's group (the design box).
    shot : ndarray, (n,), optional
        Each row's shot weight q (dimensionless, e.g. 1 / n_g over its mean).
    """

    x: np.ndarray
    y: np.ndarray
    center: float
    scale: float
    amplitude: float
    noise: float
    lengths: np.ndarray
    slope: np.ndarray
    group_variance: float = 0.0
    shot_noise: float = 0.0
    groups: np.ndarray | None = None
    shot: np.ndarray | None = None
    _factor: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        k = self.covariance(self.x, self.x) + self.row_noise(self.groups, self.shot, len(self.x))
        factor = cho_factor(k, lower=True)
        weights = cho_solve(factor, (self.y - self.center - self.x @ self.slope) / self.scale)
        object.__setattr__(self, "_factor", (factor, weights))

    def covariance(self, a, b):
        """The signal kernel between (n, D) and (m, D) inputs (units scale^2)."""
        a, b = a / self.lengths, b / self.lengths
        square = np.sum(a**2, 1)[:, None] + np.sum(b**2, 1)[None, :] - 2.0 * a @ b.T
        return self.amplitude * np.exp(-0.5 * np.maximum(square, 0.0))

    def row_noise(self, groups, shot, n):
        """(n, n) noise of n rows: the group effect and the draws' own noise (scale^2)."""
        out = self.noise * np.eye(n)
        if shot is not None:
            out += self.shot_noise * np.diag(np.asarray(shot, dtype=np.float64))
        if groups is not None:
            g = np.asarray(groups)
            out += self.group_variance * (g[:, None] == g[None, :])
        return out

    def predict(self, x):
        """Mean and latent variance of the component at (m, D) unit-cube inputs of boxes
        the GP has not seen (the component's units and their square)."""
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
        keep = ~np.asarray(mask)
        return GaussianProcess(
            self.x[keep],
            self.y[keep],
            self.center,
            self.scale,
            self.amplitude,
            self.noise,
            self.lengths,
            self.slope,
            self.group_variance,
            self.shot_noise,
            None if self.groups is None else self.groups[keep],
            None if self.shot is None else self.shot[keep],
        )


@dataclass(frozen=True)
class _Problem:
    """The marginal likelihood of scaled targets under the kernel, in log hyperparameters
    (amplitude, D lengths, then those of ``extra``: any of group_variance, noise,
    shot_noise)."""

    squares: np.ndarray  # (D, n, n) squared input differences
    y: np.ndarray
    same_group: np.ndarray | None
    shot: np.ndarray | None
    extra: tuple

    def unpack(self, theta):
        d = len(self.squares)
        values = dict(zip(self.extra, np.exp(theta[1 + d :]), strict=True))
        return np.exp(theta[0]), np.exp(theta[1 : 1 + d]), values

    def negative_log_likelihood(self, theta):
        """-log p(y | theta) - log prior(lengths), and its gradient in theta (Rasmussen &
        Williams eq. 5.9; the prior: :data:`LENGTH_PRIOR_WIDTH`)."""
        amplitude, lengths, extra = self.unpack(theta)
        n = len(self.y)
        exponent = np.tensordot(1.0 / lengths**2, self.squares, axes=1)
        signal = amplitude * np.exp(-0.5 * exponent)
        k = signal + extra["noise"] * np.eye(n)
        if "shot_noise" in extra:
            k += extra["shot_noise"] * np.diag(self.shot)
        if "group_variance" in extra:
            k += extra["group_variance"] * self.same_group
        try:
            factor = cho_factor(k, lower=True)
        except np.linalg.LinAlgError:
            return np.inf, np.zeros_like(theta)
        alpha = cho_solve(factor, self.y)
        value = (
            0.5 * self.y @ alpha
            + np.sum(np.log(np.diag(factor[0])))
            + 0.5 * n * np.log(2.0 * np.pi)
        )
        short = np.minimum(theta[1 : 1 + len(lengths)], 0.0)  # log lengths below 1
        value += 0.5 * np.sum((short / LENGTH_PRIOR_WIDTH) ** 2)
        w = np.outer(alpha, alpha) - cho_solve(factor, np.eye(n))
        weighted = w * signal
        grad = [-0.5 * np.sum(weighted)]
        # d signal / d log length_d = signal * square_d / length_d^2
        grad += list(
            -0.5 * (self.squares.reshape(len(lengths), -1) @ weighted.ravel()) / lengths**2
            + short / LENGTH_PRIOR_WIDTH**2
        )
        for name in self.extra:
            if name == "noise":
                part = np.trace(w)
            elif name == "shot_noise":
                part = np.sum(np.diag(w) * self.shot)
            else:
                part = np.sum(w * self.same_group)
            grad.append(-0.5 * extra[name] * part)
        return value, np.asarray(grad)


def _bounds(problem):
    d = len(problem.squares)
    names = ["amplitude"] + ["length"] * d + list(problem.extra)
    return np.log([BOUNDS[n] for n in names])


def _starts(problem, seed, restarts):
    d = len(problem.squares)
    first = np.log([1.0] + [0.5] * d + [0.05] * len(problem.extra))
    bounds = _bounds(problem)
    rng = np.random.default_rng(seed)
    draws = rng.uniform(bounds[:, 0], bounds[:, 1], size=(restarts, len(first)))
    return [first, *draws]


def _validated(x, y, groups, shot):
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if x.ndim != 2 or len(x) != len(y) or len(x) < 3:
        raise BullseyeError("emulator: needs (n, D) inputs and n >= 3 targets")
    if groups is not None and len(groups) != len(y):
        raise BullseyeError("emulator: needs one group per row")
    if shot is not None:
        shot = np.asarray(shot, dtype=np.float64)
        if shot.shape != y.shape or not np.all(np.isfinite(shot)) or np.any(shot < 0):
            raise BullseyeError("emulator: needs one finite, non-negative shot weight per row")
    return x, y, groups, shot


def fit_gaussian_process(x, y, seed, restarts=0, groups=None, shot=None):
    """Fit a GP with an ARD squared-exponential kernel, a group effect and row noise.

    Parameters
    ----------
    x : array, (n, D)
        Inputs in the unit cube.
    y : array, (n,)
        Targets.
    seed : int
        Seeds the optimiser's restarts.
    restarts : int
        Extra optimiser starts from random hyperparameters within :data:`BOUNDS`.
    groups : array of int, (n,), optional
        Each row's group (the design box). The group effect is fitted where some group
        holds more than one row.
    shot : array, (n,), optional
        Each row's shot weight q (dimensionless, >= 0). Its coefficient is fitted where q
        varies by more than 0.1%.

    Returns
    -------
    GaussianProcess
    """
    x, y, groups, shot = _validated(x, y, groups, shot)
    design = np.column_stack([np.ones(len(x)), x])
    coefficients, *_ = np.linalg.lstsq(design, y, rcond=None)
    center, slope = float(coefficients[0]), coefficients[1:]
    scale = float(np.std(y - design @ coefficients, ddof=1)) or 1.0
    grouped = groups is not None and len(np.unique(groups)) < len(groups)
    varies = shot is not None and np.ptp(shot) > 1e-3 * np.mean(shot)
    extra = (
        (("group_variance",) if grouped else ()) + ("noise",) + (("shot_noise",) if varies else ())
    )
    g = np.asarray(groups) if grouped else None
    problem = _Problem(
        squares=(x[None, :, :] - x[:, None, :]).transpose(2, 0, 1) ** 2,
        y=(y - center - x @ slope) / scale,
        same_group=(g[:, None] == g[None, :]).astype(np.float64) if grouped else None,
        shot=shot if varies else None,
        extra=extra,
    )
    bounds = _bounds(problem)
    best = None
    # one thread: the matrices are small, and threads on a shared machine cost 50x here;
    # a length at its upper bound marks an input the component ignores, which ARD expects
    with threadpool_limits(1):
        for start in _starts(problem, seed, restarts):
            result = minimize(
                problem.negative_log_likelihood, start, jac=True, method="L-BFGS-B", bounds=bounds
            )
            if best is None or result.fun < best.fun:
                best = result
    amplitude, lengths, values = problem.unpack(best.x)
    return GaussianProcess(
        x,
        y,
        center,
        scale,
        float(amplitude),
        float(values["noise"]),
        lengths,
        slope,
        float(values.get("group_variance", 0.0)),
        float(values.get("shot_noise", 0.0)),
        g,
        shot if varies else None,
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
