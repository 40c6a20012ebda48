"""A stand-in halo catalogue with HaloCatalog's fields, for the registry's plumbing tests
before the halos branch is merged (bullseye.tracers.halos)."""

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FakeHalos:
    position: np.ndarray
    velocity: np.ndarray
    mass: np.ndarray
    n_members: np.ndarray
    velocity_dispersion: np.ndarray
    radius: np.ndarray
    box_size: float
    attrs: dict = field(default_factory=dict)


def fake_halos(n, box_size, seed=0):
    rng = np.random.default_rng(seed)
    return FakeHalos(
        position=rng.uniform(0, box_size, (n, 3)),
        velocity=rng.normal(0, 300.0, (n, 3)),
        mass=10 ** rng.uniform(12.5, 14.5, n),
        n_members=rng.integers(20, 500, n),
        velocity_dispersion=rng.uniform(100, 600, n),
        radius=rng.uniform(0.3, 1.5, n),
        box_size=box_size,
    )
