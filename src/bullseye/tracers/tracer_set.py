"""The tracers of one draw: :class:`TracerSet`, what every tracer kind returns."""

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class TracerSet:
    """Tracers in a periodic box, with the provenance that made them.

    Attributes
    ----------
    position : (N, 3) float32
        Comoving positions, Mpc/h, in [0, box_size).
    velocity : (N, 3) float32
        Peculiar velocities a dx/dt, km/s.
    box_size : float
        Box side, comoving Mpc/h.
    weight : (N,) float32 or None
        Per-tracer weights (dimensionless); None means all 1.
    provenance : dict
        The kind (``provenance["kind"]``), its parameters, the seed and whatever else
        made the draw (units in the keys' names); it travels into every file written.
    """

    position: np.ndarray
    velocity: np.ndarray
    box_size: float
    weight: np.ndarray | None = None
    provenance: dict = field(default_factory=dict)

    @property
    def n_tracers(self):
        """Number of tracers."""
        return len(self.position)

    @property
    def number_density(self):
        """Mean number density, (h/Mpc)^3."""
        return self.n_tracers / float(self.box_size) ** 3
