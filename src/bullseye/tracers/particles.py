"""Every particle of the snapshot: the ``particles`` tracer kind (unbiased, b = 1)."""

import numpy as np

from .kind import TracerKind


def _select(snapshot):
    """All particles; the registry's subsample makes a sparser set at the same bias."""
    return np.ones(snapshot.n_particles, dtype=bool)


#: The ``particles`` tracer kind (:mod:`bullseye.tracers.registry`).
KIND = TracerKind("particles", _select, {}, description="every particle (b = 1)")
