"""An emulator of the mean summary vector over the calibration grid, with its own error.

Each component of the summary vector (a median path ratio, the median delta_phi, the
Kaiser beta) is modelled separately as a polynomial in the standardised logarithms of
the node parameters (ln Omega_m, ln sigma8, ln b), in a tensor Legendre basis of total
degree D (better conditioned than monomials; the degree in one parameter is capped at
its number of distinct node values minus one, so three sigma8 levels allow at most a
quadratic in ln sigma8 and the design stays well determined). The fit is weighted least
squares with weights 1 / (e_i^2 + tau^2): e_i is the node's standard error and tau a
model-inadequacy ("nugget") term, the scatter of the true means about the best
polynomial, treated as independent between nodes.

Both tau and D are chosen per component by the leave-one-out (LOO) predictive
density: for a linear smoother the LOO residual and its variance follow in closed form
from the hat matrix H, r_(i) = r_i / (1 - h_ii) with variance s_i^2 / (1 - h_ii),
s_i^2 = e_i^2 + tau^2 (Allen 1974, Technometrics 16, 125; the LOO predictive probability
as a criterion for hyperparameters: Rasmussen & Williams 2006, *Gaussian Processes for
Machine Learning*, section 5.4.2). The minimised criterion is
sum_i [ln(s_i^2 / (1 - h_ii)) + r_(i)^2 (1 - h_ii) / s_i^2], a proper scoring rule, so
tau is driven up by residuals beyond the node errors and down by its own cost; the
candidate degrees are those with at least two nodes per coefficient.

The stated 1-sigma error of a prediction is sqrt(x^T V x + tau^2): the covariance V of
the fitted coefficients (the statistical error) plus the inadequacy. :meth:`Emulator.
leave_one_out` refits without each node *including* the choice of tau and D, so the
node it predicts has not tuned the error it is judged by.

Limits, measured on synthetic functions (tests/stats/test_emulator.py): tau is an
independent-node term, so a smooth misfit much smaller than the node errors but
comparable to the (smaller) statistical error of the fit is not fully seen; and
leaving single nodes out cannot test interpolation *between* the levels of a parameter
sampled at few values (three sigma8 levels: the quadratic in ln sigma8 passes through
them). ``leave_one_out(groups=...)`` leaves whole levels out to probe the latter; the
held-out boxes between levels are the real test. Where the polynomial is exact, the
fitted tau is zero in about half of the noise draws and up to ~0.5 node errors in the
others, which makes the stated error conservative.
"""

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import legendre

from .._errors import BullseyeError

#: Highest total polynomial degree tried when the degree is chosen automatically.
MAX_DEGREE = 4
#: Fewest valid nodes per fitted coefficient for an automatically chosen degree.
NODES_PER_COEFFICIENT = 2
#: The trial inadequacies: 0 and this many log-spaced values over the range below,
#: in units of the standard deviation of the component over the nodes, then a finer grid.
_TAU_TRIALS = 24
_TAU_RANGE = (1e-5, 3.0)
_TAU_REFINE = 8


def _terms(degree, caps):
    """Multi-indices (t, p) of the Legendre products of total degree <= ``degree``."""
    grids = np.meshgrid(*[np.arange(min(degree, c) + 1) for c in caps], indexing="ij")
    exponents = np.stack([g.ravel() for g in grids], axis=1)
    exponents = exponents[exponents.sum(axis=1) <= degree]
    order = np.lexsort((*exponents.T[::-1], exponents.sum(axis=1)))
    return exponents[order]


def _design(z, terms):
    """The design matrix (m, t): products of Legendre polynomials P_k(z_j)."""
    top = int(terms.max(initial=0))
    per_axis = [legendre.legvander(z[:, j], top) for j in range(z.shape[1])]
    columns = np.ones((z.shape[0], len(terms)))
    for j, vander in enumerate(per_axis):
        columns *= vander[:, terms[:, j]]
    return columns


