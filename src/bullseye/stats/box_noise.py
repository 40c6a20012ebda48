"""The noise of summaries measured on tracer draws that share a box (issue 26).

Each row of a design is one tracer draw of one box; its residual from an emulator that
never saw the box (leave-box-out) is

    r = e + u_box + d,   Cov(d) = A + B / n_g,

with e the emulator's error (its variance V known from the GP), u_box a random effect
shared by the box's draws (the density field), covariance C_box, and d the draw's own
noise, a floor A plus shot noise B / n_g (n_g in tracers per (Mpc/h)^3). A random-effects
decomposition (e.g. Searle, Casella & McCulloch 1992, ch. 3) by moments:

- within a box of m draws, d_i - mean(d) is free of u_box; for residuals about the box
  mean, E[(r_i - rbar)(r_i - rbar)^T] = A (1 - 1/m) + B ((1 - 2/m) s_i + sbar / m) plus
  the same weights on the emulator's variances, s = 1 / n_g: after subtracting the
  emulator's part, a linear regression of the outer products on two regressors;
- the box means rbar have E[rbar rbar^T] = C_box + sum_i (V_i + A + B s_i) / m^2.

With one draw per box (a family drawn once per box: Lagrangian tags at one n_g, every
tag, the particles) the box effect cannot be told from the draw noise, and need not be for
data of one draw: :func:`fit_total_noise` fits their sum, C_box + A, as the floor, with
B / n_g beside it where n_g varies.

The emulator's errors of a box's draws are taken as independent: the draws sit at one
cosmology but far apart in the tracer parameters (the design's GP lengths in them are a
fraction of the prior); taken as shared, they would be charged to the draw noise, whose
estimate then grew threefold on the synthetic design.

Each estimate is projected onto the positive semi-definite matrices. They are sample
covariances of n_boxes boxes: :func:`hartlap_factor` gives the correction of their
inverse (Hartlap, Simon & Schneider 2007, eq. 17).
"""

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .._errors import BullseyeError


@dataclass(frozen=True)
class BoxNoise:
    """Box-effect and draw-noise covariances of compressed summaries, (k, k) each.

    Attributes
    ----------
    box : ndarray
        C_box (units of the components squared).
    floor, shot : ndarray
        A and B of the draw noise A + B / n_g (B in (tracers per (Mpc/h)^3) times units^2).
    n_boxes : int
        Boxes the estimates come from.
    """

    box: np.ndarray
    floor: np.ndarray
    shot: np.ndarray
    n_boxes: int

    def draw(self, number_density):
        """Draw-noise covariance at ``number_density`` (array, tracers per (Mpc/h)^3)."""
        s = 1.0 / np.asarray(number_density, dtype=np.float64)[..., None, None]
        return self.floor + self.shot * s

    def to_arrays(self):
        """The arrays that define it (for a file)."""
        return {"box": self.box, "floor": self.floor, "shot": self.shot, "n_boxes": self.n_boxes}


def nearest_psd(matrix):
    """The symmetric positive semi-definite matrix nearest ``matrix`` (Frobenius norm)."""
    sym = 0.5 * (matrix + matrix.T)
    values, vectors = np.linalg.eigh(sym)
    return (vectors * np.maximum(values, 0.0)) @ vectors.T


def hartlap_factor(n_samples, dimension):
    """(n - d - 2) / (n - 1): the factor that debiases the inverse of a sample covariance."""
    if n_samples - dimension - 2 <= 0:
        raise BullseyeError(
            f"covariance: {n_samples} boxes cannot support {dimension} components (Hartlap)"
        )
    return (n_samples - dimension - 2) / (n_samples - 1)


