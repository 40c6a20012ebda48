"""The slice set and its file: :class:`SliceSet` (smoothed density slices of one box in one space
and geometry) and its HDF5 layout (:func:`write_slices`, :func:`read_slices`; docs/fields.md).

Apart from the slicing itself (:mod:`.slices`, whose FFTs bring scipy.fft), so that reading a
slice file, or a setup that names one, costs no FFT import.
"""

from dataclasses import dataclass

import h5py
import numpy as np

from .._errors import BullseyeError
from .._io import HDF5_WRITE, atomic_path, attribute_value, create_checked, open_hdf5, read_dataset
from .._version import __version__
from .geometry import (
    Geometry,
    PlaneParallel,
    as_geometry,
    geometry_from_attributes,
    whole_cells,
)


@dataclass
class SliceSet:
    """Smoothed density slices of one box in one space and geometry.

    Attributes
    ----------
    slices : (n_slices, n, n) float32
        Smoothed density contrast (dimensionless).
    correlation_length : (n_slices,) float64
        r0 of each unsmoothed slice, Mpc/h.
    smoothing_length : (n_slices,) float64
        Gaussian lambda = smoothing_fraction * r0 used on each slice, Mpc/h.
    plane_index : (n_slices,) int64
        First mesh plane of each slice along ``plane_axis``.
    space : str
        ``"real"`` or ``"redshift"``.
    line_of_sight_axis : str
        ``"x"``, ``"y"`` or ``"z"``: the redshift direction, or the axis that
        plays it in real space (``geometry.line_of_sight``).
    plane_axis : str
        Axis normal to the slices (``geometry.slice_planes(space)``).
    line_of_sight_array_axis : int
        0 or 1: the array axis of each slice along the line of sight.
    cell_size : float
        Mpc/h.
    stride, thickness : int, int or float
        Planes between kept slices; cells averaged per slice (``extract_slices``).
    smoothing_fraction, extra_smoothing : float
        lambda / r0; Mpc/h added to it in quadrature (0: the paper's lambda).
    biased : bool
        Built from tagged particles only.
    source : str
        Path of the snapshot the slices come from.
    correlation_length_fallback : (n_slices,) bool or None
        True where the slice's xi never reached 1 (variance below 1) and it
        was given the median r0 of the set's other slices.
    correlation_length_below_cell : (n_slices,) bool or None
        True where r0 is below one cell, so that the smoothing is a sub-cell
        Gaussian (nearly the raw CIC mesh; docs/fields.md). None for sets
        read from files written before this flag.
    geometry : Geometry
        How the slices were cut and which lines cross them
        (:mod:`bullseye.fields.geometry`); default the plane-parallel geometry along
        ``line_of_sight_axis``.
    """

    slices: np.ndarray
    correlation_length: np.ndarray
    smoothing_length: np.ndarray
    plane_index: np.ndarray
    space: str
    line_of_sight_axis: str
    plane_axis: str
    line_of_sight_array_axis: int
    cell_size: float
    stride: int = 4
    thickness: int | float = 1
    smoothing_fraction: float = 0.5
    extra_smoothing: float = 0.0
    biased: bool = False
    source: str = ""
    correlation_length_fallback: np.ndarray | None = None
    correlation_length_below_cell: np.ndarray | None = None
    geometry: Geometry | None = None

    def __post_init__(self):
        if self.geometry is None:
            self.geometry = as_geometry(self.line_of_sight_axis)

    @property
    def n_slices(self):
        return len(self.slices)

    def line_families(self, stride=4, offset=None):
        """The lines the path statistics sample on these slices (:meth:`Geometry.line_families`).

        Parameters
        ----------
        stride : int
            Cells between neighbouring lines (the paper's 4).
        offset : int or None
            First line, in [0, stride); None (the default) is ``stride // 2``, half a stride
            off the planes (docs/science.md section 4.1).

        Returns
        -------
        dict
            ``{"line_of_sight": LineFamily, "transverse": LineFamily}``.
        """
        return self.geometry.line_families(self.space, stride, offset)


