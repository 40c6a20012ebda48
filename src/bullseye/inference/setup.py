"""The measurement setup a calibration holds for, and the check that data share it.

The summaries (:mod:`.summaries`) depend on how the boxes were made, sliced and measured,
not only on the cosmology: a calibration is valid only for data of the same
:class:`Setup` (issue 14: "refused with one line naming the difference").
:func:`compare` lists every difference, one line each, naming the quantity and both
values. The tracer number density varies with the tagging, so a setup holds a range:
a calibration's spans its nodes, and the data's must lie inside it.
"""

import dataclasses
import math
from dataclasses import dataclass

import h5py

from .._errors import BullseyeError
from .._io import attribute_value
from ..fields.slice_file import read_slices
from .summaries import summary_filling_factors

#: Relative tolerance of float comparisons.
RTOL = 1e-6
#: The geometry of every study: periodic boxes sliced along each axis in turn.
BOX_GEOMETRY = "box, plane-parallel"
#: The kind of a setup that records none: every calibration before the kind was recorded
#: was made on Lagrangian tags.
LEGACY_TRACER_KIND = "lagrangian"
#: Calibration kind -> the data kinds it takes besides its own.
ALSO_ACCEPTS = {"lagrangian": ("particles",)}


@dataclass(frozen=True)
class Setup:
    """What the summaries of a box depend on besides its cosmology.

    Attributes
    ----------
    geometry : str
        :data:`BOX_GEOMETRY`.
    axes : tuple of str
        Lines of sight (``x``, ``y``, ``z``).
    cell_size : float
        Slice mesh cell, Mpc/h.
    box_size : float
        Box side, Mpc/h.
    n_side : int or None
        Particles per side of the simulation (None: not a lattice).
    slice_side : float
        Side of a slice, Mpc/h (the box side for box slices).
    smoothing_fraction : float
        Gaussian smoothing length over the slice's correlation length (lambda / r0).
    thickness : int
        Slice thickness, cells.
    stride : int
        Keep every ``stride``-th mesh plane.
    path_stride : int or None
        Cells between the lines the paths run along (None: unknown, slice files).
    filling_factors : tuple of float
        Of the path ratios (dimensionless).
    spaces : tuple of str
        ``real`` and/or ``redshift``.
    pm_steps : int or None
        Kick-drift-kick steps of the PM runs (None: not known, e.g. imported snapshots).
    a_start : float or None
        Scale factor of the initial conditions.
    scale_factor : float or None
        The boxes' epoch, a (1: today; a run's ``[simulation] a_end``, a snapshot's own).
    spectrum : str or None
        ``bbks``, ``power_table`` or ``transfer_table``.
    gamma : float or None
        BBKS shape, h/Mpc.
    n_s : float or None
        Primordial index.
    background : str or None
        ``flat`` (Omega_Lambda = 1 - Omega_m) or ``open`` (Omega_Lambda = 0; Omega_m = 1
        is flat), ``curved`` otherwise.
    tracer_density : tuple of float or None
        (lowest, highest) tracers per (Mpc/h)^3.
    tracer_kind : str or None
        The tracers' kind (:data:`bullseye.tracers.registry.KINDS`); None is
        ``lagrangian`` (:data:`LEGACY_TRACER_KIND`: setups that predate the kind).
    """

    geometry: str = BOX_GEOMETRY
    axes: tuple = ("x", "y", "z")
    cell_size: float = 1.333
    box_size: float = 170.667
    n_side: int | None = 128
    slice_side: float = 170.667
    smoothing_fraction: float = 0.5
    thickness: int = 1
    stride: int = 4
    path_stride: int | None = 4
    filling_factors: tuple = (0.05, 0.1, 0.15, 0.2)
    spaces: tuple = ("redshift",)
    pm_steps: int | None = 30
    a_start: float | None = 0.05
    scale_factor: float | None = 1.0
    spectrum: str | None = "bbks"
    gamma: float | None = 0.225
    n_s: float | None = 1.0
    background: str | None = "flat"
    tracer_density: tuple | None = None
    tracer_kind: str | None = None

    def to_dict(self):
        """Plain JSON-able dict (lists for tuples)."""
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, data):
        """The setup of :meth:`to_dict`; unknown keys are an error."""
        known = {f.name for f in dataclasses.fields(cls)}
        extra = sorted(set(data) - known)
        if extra:
            raise BullseyeError(f"setup: unknown key(s) {', '.join(extra)}")
        values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**values)

    def with_tracer_density(self, values):
        """This setup with the range of ``values`` (tracers per (Mpc/h)^3, NaN ignored)."""
        finite = [float(v) for v in values if math.isfinite(v)]
        span = (min(finite), max(finite)) if finite else None
        return dataclasses.replace(self, tracer_density=span)