def _loo(design, values, errors, taus):
    """LOO residuals and variances (k, n) of the weighted fit, one row per trial tau."""
    variance = errors[None, :] ** 2 + np.asarray(taus)[:, None] ** 2
    root_weight = 1.0 / np.sqrt(variance)
    q, r = np.linalg.qr(design[None, :, :] * root_weight[:, :, None])
    leverage = np.sum(q**2, axis=-1)
    fitted = np.einsum("knt,kt->kn", q, np.einsum("knt,kn->kt", q, values * root_weight))
    residual = values - fitted / root_weight
    lever_out = np.clip(1.0 - leverage, 1e-12, None)  # h_ii = 1: the node fixes its own term
    return residual / lever_out, variance / lever_out


def _score(design, values, errors, taus):
    """The LOO negative log predictive density (k,) for each trial tau (Gaussian, no 2 pi)."""
    residual, variance = _loo(design, values, errors, taus)
    return np.sum(np.log(variance) + residual**2 / variance, axis=1)


def _choose_tau(design, values, errors):
    """The inadequacy tau minimising the LOO score, and that score."""
    spread = float(np.std(values)) or float(np.median(errors))
    taus = np.concatenate([[0.0], spread * np.geomspace(*_TAU_RANGE, _TAU_TRIALS)])
    scores = _score(design, values, errors, taus)
    best = int(np.argmin(scores))
    if best > 0:
        low, high = taus[max(best - 1, 1)], taus[min(best + 1, taus.size - 1)]
        fine = np.geomspace(low, high, _TAU_REFINE)
        fine_scores = _score(design, values, errors, fine)
        if fine_scores.min() < scores[best]:
            return float(fine[np.argmin(fine_scores)]), float(fine_scores.min())
    return float(taus[best]), float(scores[best])


def _fit_component(z, values, errors, caps, degree):
    """Degree, inadequacy, coefficients and their covariance for one component.

    ``degree`` None chooses it among the well-determined degrees by the LOO score.
    """
    if degree is None:
        candidates = [
            d
            for d in range(MAX_DEGREE + 1)
            if len(_terms(d, caps)) * NODES_PER_COEFFICIENT <= values.size
        ]
    else:
        candidates = [degree]
    best = None
    for d in candidates:
        design = _design(z, _terms(d, caps))
        if design.shape[1] >= values.size or np.linalg.matrix_rank(design) < design.shape[1]:
            continue  # nodes too few or too regular for this degree
        tau, score = _choose_tau(design, values, errors)
        if best is None or score < best[2]:
            best = (d, tau, score, design)
    if best is None:
        raise BullseyeError(
            f"{values.size} nodes cannot determine a polynomial of degree {degree} "
            f"in {z.shape[1]} parameters"
        )
    d, tau, _, design = best
    root_weight = 1.0 / np.sqrt(errors**2 + tau**2)
    q, r = np.linalg.qr(design * root_weight[:, None])
    coefficients = np.linalg.solve(r, q.T @ (values * root_weight))
    r_inverse = np.linalg.inv(r)
    return d, tau, coefficients, r_inverse @ r_inverse.T


def _caps(log_params):
    """Per parameter, the highest degree its distinct node values determine."""
    return np.array([np.unique(np.round(c, 12)).size - 1 for c in log_params.T])


def _packed(fits, caps):
    """Coefficients (d, t) and covariances (d, t, t) of all components, NaN-padded."""
    size = max(len(_terms(f[0], caps)) for f in fits)
    coefficients = np.full((len(fits), size), np.nan)
    covariance = np.full((len(fits), size, size), np.nan)
    for k, (_, _, beta, cov) in enumerate(fits):
        coefficients[k, : beta.size] = beta
        covariance[k, : beta.size, : beta.size] = cov
    return coefficients, covariance


