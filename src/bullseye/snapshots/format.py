"""The snapshot: bullseye's one HDF5 particle format (docs/snapshot-format.md).

This module is the one place that knows the format. Everything that reads or
writes particles goes through :func:`read_snapshot` and :func:`write_snapshot`.
"""

import h5py
import numpy as np

from .._errors import BullseyeError
from .._io import HDF5_WRITE, atomic_path, attribute_value, create_checked, open_hdf5, read_dataset
from .._version import __version__
from ..sim.snapshot import Snapshot, wrap_positions

#: Root attributes every snapshot carries, with their units.
REQUIRED_ATTRIBUTES = {
    "box_size": "Mpc/h, comoving",
    "scale_factor": "dimensionless, a = 1 today",
    "omega_m": "matter density today",
    "omega_lambda": "cosmological-constant density today",
    "h": "H0 / (100 km/s/Mpc)",
    "source": "bullseye, or the format it was imported from",
    "bullseye_version": "version that wrote the file",
}

#: Root attributes of bullseye's own runs.
RUN_ATTRIBUTES = (
    "sigma8",
    "gamma",
    "n_s",
    "n_side",
    "seed",
    "a_start",
    "steps",
    "mesh_factor",
    "lpt_order",
    "backend",
    "a_end",  # only where the run stopped before a = 1
)


#: The ``units`` attribute of ``particles/id`` (0.3.0 files lack it and read the same).
ID_UNITS = "dimensionless particle id"


def create_layout(
    f, *, box_size, scale_factor, omega_m, omega_lambda, h, source, attrs, n_particles
):
    """Lay out an open, empty HDF5 file as a snapshot of ``n_particles`` particles.

    Writes the root attributes and creates the particle datasets (with their
    unit attributes) for the caller to fill, whole or chunk by chunk (the
    importers stream particles this way). Returns the ``position``,
    ``velocity`` and ``id`` datasets. Each is stored with a fletcher32 checksum per
    chunk (since 0.9), which :func:`read_snapshot` checks.
    """
    f.attrs["box_size"] = float(box_size)
    f.attrs["scale_factor"] = float(scale_factor)
    f.attrs["omega_m"] = float(omega_m)
    f.attrs["omega_lambda"] = float(omega_lambda)
    f.attrs["h"] = float(h)
    f.attrs["source"] = source
    f.attrs["bullseye_version"] = __version__
    for key, value in attrs.items():
        f.attrs[key] = value
    g = f.create_group("particles")
    position = create_checked(g, "position", shape=(n_particles, 3), dtype=np.float32)
    position.attrs["units"] = "Mpc/h, comoving"
    velocity = create_checked(g, "velocity", shape=(n_particles, 3), dtype=np.float32)
    velocity.attrs["units"] = "km/s, peculiar (a dx/dt)"
    ids = create_checked(g, "id", shape=(n_particles,), dtype=np.uint64)
    ids.attrs["units"] = ID_UNITS
    return position, velocity, ids


def write_linear_field(f, delta_linear):
    """Store ``ic/delta_linear`` (float32, linear density contrast at a = 1)."""
    d = create_checked(f.create_group("ic"), "delta_linear", delta_linear, dtype=np.float32)
    d.attrs["units"] = "density contrast, linear theory at a = 1"


def write_snapshot(path, snapshot):
    """Write ``snapshot`` to ``path`` atomically (temporary name, then rename)."""
    position = wrap_positions(
        np.asarray(snapshot.position, dtype=np.float32).copy(), snapshot.box_size
    )
    with atomic_path(path) as tmp, h5py.File(tmp, "w", **HDF5_WRITE) as f:
        dpos, dvel, did = create_layout(
            f,
            box_size=snapshot.box_size,
            scale_factor=snapshot.scale_factor,
            omega_m=snapshot.omega_m,
            omega_lambda=snapshot.omega_lambda,
            h=snapshot.h,
            source=snapshot.source,
            attrs=snapshot.attrs,
            n_particles=snapshot.n_particles,
        )
        dpos[...] = position
        dvel[...] = np.asarray(snapshot.velocity, dtype=np.float32)
        did[...] = np.asarray(snapshot.id, dtype=np.uint64)
        if snapshot.delta_linear is not None:
            write_linear_field(f, snapshot.delta_linear)


def read_snapshot(path, load_initial_conditions=True):
    """Read and validate a snapshot file.

    Raises :class:`BullseyeError` naming the file and the problem for a missing
    file, a missing attribute or dataset, a dataset whose checksum does not match
    (damaged after it was written; files without checksums read as before), wrong
    shapes, NaNs, or positions outside the box by more than float32 rounding.
    """
    with open_hdf5(path, "an HDF5 snapshot") as f:
        missing = [k for k in REQUIRED_ATTRIBUTES if k not in f.attrs]
        if missing:
            raise BullseyeError(f"{path}: missing root attribute(s) {', '.join(missing)}")
        for name in ("particles/position", "particles/velocity", "particles/id"):
            if name not in f:
                raise BullseyeError(f"{path}: missing dataset {name}")
        position = read_dataset(f, "particles/position", path).astype(np.float32, copy=False)
        velocity = read_dataset(f, "particles/velocity", path).astype(np.float32, copy=False)
        ids = read_dataset(f, "particles/id", path).astype(np.uint64, copy=False)
        delta = None
        if load_initial_conditions and "ic/delta_linear" in f:
            delta = read_dataset(f, "ic/delta_linear", path).astype(np.float32, copy=False)
        attrs = {k: attribute_value(v) for k, v in f.attrs.items()}
    n = len(ids)
    if position.shape != (n, 3) or velocity.shape != (n, 3) or ids.ndim != 1:
        raise BullseyeError(
            f"{path}: inconsistent particle shapes: position {position.shape}, "
            f"velocity {velocity.shape}, id {ids.shape}"
        )
    box = float(attrs.pop("box_size"))
    if not box > 0:
        raise BullseyeError(f"{path}: box_size must be positive, got {box}")
    # min and max propagate NaN and keep infinities: one pass each, no temporaries.
    ranges = {name: (arr.min(), arr.max()) if n else (0.0, 0.0)
              for name, arr in (("position", position), ("velocity", velocity))}  # fmt: skip
    for name, (lo, hi) in ranges.items():
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise BullseyeError(f"{path}: particles/{name} contains NaN or infinite values")
    lo, hi = ranges["position"]
    tolerance = np.spacing(np.float32(box))
    if lo < -tolerance or hi >= box + tolerance:
        raise BullseyeError(
            f"{path}: positions outside the box [0, {box}) Mpc/h (range {lo:.6g} to {hi:.6g})"
        )
    if lo < 0 or hi >= np.float32(box):  # values within [0, box) are left as they are
        wrap_positions(position, box)
    if delta is not None:
        if delta.ndim != 3 or len(set(delta.shape)) != 1:
            raise BullseyeError(f"{path}: ic/delta_linear must be a cube, got {delta.shape}")
        if not np.all(np.isfinite(delta)):
            raise BullseyeError(f"{path}: ic/delta_linear contains NaN or infinite values")
    core = {k: attrs.pop(k) for k in ("scale_factor", "omega_m", "omega_lambda", "h")}
    source = str(attrs.pop("source"))
    attrs.pop("bullseye_version", None)
    return Snapshot(
        box_size=box,
        position=position,
        velocity=velocity,
        id=ids,
        delta_linear=delta,
        source=source,
        attrs=attrs,
        **{k: float(v) for k, v in core.items()},
    )
