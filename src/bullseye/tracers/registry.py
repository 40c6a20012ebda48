"""The one place that knows the tracer kinds: their names, parameters and functions.

A kind is one file and one registration here (:data:`KIND_MODULES`; its module is
imported when the kind is first used). Each kind either
*selects* particles of the snapshot (a boolean mask; the registry then draws an exact,
seeded random subsample at the wanted number density), or *makes* its tracers itself
(galaxies in halos, which solve their own number density). Either way
:func:`make_tracers` returns a :class:`~bullseye.tracers.tracer_set.TracerSet` whose
provenance names the kind, its parameters (all of them, defaults included), the seed,
the wanted number density and the parent snapshot.

Kinds:

- ``lagrangian``: Lagrangian tags (:mod:`.lagrangian`; Thomas et al. 2003, sec. 2);
- ``density``: particles above a final-density threshold (:mod:`.density`; validation
  only, never calibrated on);
- ``fof``: the member particles of friends-of-friends groups (:mod:`.fof_members`);
- ``particles``: every particle (:mod:`.particles`);
- ``hod``: galaxies in FoF halos by an occupation model (:mod:`.hod_kind`), registered
  once :mod:`bullseye.tracers.halos` and :mod:`bullseye.tracers.hod` exist;
- ``hod_scaled``: the same with M_0 and M_1 tied to M_min (:mod:`.hod_scaled`; the galaxy
  calibration's design, issue 26);
- ``hod_decorated``: ``hod_scaled`` with the decorated HOD's assembly bias
  (:mod:`.hod_decorated`; Hearin et al. 2016; validation only, never calibrated on).

Number density: ``number_density`` n_g, in (h/Mpc)^3. A selecting kind keeps exactly
round(n_g V) of its selected particles, drawn without replacement by the seeded
generator (V = box_size^3); more than it selects is refused in one line. None keeps
every selected particle.
"""

import importlib
from collections.abc import MutableMapping

import numpy as np

from .._errors import BullseyeError
from .._version import __version__
from .kind import TracerKind  # noqa: F401  (the type of every entry)
from .tracer_set import TracerSet

#: Kind name -> the module of this package that defines it as ``KIND``, in the order the docs
#: list them: a new kind is its file and one line here.
KIND_MODULES = {
    "lagrangian": "lagrangian",
    "density": "density",
    "fof": "fof_members",
    "particles": "particles",
    "hod": "hod_kind",
    "hod_scaled": "hod_scaled",
    "hod_decorated": "hod_decorated",
}


class _Kinds(MutableMapping):
    """Kind name -> :class:`TracerKind`, a kind's module imported when the kind is first
    looked up: the kinds' kernels (numba, scipy.optimize) cost half a second, which a
    command that only reads a config (``bullseye estimate``) would pay for nothing. The
    names, and so the errors listing them, need no import."""

    def __init__(self, modules):
        self._modules = dict(modules)
        self._kinds = {}

    def __getitem__(self, name):
        if name not in self._kinds:
            module = importlib.import_module(f"{__package__}.{self._modules[name]}")
            if module.KIND.name != name:
                raise ValueError(f"{module.__name__} defines {module.KIND.name!r}, not {name!r}")
            self._kinds[name] = module.KIND
        return self._kinds[name]

    def __setitem__(self, name, kind):
        self._modules.setdefault(name, None)
        self._kinds[name] = kind

    def __delitem__(self, name):
        del self._modules[name]
        self._kinds.pop(name, None)

    def __iter__(self):
        return iter(self._modules)

    def __len__(self):
        return len(self._modules)

    def __contains__(self, name):
        return name in self._modules


#: Kind name -> :class:`TracerKind` (:class:`_Kinds`: each loaded on first use).
KINDS = _Kinds(KIND_MODULES)


def register(kind):
    """Add a :class:`TracerKind` made elsewhere to :data:`KINDS` (a name is registered once)."""
    if kind.name in KINDS:
        raise ValueError(f"tracer kind {kind.name!r} is registered twice")
    KINDS[kind.name] = kind
    return kind


def tracer_kind(name):
    """The registered kind ``name``, or a one-line error listing the kinds."""
    if name not in KINDS:
        raise BullseyeError(f"unknown tracer kind {name!r}: choose one of {', '.join(KINDS)}")
    return KINDS[name]


def kind_parameters(name, params):
    """Every parameter of kind ``name``: ``params`` over the defaults; unknown keys refused."""
    kind = tracer_kind(name)
    unknown = sorted(set(params) - set(kind.parameters))
    if unknown:
        known = ", ".join(kind.parameters) or "none"
        raise BullseyeError(
            f"tracer kind {name!r} has no parameter {unknown[0]!r} (its parameters: {known})"
        )
    return {**kind.parameters, **params}


