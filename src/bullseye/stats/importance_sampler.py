"""Posteriors on the unit cube by adaptive importance sampling, many at once (issue 26).

The galaxy calibration's posterior has 3 to 9 dimensions, most of them tracer parameters
the data hardly constrain, under flat priors on the unit cube. An ensemble MCMC of a few
hundred moves there returned widths 30-40% too small (measured: the posterior sd of f on
ten design rows, 300 moves of 24 walkers against 1200 of 48), and how long is long enough
is itself a guess. Importance sampling needs no convergence: each stage draws from a
proposal q and weighs each draw by target / q, and the self-normalised weighted draws
estimate the posterior for any q that covers it (e.g. Robert & Casella 2004, ch. 3.3).

The proposal adapts (population Monte Carlo, Cappe, Guillin, Marin & Robert 2004): the
first stage draws from the prior (uniform on the cube); each later stage from a Gaussian
with the last stage's weighted mean and covariance (widened by :data:`INFLATE`), mixed
with the prior by the fraction :data:`DEFENSIVE` (defensive importance sampling,
Hesterberg 1995), which bounds every weight by target / DEFENSIVE: a proposal that misses
part of the posterior costs effective samples, never a wrong answer. The last stage's
draws are the result, with their effective sample size (sum w)^2 / sum w^2 (Kong 1992).
"""

import numpy as np

#: Draws per stage and data set, stages after the prior's, the proposal's widening and
#: its prior share.
DRAWS = 4096
STAGES = 2
INFLATE = 1.5
DEFENSIVE = 0.1
#: Each tempering stage keeps this fraction of the effective sample size; at most this
#: many stages.
TARGET_FRACTION = 0.3
MAX_STAGES = 25


def _gaussian_log_pdf(x, mean, cov):
    """log N(x; mean, cov) for x (N, M, D), mean (N, D), cov (N, D, D)."""
    lower = np.linalg.cholesky(cov)
    r = x - mean[:, None, :]
    white = np.linalg.solve(lower[:, None], r[..., None])[..., 0]
    log_det = 2.0 * np.sum(np.log(np.diagonal(lower, axis1=-2, axis2=-1)), axis=-1)
    dim = x.shape[-1]
    return -0.5 * (np.sum(white**2, axis=-1) + log_det[:, None] + dim * np.log(2.0 * np.pi))


def weighted_moments(x, w):
    """Weighted mean (N, D) and covariance (N, D, D) of draws x (N, M, D), weights (N, M)."""
    w = w / w.sum(axis=1, keepdims=True)
    mean = np.einsum("nm,nmd->nd", w, x)
    r = x - mean[:, None, :]
    cov = np.einsum("nm,nmd,nme->nde", w, r, r)
    return mean, cov


def effective_size(log_w):
    """(sum w)^2 / sum w^2 of each row of log weights (N, M)."""
    log_w = _finite(log_w)
    w = np.exp(log_w - np.max(log_w, axis=1, keepdims=True))
    return w.sum(axis=1) ** 2 / np.sum(w**2, axis=1)


def _normalised(log_w):
    finite = _finite(log_w)
    w = np.exp(finite - np.max(finite, axis=1, keepdims=True))
    return w / w.sum(axis=1, keepdims=True)


def _draw(rngs, stage, mean, cov, draws):
    """Draws of the defensive mixture (or of the prior where ``mean`` is None), and log q."""
    n_sets, dim = len(rngs), mean.shape[-1]
    lower = np.linalg.cholesky(cov)
    fresh = []
    for i in range(n_sets):
        rng = rngs[i][stage]
        gauss = mean[i] + rng.standard_normal((draws, dim)) @ lower[i].T
        prior = rng.uniform(size=(draws, dim))
        fresh.append(np.where(rng.uniform(size=(draws, 1)) < DEFENSIVE, prior, gauss))
    x = np.stack(fresh)
    inside = np.all((x >= 0.0) & (x <= 1.0), axis=-1)
    with np.errstate(divide="ignore"):
        log_q = np.log(
            DEFENSIVE * inside + (1.0 - DEFENSIVE) * np.exp(_gaussian_log_pdf(x, mean, cov))
        )
    return x, log_q


def _next_temperature(log_like, log_q, beta, fraction):
    """Per set, the largest temperature in (beta, 1] whose weights exp(b l) / q keep at
    least ``fraction`` of the effective sample size they have at ``beta`` (bisection; the
    relative rule always moves on, whatever the proposal's quality; cf. the conditional
    ESS of Zhou, Johansen & Aston 2016)."""
    now = effective_size(beta[:, None] * log_like - log_q)
    target = fraction * now
    lo, hi = beta.copy(), np.ones_like(beta)
    done = effective_size(log_like - log_q) >= target
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        ok = effective_size(mid[:, None] * log_like - log_q) >= target
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return np.where(done, 1.0, np.maximum(lo, beta + 1e-9))