_DATASETS = {
    "slices": "smoothed density contrast, dimensionless",
    "correlation_length": "Mpc/h",
    "smoothing_length": "Mpc/h",
    "plane_index": "mesh plane along plane_axis",
}
#: Optional per-slice flags of the file (absent from older files), and their meaning.
_FLAGS = {
    "correlation_length_fallback": "xi never reached 1: r0 is the median of the set's other slices",
    "correlation_length_below_cell": "r0 below one cell: the Gaussian lambda is under "
    "smoothing_fraction of a cell, nearly the raw CIC mesh",
}
_ATTRIBUTES = (
    "space",
    "line_of_sight_axis",
    "plane_axis",
    "line_of_sight_array_axis",
    "cell_size",
    "stride",
    "thickness",
    "smoothing_fraction",
    "biased",
)


def write_slices(path, sliceset):
    """Write a :class:`SliceSet` to HDF5 atomically (temporary name, then rename)."""
    s = sliceset
    with atomic_path(path) as tmp, h5py.File(tmp, "w", **HDF5_WRITE) as f:
        data = {
            "slices": np.asarray(s.slices, dtype=np.float32),
            "correlation_length": np.asarray(s.correlation_length, dtype=np.float64),
            "smoothing_length": np.asarray(s.smoothing_length, dtype=np.float64),
            "plane_index": np.asarray(s.plane_index, dtype=np.int64),
        }
        for name, units in _DATASETS.items():
            create_checked(f, name, data[name]).attrs["units"] = units
        for name, meaning in _FLAGS.items():
            if getattr(s, name) is not None:
                flag = np.asarray(getattr(s, name), dtype=bool)
                create_checked(f, name, flag).attrs["meaning"] = meaning
        if s.correlation_length_below_cell is not None:
            below = np.count_nonzero(s.correlation_length_below_cell)
            f.attrs["n_slices_r0_below_cell"] = int(below)
        f.attrs["space"] = s.space
        f.attrs["line_of_sight_axis"] = s.line_of_sight_axis
        f.attrs["plane_axis"] = s.plane_axis
        f.attrs["line_of_sight_array_axis"] = int(s.line_of_sight_array_axis)
        f.attrs["cell_size"] = float(s.cell_size)
        f.attrs["cell_size_units"] = "Mpc/h"
        f.attrs["stride"] = int(s.stride)
        f.attrs["thickness"] = whole_cells(s.thickness)
        f.attrs["thickness_units"] = "cells"
        if s.extra_smoothing > 0:  # files of the paper's setup stay as they were
            f.attrs["extra_smoothing_mpc_h"] = float(s.extra_smoothing)
        f.attrs["smoothing_fraction"] = float(s.smoothing_fraction)
        f.attrs["biased"] = bool(s.biased)
        f.attrs["source"] = str(s.source)
        for name, value in s.geometry.attributes().items():
            f.attrs[name] = value
        f.attrs["bullseye_version"] = __version__


def _file_geometry(path, geometry_attrs, attrs):
    """The geometry of a slice file, checked against its planes and line of sight.

    ``geometry_attrs`` are the file's ``geometry*`` attributes; a file without them (written
    before geometries were recorded) is plane-parallel along its ``line_of_sight_axis``.
    """
    try:
        if geometry_attrs:
            geometry = geometry_from_attributes(geometry_attrs)
        else:
            geometry = as_geometry(attrs["line_of_sight_axis"])
    except BullseyeError as exc:
        raise BullseyeError(f"{path}: {exc}") from None
    if geometry.line_of_sight != attrs["line_of_sight_axis"]:
        raise BullseyeError(
            f"{path}: line_of_sight_axis {attrs['line_of_sight_axis']!r} does not fit "
            f"the {geometry.kind} geometry along {geometry.line_of_sight!r}"
        )
    expected = geometry.slice_planes(attrs["space"])
    recorded = (attrs["plane_axis"], int(attrs["line_of_sight_array_axis"]))
    if recorded != expected and _old_real_planes(geometry, attrs["space"], recorded):
        raise BullseyeError(
            f"{path}: real-space slices on the planes of bullseye 0.4 and earlier (plane_axis "
            f"{attrs['plane_axis']!r} for line of sight {attrs['line_of_sight_axis']!r}, now "
            f"{expected[0]!r}: docs/science.md section 3.2); make them again"
        )
    if recorded != expected:
        raise BullseyeError(
            f"{path}: plane_axis {attrs['plane_axis']!r} and line_of_sight_array_axis "
            f"{attrs['line_of_sight_array_axis']} do not fit line of sight "
            f"{attrs['line_of_sight_axis']!r} (expected {expected[0]!r}, {expected[1]})"
        )
    return geometry