def check_number_density(number_density):
    """n_g in (h/Mpc)^3 as a float (None stays None); one-line error unless positive."""
    if number_density is None:
        return None
    value = float(number_density)
    if not (np.isfinite(value) and value > 0):
        raise BullseyeError(f"number density must be positive (h/Mpc)^3, got {number_density}")
    return value


def _check_seed(seed):
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise BullseyeError(f"tracer seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def subsample(selected, count, rng):
    """Indices of ``count`` of the ``selected`` particle indices, drawn without replacement.

    Sorted, so the tracers keep the snapshot's particle order. The draw depends only on
    the generator's state and the selection, never on the thread count.
    """
    if count > len(selected):
        raise BullseyeError(
            f"the number density asks for {count} tracers, the selection holds only "
            f"{len(selected)}: lower number_density or select more"
        )
    return np.sort(rng.choice(selected, size=count, replace=False))


def parent_provenance(snapshot):
    """What a tracer set records of its parent snapshot (units in the keys' names)."""
    out = {
        "parent_n_particles": int(snapshot.n_particles),
        "box_size_mpc_h": float(snapshot.box_size),
        "scale_factor": float(snapshot.scale_factor),
        "omega_m": float(snapshot.omega_m),
        "omega_lambda": float(snapshot.omega_lambda),
        "h": float(snapshot.h),
        "parent_source": str(snapshot.source),
    }
    for key in ("n_side", "seed", "sigma8"):
        if key in snapshot.attrs:
            out[f"parent_{key}"] = snapshot.attrs[key]
    return out


def make_tracers(snapshot, kind, seed=0, number_density=None, halos=None, **params):
    """The tracers of one kind from a snapshot: the one entry of Python, CLI and study.

    Parameters
    ----------
    snapshot : Snapshot
        The particles (with ``delta_linear`` for ``lagrangian``).
    kind : str
        A name of :data:`KINDS`.
    seed : int
        Seeds the generator of every random number of the draw (the subsample, the
        occupation draws); the same seed gives the same tracers at any thread count.
    number_density : float, optional
        Wanted n_g, (h/Mpc)^3: an exact subsample of round(n_g V) for a selecting kind,
        the mean density the ``hod`` kind solves log M_min for. None keeps every
        selected particle (or, for ``hod``, the given log M_min).
    halos : HaloCatalog, optional
        The snapshot's halos, for a kind that needs them (default: found here).
    **params
        The kind's parameters (:attr:`TracerKind.parameters`).

    Returns
    -------
    TracerSet
        With ``provenance``: ``kind``, every parameter, ``seed``,
        ``number_density_h3_mpc3`` (wanted, None when not asked for), ``n_selected``
        (selecting kinds: particles before the subsample), the parent snapshot's
        (:func:`parent_provenance`) and ``bullseye_version``.
    """
    spec = tracer_kind(kind)
    values = kind_parameters(kind, params)
    seed = _check_seed(seed)
    n_g = check_number_density(number_density)
    rng = np.random.default_rng(seed)
    provenance = {"kind": kind, **values, "seed": seed, "number_density_h3_mpc3": n_g}
    if spec.selects:
        mask = np.asarray(spec.function(snapshot, **values), dtype=bool)
        selected = np.flatnonzero(mask)
        keep = selected
        if n_g is not None:
            count = int(round(n_g * float(snapshot.box_size) ** 3))
            if count < 1:
                raise BullseyeError(
                    f"number density {n_g:g} (h/Mpc)^3 leaves no tracer in the "
                    f"{float(snapshot.box_size):g} Mpc/h box"
                )
            keep = subsample(selected, count, rng)
        tracers = TracerSet(
            np.ascontiguousarray(snapshot.position[keep], dtype=np.float32),
            np.ascontiguousarray(snapshot.velocity[keep], dtype=np.float32),
            float(snapshot.box_size),
        )
        provenance["n_selected"] = len(selected)
    else:
        tracers, resolved = spec.function(snapshot, rng, halos, n_g, **values)
        # the kind's own record first: the registry's keys (kind, parameters, seed) win
        provenance = {**tracers.provenance, **resolved, **provenance}
    provenance.update(parent_provenance(snapshot), bullseye_version=__version__)
    return TracerSet(tracers.position, tracers.velocity, tracers.box_size, tracers.weight,
                     provenance)  # fmt: skip