def background_of(omega_m, omega_lambda):
    """``flat``, ``open`` or ``curved`` (Omega_m + Omega_Lambda = 1 is flat)."""
    if abs(omega_m + omega_lambda - 1.0) < 1e-9:
        return "flat"
    return "open" if omega_lambda == 0 else "curved"


def _snapshot_attributes(path):
    """Root attributes of a snapshot file (no particles read)."""
    try:
        with h5py.File(path, "r") as f:
            return {k: attribute_value(v) for k, v in f.attrs.items()}
    except OSError as exc:
        raise BullseyeError(f"{path}: not an HDF5 snapshot ({exc})") from None


def setup_of(config, model, tracer_density=None):
    """The setup of one model of a study.

    Parameters
    ----------
    config : RunConfig
    model : str
        A model's name.
    tracer_density : sequence of float, optional
        Its tracers per (Mpc/h)^3 (e.g. each realization's); their range is recorded.

    Returns
    -------
    Setup
    """
    m = config.model(model)
    own = m.particles
    sl = config.slices_of(model)
    sim = config.simulation
    if own.source == "simulate":
        box, n_side = float(sim.box_size), int(sim.n_side)
        steps, a_start, epoch = int(sim.steps), float(sim.a_start), float(sim.a_end)
        spectrum, background = own.spectrum, background_of(own.omega_m, own.omega_lambda)
        gamma = own.gamma if own.spectrum == "bbks" else None
        n_s = own.n_s if own.spectrum != "power_table" else None
    else:  # snapshot files: what their attributes say (the first file)
        attrs = _snapshot_attributes(own.snapshots[0])
        box = float(attrs["box_size"])
        n_side = int(attrs["n_side"]) if "n_side" in attrs else None
        steps = int(attrs["steps"]) if "steps" in attrs else None
        a_start = float(attrs["a_start"]) if "a_start" in attrs else None
        epoch = float(attrs["scale_factor"]) if "scale_factor" in attrs else None
        # bullseye's runs write gamma and n_s always and the spectrum only when it is not
        # BBKS's (sim.pm): a gamma beside spectrum = camb_planck18 is no BBKS shape
        spectrum = attrs.get("spectrum", "bbks" if "gamma" in attrs else None)
        spectrum = None if spectrum is None else str(spectrum)
        gamma = float(attrs["gamma"]) if spectrum == "bbks" and "gamma" in attrs else None
        n_s = float(attrs["n_s"]) if "n_s" in attrs and spectrum != "power_table" else None
        background = background_of(float(attrs["omega_m"]), float(attrs["omega_lambda"]))
    cell = sl.cell_size if sl.cell_size is not None else box / (n_side or 1)
    if sl.cell_size is None and n_side is None:
        raise BullseyeError(f"model {model}: set slices.cell_size (its snapshots are no lattice)")
    setup = Setup(
        axes=tuple(sl.axes),
        cell_size=float(box / round(box / cell)),  # the actual cell (fields.mesh.mesh_size)
        box_size=box,
        n_side=n_side,
        slice_side=box,
        smoothing_fraction=float(sl.smoothing_fraction),
        thickness=int(sl.thickness),
        stride=int(sl.stride),
        path_stride=int(config.statistics.path_stride),
        filling_factors=tuple(float(p) for p in summary_filling_factors(config)),
        spaces=tuple(sl.spaces),
        pm_steps=steps,
        a_start=a_start,
        scale_factor=epoch,
        spectrum=spectrum,
        gamma=gamma,
        n_s=n_s,
        background=background,
    )
    setup = dataclasses.replace(setup, tracer_kind=_tracer_kind(m))
    return setup if tracer_density is None else setup.with_tracer_density(tracer_density)


