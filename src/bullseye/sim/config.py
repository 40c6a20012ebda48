"""The static configuration of a PM run (:class:`SimulationConfig`), apart from the solver.

Reading a run's configuration (every command that opens a run directory) must not import
numba and the FFTs of :mod:`bullseye.sim.pm`: 0.4 s a command. The solver re-exports it.
"""

import dataclasses
from dataclasses import dataclass

import numpy as np

from .._errors import BullseyeError

#: Default box of :class:`SimulationConfig`: 64 cells of the paper's 2 Mpc (h = 2/3).
DEFAULT_BOX_SIZE = 256.0 / 3.0


@dataclass(frozen=True)
class SimulationConfig:
    """Static configuration of one PM run (the physics lives in the cosmology).

    Attributes
    ----------
    n_side : int
        Particles per side (n_side^3 particles on a cubic lattice).
    box_size : float
        Box side, comoving Mpc/h.
    seed : int
        Seed of the initial Gaussian field.
    a_start : float
        Scale factor of the initial conditions.
    steps : int
        Number of kick-drift-kick steps, linear in a.
    mesh_factor : int
        Mesh cells per particle spacing (mesh n_side * mesh_factor per side).
    lpt_order : int
        1 (Zel'dovich) or 2 (2LPT) initial conditions.
    backend : str
        Name of the engine that owns the particles and computes the force
        (:data:`bullseye.sim.engine.ENGINES`; ``"cpu"`` by default).
    a_end : float
        Scale factor of the snapshot, in (a_start, 1] (default 1: today). A survey's mocks
        at its effective redshift z_eff use a_end = 1 / (1 + z_eff); the cosmology's sigma8
        stays the amplitude at a = 1. Left out of the run's record when 1, so that runs
        made before it existed keep their keys.
    """

    n_side: int = 64
    box_size: float = DEFAULT_BOX_SIZE
    seed: int = 0
    a_start: float = 0.05
    steps: int = 30
    mesh_factor: int = 1
    lpt_order: int = 2
    backend: str = "cpu"
    a_end: float = 1.0

    def __post_init__(self):
        for name in ("n_side", "steps", "mesh_factor"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise BullseyeError(f"{name} must be a positive integer, got {value!r}")
        if not self.box_size > 0 or not np.isfinite(self.box_size):
            raise BullseyeError(f"box_size must be positive (Mpc/h), got {self.box_size!r}")
        if not 0 < self.a_start < 1:
            raise BullseyeError(f"a_start must lie in (0, 1), got {self.a_start!r}")
        if not self.a_start < self.a_end <= 1:
            raise BullseyeError(
                f"a_end must lie in (a_start, 1] = ({self.a_start!r}, 1], got {self.a_end!r}"
            )
        if self.lpt_order not in (1, 2):
            raise BullseyeError(f"lpt_order must be 1 or 2, got {self.lpt_order!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise BullseyeError(f"seed must be an integer, got {self.seed!r}")
        if self.seed < 0:
            raise BullseyeError(f"seed must be non-negative, got {self.seed!r}")
        if self.backend != "cpu":  # "cpu" is always registered: no need to import the engines
            from .engine import check_backend  # numba's 0.4 s, for a backend by name only

            check_backend(self.backend)

    @property
    def n_mesh(self):
        """Mesh cells per side."""
        return self.n_side * self.mesh_factor

    def scale_factors(self):
        """Step boundaries a_0 = a_start, ..., a_steps = a_end (linear in a)."""
        return np.linspace(self.a_start, self.a_end, self.steps + 1)

    def record(self):
        """The settings as a dict (``a_end`` left out when 1: the keys of older runs)."""
        d = dataclasses.asdict(self)
        if d["a_end"] == 1.0:
            del d["a_end"]
        return d
