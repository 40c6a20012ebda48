"""The particle state at one time: bullseye's :class:`Snapshot` value.

What every simulation produces and every later stage reads. The file format that
stores it is :mod:`bullseye.snapshots.format` (docs/snapshot-format.md).
"""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Snapshot:
    """Particles at one time in a periodic box.

    Attributes
    ----------
    box_size : float
        Box side, comoving Mpc/h.
    scale_factor : float
        a of the snapshot.
    omega_m, omega_lambda, h : float
        Background cosmology (h = H0 / 100 km/s/Mpc).
    position : (N, 3) float32
        Comoving positions in Mpc/h, in [0, box_size).
    velocity : (N, 3) float32
        Peculiar velocities a dx/dt in km/s.
    id : (N,) uint64
        Particle ids; for bullseye's runs the Lagrangian index i*n^2 + j*n + k.
    delta_linear : (n, n, n) float32 or None
        Linear density contrast extrapolated to a = 1 on the Lagrangian grid.
    source : str
        ``"bullseye"`` or the format imported from.
    attrs : dict
        Further root attributes (for bullseye's runs those of ``RUN_ATTRIBUTES``).
    """

    box_size: float
    scale_factor: float
    omega_m: float
    omega_lambda: float
    h: float
    position: np.ndarray
    velocity: np.ndarray
    id: np.ndarray
    delta_linear: np.ndarray | None = None
    source: str = "bullseye"
    attrs: dict = field(default_factory=dict)

    @property
    def n_particles(self):
        return len(self.id)

    def cosmology(self):
        """The snapshot's background as a :class:`bullseye.Cosmology`.

        Spectrum parameters come from ``attrs`` when the file has them.
        """
        from .cosmology import Cosmology

        keys = ("sigma8", "gamma", "n_s", "spectrum")
        extra = {k: self.attrs[k] for k in keys if k in self.attrs}
        if "spectrum" in extra:
            extra["spectrum"] = str(extra["spectrum"])
        return Cosmology(omega_m=self.omega_m, omega_lambda=self.omega_lambda, h=self.h, **extra)


def wrap_positions(position, box_size):
    """Wrap float32 positions into [0, box_size) in place and return them.

    A value that rounds to ``box_size`` becomes 0, as the format requires.
    """
    position %= np.float32(box_size)
    position[position >= np.float32(box_size)] = 0
    return position