def _tracer_kind(model):
    """The tracer kind of a study's model: its tracers', ``lagrangian`` for a tag, the
    kind a tracer snapshot records (``tracer_kind``), else ``particles``."""
    root = model.root
    if root.source == "tag":
        return "lagrangian"
    if root.source == "tracers":
        return root.tracers.kind
    if root.source == "snapshots":
        return str(_snapshot_attributes(root.snapshots[0]).get("tracer_kind", "particles"))
    return "particles"


def setup_of_slices(paths, path_stride=None, filling_factors=(0.05, 0.1, 0.15, 0.2)):
    """The setup slice files share (what a slice file records; the rest None).

    One-line error naming the file whose slicing differs from the first's.
    """
    first, axes = None, []
    for path in paths:
        s = read_slices(path)
        n = s.slices.shape[1]
        values = (s.cell_size, n * s.cell_size, s.smoothing_fraction, s.thickness, s.stride)
        if first is None:
            first = values
        elif any(not _same(a, b) for a, b in zip(values, first, strict=True)):
            raise BullseyeError(
                f"{path}: sliced differently from {paths[0]} (cell, side, smoothing fraction, "
                f"thickness, stride {values} against {first})"
            )
        if s.line_of_sight_axis not in axes:
            axes.append(s.line_of_sight_axis)
    if first is None:
        raise BullseyeError("no slice files given")
    cell, side, smoothing, thickness, stride = first
    return Setup(
        axes=tuple(sorted(axes)),
        cell_size=float(cell),
        box_size=float(side),
        n_side=None,
        slice_side=float(side),
        smoothing_fraction=float(smoothing),
        thickness=int(thickness),
        stride=int(stride),
        path_stride=path_stride,
        filling_factors=tuple(float(p) for p in filling_factors),
        spaces=("redshift",),
        pm_steps=None,
        a_start=None,
        scale_factor=None,
        spectrum=None,
        gamma=None,
        n_s=None,
        background=None,
    )


def _same(a, b):
    if isinstance(a, float) or isinstance(b, float):
        return math.isclose(float(a), float(b), rel_tol=RTOL, abs_tol=0.0)
    return a == b


#: Quantity -> (words of the message, unit) in the order of the messages.
_QUANTITIES = {
    "geometry": ("geometry", ""),
    "cell_size": ("cell size", " Mpc/h"),
    "box_size": ("box side", " Mpc/h"),
    "n_side": ("particles per side", ""),
    "slice_side": ("slice side", " Mpc/h"),
    "smoothing_fraction": ("smoothing fraction (lambda / r0)", ""),
    "thickness": ("slice thickness", " cells"),
    "stride": ("plane stride", " planes"),
    "path_stride": ("path stride", " cells"),
    "pm_steps": ("PM steps", ""),
    "a_start": ("a_start", ""),
    "scale_factor": ("epoch a of the boxes", ""),
    "spectrum": ("spectrum", ""),
    "gamma": ("spectrum shape Gamma", " h/Mpc"),
    "n_s": ("spectral index n_s", ""),
    "background": ("background", ""),
}


def _text(value, unit=""):
    if value is None:
        return "unknown"
    if isinstance(value, float):
        return f"{value:.8g}{unit}"
    if isinstance(value, tuple | list):
        return ", ".join(_text(v) for v in value) + unit
    return f"{value}{unit}"