def _psd(cov, dim):
    """The weighted covariance made positive definite (eigenvalues floored at 1e-12)."""
    values, vectors = np.linalg.eigh(0.5 * (cov + np.swapaxes(cov, -1, -2)))
    values = np.maximum(values, 1e-12)
    return (vectors * values[..., None, :]) @ np.swapaxes(vectors, -1, -2)


def importance_sample(log_target, n_sets, dim, seed, draws=DRAWS, stages=STAGES, start=None):
    """Weighted draws of N posteriors on the unit cube [0, 1]^dim (flat prior).

    The likelihood is tempered (its log times a temperature rising from 0 to 1), each
    stage's temperature the highest whose weights keep :data:`TARGET_FRACTION` of the
    effective sample size (adaptive tempering, as in sequential Monte Carlo; Del Moral,
    Doucet & Jasra 2006), the proposal refitted to those weights; once at 1, ``stages``
    more refits.

    Parameters
    ----------
    log_target : callable
        ``log_target(x, sets)``: (n, M, dim) unit-cube points of the sets ``sets`` (an
        index array into the N) -> (n, M) log posterior (up to a constant per set; -inf
        outside the support). Only the sets whose draws changed are evaluated again: a
        set that is done waits for the others without costing a likelihood.
    n_sets, dim : int
    seed : int
        Set i's stage s draws from the stream (seed, i, s): its result does not depend on
        the other sets.
    draws, stages : int
        Draws per stage; refits at temperature 1.
    start : (mean (N, dim), cov (N, dim, dim)), optional
        The first stage's Gaussian (mixed with the prior as every later one); default:
        the first stage draws from the prior.

    Returns
    -------
    x : ndarray, (N, draws, dim)
    weights : ndarray, (N, draws)
        Self-normalised (each row sums to 1).
    ess : ndarray, (N,)
        Effective sample size of each set's weights.
    moments : (mean, cov)
        Of the last stage's weighted draws (a later call's ``start``).
    """
    total = MAX_STAGES + stages + 1
    rngs = [[np.random.default_rng([seed, i, s]) for s in range(total)] for i in range(n_sets)]
    if start is None:
        x = np.stack([rngs[i][0].uniform(size=(draws, dim)) for i in range(n_sets)])
        log_q = np.zeros((n_sets, draws))
    else:
        x, log_q = _draw(rngs, 0, *start, draws)
    beta, at_one = np.zeros(n_sets), np.zeros(n_sets, dtype=int)
    log_like = np.empty((n_sets, draws))
    changed = np.ones(n_sets, dtype=bool)
    for stage in range(1, total):
        _evaluate(log_target, x, changed, log_like)
        beta = _next_temperature(log_like, log_q, beta, TARGET_FRACTION)
        at_one = np.where(beta >= 1.0, at_one + 1, 0)
        moving = at_one <= stages  # a set that is done keeps its draws: sets stay independent
        if not np.any(moving):
            break
        mean, cov = weighted_moments(x, _normalised(beta[:, None] * log_like - log_q))
        cov = _psd(cov * INFLATE**2, dim) + 1e-10 * np.eye(dim)
        fresh, fresh_q = _draw(rngs, stage, mean, cov, draws)
        x = np.where(moving[:, None, None], fresh, x)
        log_q = np.where(moving[:, None], fresh_q, log_q)
        changed = moving
    else:
        _evaluate(log_target, x, changed, log_like)
    log_w = _finite(log_like - log_q)
    weights = _normalised(log_w)
    return x, weights, effective_size(log_w), weighted_moments(x, weights)


def _evaluate(log_target, x, changed, log_like):
    """``log_like`` of the sets whose draws ``changed``, in place (the others keep theirs)."""
    sets = np.flatnonzero(changed)
    log_like[sets] = _finite(log_target(x[sets], sets))


def _finite(log_w):
    return np.where(np.isfinite(log_w), log_w, -np.inf)


def resample(x, weights, size, seed):
    """``size`` draws of each set by systematic resampling (seeded per set): (N, size, D)."""
    out = np.empty((len(x), size, x.shape[-1]))
    for i in range(len(x)):
        u = (np.random.default_rng([seed, i, 99]).uniform() + np.arange(size)) / size
        index = np.minimum(np.searchsorted(np.cumsum(weights[i]), u), len(weights[i]) - 1)
        out[i] = x[i, index]
    return out
