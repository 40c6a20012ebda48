"""What a tracer kind is: :class:`TracerKind`, the entry each kind's file defines as ``KIND``."""

from dataclasses import dataclass, field


@dataclass(frozen=True)
class TracerKind:
    """One registered tracer kind.

    Attributes
    ----------
    name : str
        What configs, the CLI and files call it.
    function : callable
        ``select(snapshot, **params) -> (N,) bool`` for a selecting kind;
        ``make(snapshot, rng, halos, number_density, **params) -> (TracerSet, dict)``
        (the tracers and what the draw resolved, e.g. a solved log M_min) otherwise.
    parameters : dict
        Parameter name -> default (every parameter has one).
    units : dict
        Parameter name -> its unit in words ("" for dimensionless); recorded in files.
    description : str
        One line, for ``bullseye tracers --help`` and the docs.
    selects : bool
        True: the function selects particles and the registry subsamples them.
    needs_halos : bool
        The kind reads a halo catalogue (made from the snapshot when not given).
    halo_parameters : tuple of str
        Those of its parameters that make the halos (the halo finder's), so that a
        study finds one catalogue per snapshot and finder, shared by every draw.
    calibrated : bool
        Whether a calibration may be made on it (``density`` is a validation model).
    """

    name: str
    function: object
    parameters: dict
    units: dict = field(default_factory=dict)
    description: str = ""
    selects: bool = True
    needs_halos: bool = False
    halo_parameters: tuple = ()
    calibrated: bool = True