def compare(calibration_setup, data_setup, unknown="refuse", tracer_kind=True):
    """Every way the data's setup differs from the calibration's, one line each.

    Floats are equal within :data:`RTOL` (relative). The data must have the calibration's
    lines of sight, spaces and filling factors (they may have more: the summaries use
    only those), and a tracer density inside the calibration's range.

    Parameters
    ----------
    calibration_setup, data_setup : Setup
    unknown : {"refuse", "skip"}
        What a quantity the data do not record (None, e.g. the PM steps of slice files)
        gives: a difference, or nothing.
    tracer_kind : bool
        Compare the tracer kinds (module docstring). False only for a study that
        estimates other kinds on purpose (the robustness study's bias models).

    Returns
    -------
    list of str
        Empty when the calibration applies, e.g. ``["box side: data 341.333 Mpc/h,
        calibration 170.667 Mpc/h"]``.
    """
    if unknown not in ("refuse", "skip"):
        raise BullseyeError(f"unknown must be refuse or skip, got {unknown!r}")
    cal, data = calibration_setup, data_setup
    lines = []
    for name, (words, unit) in _QUANTITIES.items():
        c, d = getattr(cal, name), getattr(data, name)
        if d is None and unknown == "skip":
            continue
        if (c is None) != (d is None) or (c is not None and not _same(c, d)):
            lines.append(f"{words}: data {_text(d, unit)}, calibration {_text(c, unit)}")
    for name, words in (("axes", "lines of sight"), ("spaces", "spaces")):
        missing = [v for v in getattr(cal, name) if v not in getattr(data, name)]
        if missing:
            lines.append(
                f"{words}: data {_text(getattr(data, name))}, calibration "
                f"{_text(getattr(cal, name))}"
            )
    missing = [p for p in cal.filling_factors if not any(_same(p, q) for q in data.filling_factors)]
    if missing:
        lines.append(
            f"filling factors: data {_text(data.filling_factors)}, calibration "
            f"{_text(cal.filling_factors)}"
        )
    lines.extend(_density_difference(cal.tracer_density, data.tracer_density, unknown))
    if tracer_kind:
        lines.extend(_kind_difference(cal.tracer_kind, data.tracer_kind, unknown))
    return lines


def common_tracer_kind(kinds):
    """The kind a calibration on nodes of these kinds records, or a one-line error.

    Lagrangian tags and all particles (their nu -> -infinity limit) make one family,
    recorded as ``lagrangian`` when a node is tagged; any other kind must be the only one.
    """
    found = {k or LEGACY_TRACER_KIND for k in kinds}
    if len(found) == 1:
        return found.pop()
    if found <= {"lagrangian", *ALSO_ACCEPTS["lagrangian"]}:
        return "lagrangian"
    raise BullseyeError(f"the nodes' tracer kinds differ: {', '.join(sorted(found))}")


def _kind_difference(cal, data, unknown):
    """The tracer-kind line of :func:`compare` (empty when the calibration takes the kind)."""
    if data is None and unknown == "skip":
        return []
    cal, data = cal or LEGACY_TRACER_KIND, data or LEGACY_TRACER_KIND
    if data == cal or data in ALSO_ACCEPTS.get(cal, ()):
        return []
    return [f"tracer kind: data {data}, calibration {cal}"]


def _density_difference(cal, data, unknown):
    """The tracer-density line of :func:`compare` (empty when the data lie in range)."""
    unit = " per (Mpc/h)^3"
    if data is None:
        return [] if unknown == "skip" or cal is None else [
            f"tracer density: data unknown, calibration {_text(cal[0])} to {_text(cal[1])}{unit}"
        ]  # fmt: skip
    if cal is None:
        return [
            f"tracer density: data {_text(data[0])} to {_text(data[1])}{unit}, calibration unknown"
        ]
    lo, hi = cal
    inside = all(lo * (1 - RTOL) <= v <= hi * (1 + RTOL) for v in data)
    if inside:
        return []
    shown = _text(data[0]) if _same(data[0], data[1]) else f"{_text(data[0])} to {_text(data[1])}"
    return [f"tracer density: data {shown}{unit}, calibration {_text(lo)} to {_text(hi)}{unit}"]