def _old_real_planes(geometry, space, recorded):
    """True for real-space planes as bullseye 0.4 and earlier cut them: the redshift-space
    planes of the same line of sight (real x and real y both on constant-z planes)."""
    return (
        space == "real"
        and isinstance(geometry, PlaneParallel)
        and recorded == geometry.slice_planes("redshift")
    )


def read_slices(path):
    """Read and validate a slice file written by :func:`write_slices`.

    Raises :class:`BullseyeError` (one line, naming the file) for a missing
    file, a missing dataset or attribute, inconsistent shapes, NaNs, an unknown
    geometry or planes that do not match the geometry and line of sight (among them the
    real-space planes of bullseye 0.4 and earlier, named as such). The format is unchanged:
    redshift-space files and real-space files along x of earlier versions read as before.
    """
    with open_hdf5(path, "an HDF5 slice file") as f:
        missing = [k for k in _DATASETS if k not in f]
        missing += [k for k in _ATTRIBUTES if k not in f.attrs]
        if missing:
            raise BullseyeError(f"{path}: not a slice file, missing {', '.join(missing)}")
        data = {k: read_dataset(f, k, path) for k in _DATASETS}
        attrs = {k: attribute_value(f.attrs[k]) for k in _ATTRIBUTES}
        source = attribute_value(f.attrs.get("source", ""))
        extra_smoothing = float(attribute_value(f.attrs.get("extra_smoothing_mpc_h", 0.0)))
        flags = {
            name: read_dataset(f, name, path).astype(bool) if name in f else None for name in _FLAGS
        }
        geometry_attrs = {
            k: attribute_value(v) for k, v in f.attrs.items() if k.startswith("geometry")
        }
    slices = data["slices"]
    if slices.ndim != 3 or slices.shape[1] != slices.shape[2] or len(slices) == 0:
        raise BullseyeError(f"{path}: slices must be (n_slices, n, n), got {slices.shape}")
    m = len(slices)
    for name in ("correlation_length", "smoothing_length", "plane_index"):
        if data[name].shape != (m,):
            raise BullseyeError(f"{path}: {name} must have {m} entries, got {data[name].shape}")
    for name, flag in flags.items():
        if flag is not None and flag.shape != (m,):
            raise BullseyeError(f"{path}: {name} must have {m} entries, got {flag.shape}")
    for name in ("slices", "correlation_length", "smoothing_length"):
        if not np.all(np.isfinite(data[name])):
            raise BullseyeError(f"{path}: {name} contains NaN or infinite values")
    if attrs["space"] not in ("real", "redshift"):
        raise BullseyeError(f"{path}: space must be real or redshift, got {attrs['space']!r}")
    geometry = _file_geometry(path, geometry_attrs, attrs)
    if not float(attrs["cell_size"]) > 0:
        raise BullseyeError(f"{path}: cell_size must be positive, got {attrs['cell_size']}")
    return SliceSet(
        slices=slices.astype(np.float32, copy=False),
        correlation_length=data["correlation_length"].astype(np.float64),
        smoothing_length=data["smoothing_length"].astype(np.float64),
        plane_index=data["plane_index"].astype(np.int64),
        space=attrs["space"],
        line_of_sight_axis=attrs["line_of_sight_axis"],
        plane_axis=attrs["plane_axis"],
        line_of_sight_array_axis=int(attrs["line_of_sight_array_axis"]),
        cell_size=float(attrs["cell_size"]),
        stride=int(attrs["stride"]),
        thickness=whole_cells(attrs["thickness"]),
        smoothing_fraction=float(attrs["smoothing_fraction"]),
        extra_smoothing=extra_smoothing,
        biased=bool(attrs["biased"]),
        source=str(source),
        **flags,
        geometry=geometry,
    )
