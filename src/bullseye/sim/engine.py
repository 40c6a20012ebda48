"""PM engines: the object that owns the particle state of a run and computes its force.

The integrator (:func:`bullseye.sim.pm.integrate`) only computes the FastPM
time-step factors (Feng et al. 2016, arXiv:1603.00476) and tells the engine
when to kick and drift; it never touches the particle arrays. The engine holds
the particles from the initial conditions to the end of the run, so that an
engine on an accelerator can keep them in device memory for the whole run
(handing the state over every step would cost more than the step itself) and
the state crosses to the host only in :meth:`Engine.state`.

State, in every engine: ``displacement`` from the Lagrangian lattice (particle
``p = i*n^2 + j*n + k`` of an ``n_side``^3 lattice starts at
``((i, j, k) + 1/2) * box_size / n_side``), comoving Mpc/h, and the canonical
momentum ``p = a^2 dx/dt / H0``, Mpc/h; float32 arrays of shape (N, 3) in
Lagrangian particle order (the particle id is the index). The force is
``F = -grad Psi`` with ``laplacian Psi = (3/2) Omega_m delta`` (Mpc/h), formed
inside the engine.

Engines are chosen by name (``SimulationConfig.backend``) from :data:`ENGINES`;
:func:`register_engine` adds one. Backend ``"gpu"`` is the JAX engine of
:mod:`bullseye.sim.jax_engine`, imported only when it is asked for: without JAX
installed, asking for it is a one-line error naming what to install.
"""

import importlib
from typing import Protocol

import numba
import numpy as np

from .._errors import BullseyeError
from .pm import _MeshForce


class Engine(Protocol):
    """What the integrator needs of an engine.

    An engine is made by a factory ``factory(cosmology, config)`` (a
    :class:`~bullseye.sim.cosmology.Cosmology` and a
    :class:`~bullseye.sim.pm.SimulationConfig`), given the initial state once by
    :meth:`set_state`, advanced by :meth:`kick` and :meth:`drift`, and read
    once at the end by :meth:`state`. Between those calls the state may live
    anywhere (device memory included).

    An engine may also offer ``kick_drift(kick_factor, drift_factor)``: a kick
    followed by a drift with the new momentum, as one pass. The integrator uses
    it where it exists; it must give the result of ``kick`` then ``drift``.
    An engine may offer ``provenance()``: a dict of further snapshot attributes
    saying where the run was computed (the JAX engine names its device).
    """

    def set_state(self, displacement, momentum):
        """Take the initial state at ``a_start``.

        Parameters
        ----------
        displacement : (N, 3) float32
            Displacement from the Lagrangian lattice, comoving Mpc/h.
        momentum : (N, 3) float32
            Canonical momentum p = a^2 dx/dt / H0, Mpc/h.

        The engine may keep and update these arrays in place (the CPU engine
        does, to save the memory of a copy); the caller no longer uses them.
        """

    def kick(self, factor):
        """``momentum += factor * F(x)``, with the force of the current positions.

        ``factor`` is the dimensionless FastPM kick factor (momentum in Mpc/h per
        Mpc/h of force, :func:`~bullseye.sim.pm.kick_factor`).
        """

    def drift(self, factor):
        """``displacement += factor * momentum``.

        ``factor`` is the FastPM drift factor (Mpc/h of displacement per Mpc/h of
        momentum, :func:`~bullseye.sim.pm.drift_factor`).
        """

    def state(self):
        """The current ``(displacement, momentum)`` as float32 numpy arrays of shape
        (N, 3), Mpc/h and Mpc/h (copied to the host if they live elsewhere)."""


@numba.njit(cache=True, parallel=True)
def _drift(displacement, momentum, factor):
    # The arithmetic of the drift fused into the kick (_cic._kick_drift_lattice):
    # float64 sum of the stored float32 values, rounded once.
    for p in numba.prange(displacement.shape[0]):
        for d in range(3):
            displacement[p, d] = displacement[p, d] + factor * np.float64(momentum[p, d])