def fit_box_noise(residuals, boxes, number_density, emulator_variance):
    """Estimate C_box, A and B from leave-box-out residuals (see the module docstring).

    Parameters
    ----------
    residuals : array, (n, k)
        Leave-box-out residuals of the compressed summaries.
    boxes : array of int, (n,)
    number_density : array, (n,)
        Tracers per (Mpc/h)^3 of each row.
    emulator_variance : array, (n, k)
        The leave-box-out GP's latent variance at each row.

    Returns
    -------
    BoxNoise
    """
    r, boxes = np.asarray(residuals, dtype=np.float64), np.asarray(boxes)
    s = 1.0 / np.asarray(number_density, dtype=np.float64)
    ids, index, counts = np.unique(boxes, return_inverse=True, return_counts=True)
    if np.any(counts < 2) or len(ids) < 3:
        raise BullseyeError("covariance: needs at least 3 boxes of at least 2 draws each")
    m = counts[index].astype(np.float64)
    means = np.array([r[index == j].mean(axis=0) for j in range(len(ids))])
    s_mean = np.array([s[index == j].mean() for j in range(len(ids))])
    v = np.asarray(emulator_variance, dtype=np.float64)
    v_mean = np.array([v[index == j].mean(axis=0) for j in range(len(ids))])
    within = r - means[index]
    emulator_part = (1.0 - 2.0 / m)[:, None] * v + v_mean[index] / m[:, None]
    outer = within[:, :, None] * within[:, None, :]
    outer -= emulator_part[:, :, None] * np.eye(r.shape[1])
    regressors = np.column_stack([1.0 - 1.0 / m, (1.0 - 2.0 / m) * s + s_mean[index] / m])
    coefficients, *_ = np.linalg.lstsq(regressors, outer.reshape(len(r), -1), rcond=None)
    k = r.shape[1]
    floor = nearest_psd(coefficients[0].reshape(k, k))
    shot = nearest_psd(coefficients[1].reshape(k, k))
    expected = np.zeros((k, k))
    for j in range(len(ids)):
        rows = index == j
        expected += np.diag(v[rows].sum(axis=0)) / rows.sum() ** 2
        expected += (floor * rows.sum() + shot * s[rows].sum()) / rows.sum() ** 2
    between = means.T @ means / len(ids) - expected / len(ids)
    return BoxNoise(nearest_psd(between), floor, shot, len(ids))


def fit_total_noise(residuals, boxes, number_density, emulator_variance):
    """C_box + A (as ``floor``, ``box`` zero) and B from rows of one draw per box.

    E[r r^T] = V + (C_box + A) + B / n_g for one draw of each box: a linear regression of
    the outer products, less the emulator's variance, on 1 and 1 / n_g (on 1 alone where
    n_g is the same for every row, to 0.1%). Parameters as :func:`fit_box_noise`.
    """
    r = np.asarray(residuals, dtype=np.float64)
    s = 1.0 / np.asarray(number_density, dtype=np.float64)
    if len(np.unique(boxes)) != len(r):
        raise BullseyeError("covariance: fit_total_noise takes one draw per box")
    if len(r) < 3:
        raise BullseyeError("covariance: needs at least 3 boxes")
    k = r.shape[1]
    outer = r[:, :, None] * r[:, None, :]
    outer -= np.asarray(emulator_variance, dtype=np.float64)[:, :, None] * np.eye(k)
    varies = np.ptp(s) > 1e-3 * np.mean(s)
    regressors = np.column_stack([np.ones(len(r)), s]) if varies else np.ones((len(r), 1))
    coefficients, *_ = np.linalg.lstsq(regressors, outer.reshape(len(r), -1), rcond=None)
    floor = nearest_psd(coefficients[0].reshape(k, k))
    shot = nearest_psd(coefficients[1].reshape(k, k)) if varies else np.zeros((k, k))
    return BoxNoise(np.zeros((k, k)), floor, shot, len(r))


@dataclass(frozen=True)
class VaryingNoise:
    """The noise covariance of one draw of one box, varying over the parameters.

    Sigma(z) = D(z)^(1/2) R D(z)^(1/2), with log D_jj(z) = coefficients[j] . (1, z) for
    the emulator's inputs z (unit-cube parameters, and the unit-scaled log10 n_g where the
    density is an input) and R a fixed correlation matrix: a log-linear variance model
    (a heteroscedastic regression, e.g. Harvey 1976, Econometrica 44, 461), so that the
    noise may differ across the prior, as the 30-seed points show it does.

    Attributes
    ----------
    coefficients : ndarray, (k, 1 + p)
        Per component, the intercept and slopes of log variance (log of the components'
        units squared) in the p inputs.
    correlation : ndarray, (k, k)
        R, dimensionless.
    n_boxes : int
        Boxes the estimates come from.
    """

    coefficients: np.ndarray
    correlation: np.ndarray
    n_boxes: int

    def variances(self, inputs):
        """(..., k) variances at (..., p) inputs (the components' units squared)."""
        z = np.asarray(inputs, dtype=np.float64)
        return np.exp(self.coefficients[:, 0] + z @ self.coefficients[:, 1:].T)

    def covariance(self, inputs):
        """(..., k, k) covariance at (..., p) inputs."""
        sd = np.sqrt(self.variances(inputs))
        return sd[..., :, None] * self.correlation * sd[..., None, :]

    def to_arrays(self):
        """The arrays that define it (for a file)."""
        return {
            "coefficients": self.coefficients,
            "correlation": self.correlation,
            "n_boxes": self.n_boxes,
        }


#: The largest |slope| of a log variance per unit-cube input (:func:`fit_varying_noise`).
SLOPE_BOUND = 5.0
#: Rows per coefficient below which :func:`fit_varying_noise` fits a constant variance.
ROWS_PER_COEFFICIENT = 10


