"""An affine-invariant ensemble sampler, many independent posteriors at once.

The stretch move of Goodman & Weare (2010, Commun. Appl. Math. Comput. Sci. 5, 65, eqs.
7-11) in its parallel form (two halves of the walkers, each moved with partners from the
other; Foreman-Mackey et al. 2013, PASP 125, 306, Algorithm 3), written for a batch of
independent chains: the positions are (chains, walkers, D) and ``log_prob`` takes them
all in one call, so a mock challenge's hundred posteriors cost one vectorised run. Each
chain draws its random numbers from its own stream ``(seed, chain)``, so its samples do
not depend on which other chains share the batch, nor on the thread count.
"""

import numpy as np

from .._errors import BullseyeError

#: The stretch scale a of Goodman & Weare (their recommended value).
STRETCH = 2.0


def _chain_randoms(seed, chains, steps, half):
    """Per chain: stretch factors z, partner picks and acceptance uniforms."""
    out = np.empty((3, chains, steps, 2, half))
    for c in range(chains):
        rng = np.random.default_rng([seed, c])
        u = rng.uniform(size=(3, steps, 2, half))
        # z = ((a - 1) u + 1)^2 / a has density proportional to 1 / sqrt(z) on [1/a, a]
        out[0, c] = ((STRETCH - 1.0) * u[0] + 1.0) ** 2 / STRETCH
        out[1, c], out[2, c] = u[1], u[2]
    return out


def sample_ensemble(log_prob, start, steps, seed):
    """Run a batch of ensemble chains with stretch moves.

    Parameters
    ----------
    log_prob : callable
        (chains, w, D) positions -> (chains, w) log densities (-inf outside the support).
    start : array, (chains, walkers, D)
        Initial walkers (an even number, finite log density).
    steps : int
        Moves of every walker.
    seed : int

    Returns
    -------
    samples : ndarray, (chains, steps, walkers, D)
    acceptance : ndarray, (chains,)
        Accepted fraction of moves.
    """
    x = np.array(start, dtype=np.float64)
    chains, walkers, dim = x.shape
    if walkers % 2 or walkers < 2 * dim:
        raise BullseyeError(f"sampler: needs an even number of walkers >= {2 * dim}")
    half = walkers // 2
    logp = log_prob(x)
    if not np.all(np.isfinite(logp)):
        raise BullseyeError("sampler: every starting walker needs a finite log density")
    z, pick, accept_u = _chain_randoms(seed, chains, steps, half)
    out = np.empty((chains, steps, walkers, dim))
    accepted = np.zeros(chains)
    rows = np.arange(chains)[:, None]
    for step in range(steps):
        for part in (0, 1):
            moving = slice(part * half, (part + 1) * half)
            other = x[:, half * (1 - part) : half * (2 - part)]
            partners = other[rows, (pick[:, step, part] * half).astype(int)]
            zs = z[:, step, part][..., None]
            proposal = partners + zs * (x[:, moving] - partners)
            new = log_prob(proposal)
            ratio = (dim - 1) * np.log(zs[..., 0]) + new - logp[:, moving]
            take = np.log(accept_u[:, step, part]) < ratio
            x[:, moving] = np.where(take[..., None], proposal, x[:, moving])
            logp[:, moving] = np.where(take, new, logp[:, moving])
            accepted += take.sum(axis=1)
        out[:, step] = x
    return out, accepted / (steps * walkers)