class CPUEngine:
    """The default engine: the PM force of :class:`bullseye.sim.pm._MeshForce` on
    numpy arrays, updated in place, with the kick and drift fused into one pass
    over the particles (:func:`bullseye.sim._cic.kick_drift_lattice`).

    Parameters
    ----------
    cosmology : Cosmology
        Provides ``omega_m``.
    config : SimulationConfig
        ``n_side``, ``box_size`` (Mpc/h) and the mesh (``n_mesh`` cells per side).
    """

    def __init__(self, cosmology, config):
        self.n_side = int(config.n_side)
        self.force = _MeshForce(
            self.n_side, config.n_mesh, float(config.box_size), cosmology.omega_m
        )
        self.displacement = self.momentum = None

    def set_state(self, displacement, momentum):
        """Take the initial state (float32 (N, 3), Mpc/h); no copy, updated in place."""
        shape = (self.n_side**3, 3)
        for name, array in (("displacement", displacement), ("momentum", momentum)):
            if array.shape != shape or array.dtype != np.float32:
                raise ValueError(f"{name} must be float32 of shape {shape}")
        self.displacement, self.momentum = displacement, momentum

    def kick_drift(self, kick_factor, drift_factor):
        """``momentum += kick_factor * F(x)``, then ``displacement += drift_factor *
        momentum``, in one pass over the particles (factors as in :class:`Engine`)."""
        self.force.kick(self.displacement, self.momentum, kick_factor, drift_factor)

    def kick(self, factor):
        """``momentum += factor * F(x)`` (dimensionless FastPM kick factor)."""
        self.kick_drift(factor, 0.0)

    def drift(self, factor):
        """``displacement += factor * momentum`` (FastPM drift factor, Mpc/h per Mpc/h)."""
        _drift(self.displacement, self.momentum, float(factor))

    def state(self):
        """``(displacement, momentum)``: the arrays given to :meth:`set_state`."""
        return self.displacement, self.momentum


#: Backends whose engine needs an optional dependency: name -> module of the engine.
_OPTIONAL = {"gpu": "bullseye.sim.jax_engine"}

#: What to install for the optional backends, by name.
INSTALL_HINTS = {"gpu": 'pip install "bullseye[gpu]" (or pip install jax)'}


def _gpu_engine(cosmology, config):
    """The JAX engine (:class:`bullseye.sim.jax_engine.JaxEngine`), imported on first use."""
    return _optional_module("gpu").JaxEngine(cosmology, config)


def _optional_module(backend):
    """Import the module of an optional backend, or raise a one-line BullseyeError
    naming what to install when its dependency (JAX) is missing."""
    try:
        return importlib.import_module(_OPTIONAL[backend])
    except ImportError as exc:
        if (exc.name or "").split(".")[0] not in ("jax", "jaxlib"):
            raise  # a broken bullseye module is a bug, not a missing extra
        raise BullseyeError(
            f"simulation backend {backend!r} needs JAX, which is not installed: "
            f"{INSTALL_HINTS[backend]}"
        ) from None


#: The engines by backend name: ``factory(cosmology, config) -> Engine``.
ENGINES = {"cpu": CPUEngine, "gpu": _gpu_engine}


def register_engine(name, factory):
    """Make ``factory(cosmology, config) -> Engine`` the engine of backend ``name``.

    Parameters
    ----------
    name : str
        Backend name, as given to ``SimulationConfig(backend=...)``.
    factory : callable
        Makes an engine (see :class:`Engine`) from a cosmology and a config.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"an engine name must be a non-empty string, got {name!r}")
    if name in ENGINES:
        raise ValueError(f"engine {name!r} is already registered")
    if not callable(factory):
        raise ValueError(f"the factory of engine {name!r} must be callable")
    ENGINES[name] = factory


def check_backend(name):
    """Raise a one-line BullseyeError unless ``name`` is a registered backend whose
    dependencies are installed (``"gpu"`` needs JAX)."""
    if not isinstance(name, str) or name not in ENGINES:
        known = ", ".join(sorted(ENGINES))
        raise BullseyeError(f"unknown simulation backend {name!r}; known backends: {known}")
    if name in _OPTIONAL:
        _optional_module(name)


def make_engine(cosmology, config):
    """The engine of ``config.backend``, made for this cosmology and config."""
    check_backend(config.backend)
    return ENGINES[config.backend](cosmology, config)