def _log_variance_fit(r2, v, z):
    """Coefficients b of log s = b . z maximising the Gaussian likelihood of residuals
    with squares ``r2`` and known extra variances ``v``: sum of log t + r2 / t, t = v + s."""

    def objective(b):
        s = np.exp(z @ b)
        t = v + s
        value = 0.5 * np.sum(np.log(t) + r2 / t)
        grad = 0.5 * ((1.0 / t - r2 / t**2) * s) @ z
        return value, grad

    scale = max(np.mean(r2), 1e-300)
    start = np.zeros(z.shape[1])
    start[0] = np.log(max(np.mean(r2 - v), 0.1 * scale))
    # bounds: the intercept within 1e-4..1e2 of the mean square, the slopes within
    # +-SLOPE_BOUND per unit of an input (a factor e^5 ~ 150 across the prior), so that a
    # component whose residuals the emulator's variance explains cannot run to s = 0
    bounds = [(np.log(1e-4 * scale), np.log(1e2 * scale))]
    bounds += [(-SLOPE_BOUND, SLOPE_BOUND)] * (z.shape[1] - 1)
    return minimize(objective, start, jac=True, method="L-BFGS-B", bounds=bounds).x


def fit_varying_noise(residuals, inputs, emulator_variance, boxes):
    """Fit :class:`VaryingNoise` to leave-box-out residuals.

    Each residual r = e + n, the emulator's error e (variance V, known) and the noise n of
    one draw of one box (box effect and draw noise together: what one data set carries).
    Per component, the log-linear variance by maximum likelihood (rows taken as
    independent: a box's draws share its effect, which leaves the estimate unbiased and
    only its noise larger); R from the products of residuals over the noise's standard
    deviations, off the diagonal (the emulator's errors are independent across
    components), refined by maximum likelihood (:func:`_correlation_fit`).

    Parameters
    ----------
    residuals : array, (n, k)
    inputs : array, (n, p)
        The rows' emulator inputs.
    emulator_variance : array, (n, k)
    boxes : array of int, (n,)

    Returns
    -------
    VaryingNoise
    """
    r = np.asarray(residuals, dtype=np.float64)
    v = np.asarray(emulator_variance, dtype=np.float64)
    x = np.asarray(inputs, dtype=np.float64)
    if len(r) < 3:
        raise BullseyeError(f"covariance: {len(r)} rows cannot fit a noise model")
    # slopes only with ROWS_PER_COEFFICIENT rows for each coefficient; else a constant
    varies = len(r) >= ROWS_PER_COEFFICIENT * (1 + x.shape[1])
    z = np.column_stack([np.ones(len(r)), x]) if varies else np.ones((len(r), 1))
    fitted = np.array([_log_variance_fit(r[:, j] ** 2, v[:, j], z) for j in range(r.shape[1])])
    coefficients = np.zeros((r.shape[1], 1 + x.shape[1]))
    coefficients[:, : fitted.shape[1]] = fitted
    s = np.exp(z @ fitted.T)
    correlation = _correlation_fit(r, s, v)
    return VaryingNoise(coefficients, correlation, len(np.unique(boxes)))


def _correlation(params, k):
    """R = L L^T from the lower triangle ``params`` of L with its rows scaled to unit norm:
    a correlation matrix, positive definite for any L of full rank."""
    lower = np.zeros((k, k))
    lower[np.tril_indices(k)] = params
    lower /= np.linalg.norm(lower, axis=1, keepdims=True)
    return lower @ lower.T


def _correlation_fit(r, s, v):
    """The noise's correlation R by maximum likelihood of residuals r ~ N(0, S^1/2 R S^1/2 +
    diag v), S = diag s the fitted noise variances and v the emulator's (both (n, k)).

    The start is the moment estimate mean(r_a r_b / sqrt(s_a s_b)) off the diagonal, its
    eigenvalues floored at 0.05 (a strongly correlated noise makes the raw estimate
    indefinite, and a clipped one singular).
    """
    n, k = r.shape
    if k == 1:
        return np.ones((1, 1))
    sd = np.sqrt(s)
    u = r / sd
    c = u.T @ u / n
    np.fill_diagonal(c, 1.0)
    values, vectors = np.linalg.eigh((c + c.T) / 2)
    c = (vectors * np.maximum(values, 0.05)) @ vectors.T
    d = np.sqrt(np.diag(c))
    start = np.linalg.cholesky(c / d[:, None] / d[None, :])[np.tril_indices(k)]

    def objective(params):
        cov = sd[:, :, None] * _correlation(params, k) * sd[:, None, :]
        cov[:, np.arange(k), np.arange(k)] += v
        try:
            lower = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            return np.inf
        white = np.linalg.solve(lower, r[..., None])[..., 0]
        log_det = np.sum(np.log(np.diagonal(lower, axis1=1, axis2=2)))
        return 0.5 * np.sum(white**2) + log_det

    return _correlation(minimize(objective, start, method="L-BFGS-B").x, k)