def _as_matrix(values, name, columns=None):
    """A 2-D float array, or a one-line error naming ``name``."""
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise BullseyeError(f"{name} must be numbers: {exc}") from None
    if array.ndim == 1 and columns is not None and array.size == columns:
        array = array[None, :]
    if array.ndim != 2 or (columns is not None and array.shape[1] != columns):
        want = f"(n, {columns})" if columns is not None else "(n, k)"
        raise BullseyeError(f"{name} must have shape {want}, got {array.shape}")
    return array


def _log_parameters(params, names):
    """ln of the parameters, refusing non-positive or non-finite values."""
    bad = ~np.isfinite(params) | (params <= 0)
    if bad.any():
        row, column = np.argwhere(bad)[0]
        raise BullseyeError(
            f"parameter {names[column]} must be finite and positive for its log transform, "
            f"got {params[row, column]} at row {row}"
        )
    return np.log(params)


def _names(names, count, default, what):
    names = tuple(str(n) for n in names) if names is not None else default
    if len(names) != count:
        raise BullseyeError(f"{len(names)} {what} names given for {count} columns")
    return names


def _degrees(degree, count):
    """Per-component requested degree, -1 for automatic."""
    if degree is None:
        return np.full(count, -1)
    requested = np.broadcast_to(np.asarray(degree), (count,))
    if not np.issubdtype(requested.dtype, np.integer) or (requested < 0).any():
        raise BullseyeError(f"degree must be None or non-negative integers, got {degree}")
    return requested.astype(int)


