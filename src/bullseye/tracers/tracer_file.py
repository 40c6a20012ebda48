"""The tracer file: one :class:`~bullseye.tracers.tracer_set.TracerSet` in HDF5.

Layout (docs/cli.md, ``bullseye tracers``):

- ``tracers/position`` (N, 3) float32, Mpc/h comoving; ``tracers/velocity`` (N, 3)
  float32, km/s peculiar (a dx/dt); ``tracers/weight`` (N,) float32 when the set has
  weights. Each dataset carries ``units`` and a fletcher32 checksum.
- root attributes: ``format`` (:data:`FORMAT`), ``box_size`` (Mpc/h), ``n_tracers``,
  ``number_density`` ((h/Mpc)^3, measured), every provenance entry as its own attribute
  (None as the string "none"), all of it again as JSON in ``provenance``, and
  ``provenance_units`` (JSON: key -> unit, from the kind's declared units).
"""

import json

import h5py
import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path, attribute_value, open_hdf5
from ..sim.snapshot import Snapshot
from ..snapshots.format import read_snapshot
from .tracer_set import TracerSet

#: The ``format`` attribute of a tracer file.
FORMAT = "bullseye tracers 1"
#: Units of the provenance entries the registry itself writes.
_PROVENANCE_UNITS = {
    "seed": "",
    "number_density_h3_mpc3": "(h/Mpc)^3, wanted",
    "box_size_mpc_h": "Mpc/h",
    "scale_factor": "",
    "parent_n_particles": "particles",
    "n_selected": "particles before the subsample",
}


def _units(provenance):
    from .registry import KINDS

    kind = KINDS.get(provenance.get("kind"))
    own = kind.units if kind is not None else {}
    return {k: own.get(k, _PROVENANCE_UNITS.get(k, "")) for k in provenance}


def _attribute(value):
    """A provenance value as an HDF5 attribute: None as "none", numpy scalars unwrapped,
    tables and lists (a kind's own provenance may hold them) as JSON text."""
    if value is None:
        return "none"
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist() if value.ndim else value.item()
    if isinstance(value, dict | list | tuple):
        return json.dumps(value, sort_keys=True, default=_plain)
    return value


def _plain(value):
    """JSON of numpy values inside provenance tables."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    raise TypeError(f"provenance value {value!r} is not JSON")


def write_tracers(path, tracers):
    """Write a :class:`TracerSet` to ``path`` atomically (layout in the module docstring)."""
    position = np.asarray(tracers.position, dtype=np.float32)
    velocity = np.asarray(tracers.velocity, dtype=np.float32)
    if position.ndim != 2 or position.shape[1:] != (3,) or velocity.shape != position.shape:
        raise BullseyeError(
            f"tracers need (N, 3) positions and velocities, got {position.shape} and "
            f"{velocity.shape}"
        )
    provenance = {k: _attribute(v) for k, v in tracers.provenance.items()}
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["box_size"] = float(tracers.box_size)
        f.attrs["n_tracers"] = len(position)
        f.attrs["number_density"] = float(tracers.number_density)
        for key, value in provenance.items():
            f.attrs[key] = value
        f.attrs["provenance"] = json.dumps(provenance, sort_keys=True, default=_plain)
        f.attrs["provenance_units"] = json.dumps(_units(provenance), sort_keys=True)
        g = f.create_group("tracers")
        columns = {
            "position": (position, "Mpc/h, comoving"),
            "velocity": (velocity, "km/s, peculiar (a dx/dt)"),
        }
        if tracers.weight is not None:
            columns["weight"] = (np.asarray(tracers.weight, dtype=np.float32), "dimensionless")
        for name, (data, units) in columns.items():
            d = g.create_dataset(name, data=data, fletcher32=True, chunks=len(data) > 0 or None)
            d.attrs["units"] = units


def read_tracers(path):
    """The :class:`TracerSet` of a tracer file (:func:`write_tracers`); one-line errors."""
    with open_hdf5(path, "an HDF5 tracer file") as f:
        if attribute_value(f.attrs.get("format", "")) != FORMAT or "tracers" not in f:
            raise BullseyeError(f"{path}: not a bullseye tracer file (format {FORMAT!r})")
        g = f["tracers"]
        try:
            position = g["position"][...]
            velocity = g["velocity"][...]
            weight = g["weight"][...] if "weight" in g else None
        except OSError as exc:  # a fletcher32 mismatch
            raise BullseyeError(f"{path}: corrupt tracer data ({exc})") from None
        provenance = json.loads(attribute_value(f.attrs["provenance"]))
        box = float(f.attrs["box_size"])
    provenance = {k: (None if v == "none" else v) for k, v in provenance.items()}
    return TracerSet(position, velocity, box, weight, provenance)


def tracer_snapshot(tracers):
    """The tracers as a :class:`~bullseye.sim.snapshot.Snapshot`, for the stages that read one.

    The background (a, Omega_m, Omega_Lambda, h) and the parent's particle grid
    (``n_side``: the slices' default mesh) come from the provenance; ids count the
    tracers from 0. Weights are not carried (the slices paint equal masses).
    """
    p = tracers.provenance
    missing = [k for k in ("scale_factor", "omega_m", "omega_lambda", "h") if k not in p]
    if missing:
        raise BullseyeError(f"tracers lack the parent snapshot's {', '.join(missing)}")
    attrs = {"tracer_kind": p.get("kind", "unknown")}
    if p.get("parent_n_side") is not None:
        attrs["n_side"] = int(p["parent_n_side"])
    return Snapshot(
        box_size=float(tracers.box_size),
        scale_factor=float(p["scale_factor"]),
        omega_m=float(p["omega_m"]),
        omega_lambda=float(p["omega_lambda"]),
        h=float(p["h"]),
        position=np.asarray(tracers.position, dtype=np.float32),
        velocity=np.asarray(tracers.velocity, dtype=np.float32),
        id=np.arange(tracers.n_tracers, dtype=np.uint64),
        source="bullseye",
        attrs=attrs,
    )


def is_tracer_file(path):
    """True when ``path`` is a tracer file (its ``format`` attribute), False otherwise."""
    try:
        with h5py.File(path, "r") as f:
            return attribute_value(f.attrs.get("format", "")) == FORMAT
    except OSError:
        return False


def read_points(path, load_initial_conditions=False):
    """A snapshot file, or a tracer file as the snapshot of its tracers
    (:func:`tracer_snapshot`): what the stages that take either read."""
    if is_tracer_file(path):
        return tracer_snapshot(read_tracers(path))
    return read_snapshot(path, load_initial_conditions=load_initial_conditions)