@dataclass(frozen=True, eq=False)
class Emulator:
    """Smooth per-component models of the mean summary vector over the node parameters.

    Build it with :meth:`fit`. Attributes are plain arrays (see :meth:`to_arrays`);
    ``degrees`` and ``inadequacy`` (tau, in the units of each component) say what the
    fit chose. Parameters are transformed to ln and standardised by ``center`` and
    ``scale`` (from the nodes) before the Legendre basis is evaluated.
    """

    parameter_names: tuple
    names: tuple
    params: np.ndarray
    means: np.ndarray
    errors: np.ndarray
    requested_degrees: np.ndarray
    center: np.ndarray
    scale: np.ndarray
    caps: np.ndarray
    degrees: np.ndarray
    inadequacy: np.ndarray
    coefficients: np.ndarray
    coefficient_covariance: np.ndarray

    @classmethod
    def fit(cls, params, means, errors, names=None, parameter_names=None, degree=None):
        """Fit the emulator to the calibration nodes.

        Parameters
        ----------
        params : (n, p) array_like
            The node parameters, all positive (log-transformed), e.g. Omega_m,
            sigma8 of the mass and the measured bias b (1 for the unbiased field).
        means : (n, d) array_like
            The mean summary vector at each node, in each component's units; NaN
            means "not measured at this node" and drops the node for that component.
        errors : (n, d) array_like
            The standard errors of ``means`` (realization scatter / sqrt(m)); must be
            finite and positive wherever ``means`` is finite.
        names, parameter_names : sequence of str, optional
            Names of the d components and p parameters (default ``s0...``, ``p0...``).
        degree : int, sequence of d ints, or None
            The total polynomial degree per component; None chooses it by LOO among
            degrees 0-4 with at least two nodes per coefficient.

        Returns
        -------
        Emulator

        Raises
        ------
        BullseyeError
            On mismatched shapes, non-positive parameters, bad errors, or too few
            nodes for the degree.
        """
        params = _as_matrix(params, "params")
        n, p = params.shape
        means = _as_matrix(means, "means")
        d = means.shape[1]
        errors = _as_matrix(errors, "errors")
        if means.shape[0] != n or errors.shape != means.shape:
            raise BullseyeError(
                f"params {params.shape}, means {means.shape} and errors {errors.shape} "
                "must have the same number of nodes and means the shape of errors"
            )
        parameter_names = _names(parameter_names, p, tuple(f"p{j}" for j in range(p)), "parameter")
        names = _names(names, d, tuple(f"s{k}" for k in range(d)), "component")
        log_params = _log_parameters(params, parameter_names)
        measured = np.isfinite(means)
        if (measured & ~(np.isfinite(errors) & (errors > 0))).any():
            raise BullseyeError("errors must be finite and positive wherever means are measured")
        low, high = log_params.min(axis=0), log_params.max(axis=0)
        center = 0.5 * (low + high)
        scale = np.where(high > low, 0.5 * (high - low), 1.0)
        caps = _caps(log_params)
        requested = _degrees(degree, d)
        z = (log_params - center) / scale
        fits = []
        for k in range(d):
            use = measured[:, k]
            if use.sum() < 2:
                raise BullseyeError(f"component {names[k]} is measured at fewer than 2 nodes")
            wanted = None if requested[k] < 0 else int(requested[k])
            fits.append(_fit_component(z[use], means[use, k], errors[use, k], caps, wanted))
        coefficients, covariance = _packed(fits, caps)
        return cls(
            parameter_names,
            names,
            params,
            means,
            errors,
            requested,
            center,
            scale,
            caps,
            np.array([f[0] for f in fits]),
            np.array([f[1] for f in fits]),
            coefficients,
            covariance,
        )

    def _standardised(self, params):
        params = _as_matrix(params, "params", columns=len(self.parameter_names))
        return (_log_parameters(params, self.parameter_names) - self.center) / self.scale

    def predict(self, params):
        """The emulated mean summary vector and its 1-sigma error.

        Parameters
        ----------
        params : (m, p) or (p,) array_like
            Parameters in the order of ``parameter_names``, all positive.

        Returns
        -------
        mean : (m, d) numpy.ndarray
            The emulated means, in each component's units.
        sigma : (m, d) numpy.ndarray
            Their 1-sigma errors: the fit's statistical error and the inadequacy tau
            in quadrature. Outside the hull of the nodes the polynomial extrapolates
            and tau, estimated inside, understates the error.
        """
        z = self._standardised(params)
        mean = np.empty((z.shape[0], len(self.names)))
        sigma = np.empty_like(mean)
        for degree in np.unique(self.degrees):
            # the components sharing a degree share the design: one product for all
            group = np.flatnonzero(self.degrees == degree)
            design = _design(z, _terms(int(degree), self.caps))
            t = design.shape[1]
            mean[:, group] = design @ self.coefficients[group, :t].T
            factors = np.linalg.cholesky(self.coefficient_covariance[group, :t, :t])
            projected = design @ factors.transpose(1, 0, 2).reshape(t, -1)
            statistical = np.sum(projected.reshape(-1, group.size, t) ** 2, axis=2)
            sigma[:, group] = np.sqrt(statistical + self.inadequacy[group] ** 2)
        return mean, sigma

    def node_error_variance(self, params):
        """The prediction's variance from the nodes' own errors alone (tau = 0).

        The statistical part of :meth:`predict`'s error would weight the nodes by
        1 / (e_i^2 + tau^2); this is x^T (X^T diag(1 / e^2) X)^-1 x at the chosen degrees:
        what averaging the nodes' noise leaves, with the misfit tau taken out.

        Parameters
        ----------
        params : (m, p) or (p,) array_like

        Returns
        -------
        (m, d) numpy.ndarray
            In each component's units squared.
        """
        z = self._standardised(params)
        nodes = (np.log(self.params) - self.center) / self.scale
        out = np.empty((z.shape[0], len(self.names)))
        for k in range(len(self.names)):
            use = np.isfinite(self.means[:, k])
            terms = _terms(int(self.degrees[k]), self.caps)
            weighted = _design(nodes[use], terms) / self.errors[use, k][:, None]
            r = np.linalg.qr(weighted, mode="r")
            projected = np.linalg.solve(r.T, _design(z, terms).T)
            out[:, k] = np.sum(projected**2, axis=0)
        return out

    def leave_one_out(self, groups=None):
        """Predict each node from a fit without it (degree and tau chosen again).

        Parameters
        ----------
        groups : (n,) array_like, optional
            A label per node: all nodes sharing the left-out node's label are left out
            together (e.g. a whole Omega_m level, to test interpolation between
            levels, which leaving single nodes out cannot see); the per-parameter
            degree caps are then recounted from the nodes kept. Default: one node.

        Returns
        -------
        dict
            ``residuals`` (n, d): node mean minus that prediction; ``sigma`` (n, d):
            the prediction's stated error and the node's own error in quadrature;
            ``z`` = residuals / sigma; ``degrees`` and ``inadequacy`` (n, d): what
            each refit chose. NaN where the node is not measured, or where the nodes
            kept cannot determine a fit.
        """
        z = (np.log(self.params) - self.center) / self.scale
        shape = self.means.shape
        labels = np.arange(shape[0]) if groups is None else np.asarray(groups)
        if labels.shape != (shape[0],):
            raise BullseyeError(f"groups must have one label per node ({shape[0]})")
        out = {key: np.full(shape, np.nan) for key in ("residuals", "sigma", "degrees")}
        out["inadequacy"] = np.full(shape, np.nan)
        for k in range(shape[1]):
            measured = np.isfinite(self.means[:, k])
            wanted = None if self.requested_degrees[k] < 0 else int(self.requested_degrees[k])
            for label in np.unique(labels[measured]):
                out_of_fit = measured & (labels == label)
                keep = measured & ~out_of_fit
                caps = self.caps if groups is None else _caps(z[keep])
                try:
                    degree, tau, beta, cov = _fit_component(
                        z[keep], self.means[keep, k], self.errors[keep, k], caps, wanted
                    )
                except BullseyeError:
                    continue  # the nodes kept cannot determine this degree
                x = _design(z[out_of_fit], _terms(degree, caps))
                statistical = np.einsum("it,ts,is->i", x, cov, x)
                out["residuals"][out_of_fit, k] = self.means[out_of_fit, k] - x @ beta
                out["sigma"][out_of_fit, k] = np.sqrt(
                    statistical + tau**2 + self.errors[out_of_fit, k] ** 2
                )
                out["degrees"][out_of_fit, k], out["inadequacy"][out_of_fit, k] = degree, tau
        out["z"] = out["residuals"] / out["sigma"]
        return out

    def to_arrays(self):
        """The emulator as a flat dict of numpy arrays, for an HDF5 group (no pickle).

        Returns
        -------
        dict
            Float and integer arrays, and ``names`` / ``parameter_names`` as UTF-8
            byte-string arrays (h5py stores them as fixed-length strings).
        """
        arrays = {
            key: np.asarray(getattr(self, key))
            for key in (
                "params",
                "means",
                "errors",
                "requested_degrees",
                "center",
                "scale",
                "caps",
                "degrees",
                "inadequacy",
                "coefficients",
                "coefficient_covariance",
            )
        }
        arrays["names"] = np.array([n.encode() for n in self.names])
        arrays["parameter_names"] = np.array([n.encode() for n in self.parameter_names])
        return arrays

    @classmethod
    def from_arrays(cls, arrays):
        """Rebuild an emulator from :meth:`to_arrays` output (or an HDF5 group of it).

        Raises
        ------
        BullseyeError
            If an array is missing.
        """
        missing = [f for f in cls.__dataclass_fields__ if f not in arrays]
        if missing:
            raise BullseyeError(f"emulator arrays lack {', '.join(missing)}")

        def text(values):
            return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in values)

        fields = {f: np.asarray(arrays[f]) for f in cls.__dataclass_fields__}
        fields["names"] = text(np.asarray(arrays["names"]).tolist())
        fields["parameter_names"] = text(np.asarray(arrays["parameter_names"]).tolist())
        return cls(**fields)
