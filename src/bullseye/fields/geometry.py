"""The geometry of a slice study: how the particles are seen, which planes are cut, which lines
cross each slice.

A :class:`Geometry` is one frozen value carried from the mesh through the slices to the path
statistics, so that nothing downstream assumes a line of sight:

- :meth:`Geometry.positions` maps a snapshot into real or redshift space;
- :meth:`Geometry.slice_planes` names the mesh planes a slice set takes and the array axis
  of each slice along the line of sight (:func:`extract_slices` cuts them);
- :meth:`Geometry.line_families` gives the families of lines the path statistics sample on
  each slice, ``"line_of_sight"`` and ``"transverse"`` (:data:`LINE_FAMILIES`).

Only the paper's distant observer exists today: :class:`PlaneParallel`, the distortion along
one box axis (docs/science.md sections 1 and 3; Thomas et al. 2003, section 2). An observer inside
the box (radial distortions, slabs through the observer, rays and arcs) is another subclass of
:class:`Geometry` and needs no change downstream.

A :class:`LineFamily` samples a 2-D image (optionally with a boolean mask) along its lines and
returns them as :class:`SampledLines`: one contiguous (n_lines, n) array, whether each line is
a closed loop, and which samples the mask keeps. :class:`ArrayLines` is every ``stride``-th
row or column from ``offset`` (default ``stride // 2``), closed loops round the periodic slice.

Planes sit at multiples of the slice stride and lines half a stride off them, so that no line
of cells is sampled by two real-space slice sets (docs/science.md sections 3.2 and 4.1).
:func:`mesh_size` is the mesh the planes are cut from (its cells per side).
"""

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from .._errors import BullseyeError
from .rsd import axis_index, redshift_space

#: Spaces a mesh can be built in.
SPACES = ("real", "redshift")

#: The families of lines of every geometry, in the order the path statistics use them.
LINE_FAMILIES = ("line_of_sight", "transverse")

AXIS_NAMES = "xyz"


def check_space(space):
    """Refuse a space other than ``"real"`` or ``"redshift"`` (one-line :class:`BullseyeError`)."""
    if space not in SPACES:
        raise BullseyeError(f"space must be real or redshift, got {space!r}")


# --- lines across a slice ---------------------------------------------------------


@dataclass(frozen=True)
class SampledLines:
    """A slice's values along a family of lines.

    Attributes
    ----------
    values : (n_lines, n) float64 array, C-contiguous
        The samples of each line, in order along it (units of the image).
    periodic : bool
        True when every line is a closed loop: its last sample neighbours its first (rows of a
        periodic slice). Open lines (rays, arcs of a survey) end at both ends.
    valid : (n_lines, n) bool array or None
        False where a sample lies outside the mask; None when every sample is kept.
    """

    values: np.ndarray
    periodic: bool
    valid: np.ndarray | None = None

    @property
    def n_lines(self):
        return self.values.shape[0]


class LineFamily(ABC):
    """A family of lines across a 2-D slice: what the path statistics sample."""

    @abstractmethod
    def sample(self, image, mask=None):
        """The image's values along every line of the family.

        Parameters
        ----------
        image : (n0, n1) array_like
            The slice.
        mask : (n0, n1) bool array_like, optional
            True where the image is inside the survey; default everywhere.

        Returns
        -------
        SampledLines
        """


def _image_and_mask(image, mask):
    """``image`` as a float64 2-D array, and ``mask`` as a bool array of its shape (or None)."""
    image = np.asarray(image, dtype=np.float64)
    if image.ndim != 2 or image.size == 0:
        raise BullseyeError(f"expected a non-empty 2-D image, got shape {image.shape}")
    if mask is not None:
        mask = np.asarray(mask)
        if mask.dtype != bool or mask.shape != image.shape:
            raise BullseyeError(
                f"mask must be one boolean per cell {image.shape}, got {mask.dtype} {mask.shape}"
            )
    return image, mask


@dataclass(frozen=True)
class ArrayLines(LineFamily):
    """Every ``stride``-th line of cells along one array axis, starting at ``offset``.

    Line ``l`` along ``axis=0`` is ``image[:, offset + l * stride]``, along ``axis=1`` it is
    ``image[offset + l * stride, :]``. The lines wrap round the periodic slice (closed loops).

    Attributes
    ----------
    axis : {0, 1}
        Array axis the lines run along.
    stride : int
        Cells between neighbouring lines (the paper's 4).
    offset : int or None
        Index of the first line, in [0, stride). None (the default) is ``stride // 2``
        (2, 6, 10, ... for the paper's 4): half a stride off the multiples of the stride where
        the slice planes sit, so that a line of cells in the plane normal to one axis is never
        also a line in a plane normal to another (docs/science.md section 4.1). 0 puts the
        lines on the planes' multiples (the lines of bullseye 0.4 and earlier).
    """

    axis: int
    stride: int = 4
    offset: int | None = None

    def __post_init__(self):
        if self.axis not in (0, 1):
            raise BullseyeError(f"axis must be 0 or 1, got {self.axis!r}")
        if int(self.stride) != self.stride or self.stride < 1:
            raise BullseyeError(f"stride must be a positive integer, got {self.stride!r}")
        if self.offset is None:
            object.__setattr__(self, "offset", int(self.stride) // 2)
        if int(self.offset) != self.offset or not 0 <= self.offset < self.stride:
            raise BullseyeError(
                f"offset must be an integer in [0, {self.stride}), got {self.offset}"
            )
        object.__setattr__(self, "axis", int(self.axis))
        object.__setattr__(self, "stride", int(self.stride))
        object.__setattr__(self, "offset", int(self.offset))

    def sample(self, image, mask=None):
        image, mask = _image_and_mask(image, mask)
        across = image.shape[1 - self.axis]
        if self.offset >= across:
            raise BullseyeError(f"offset {self.offset} leaves no line in {across} cells")

        def lines(array):
            picked = slice(self.offset, None, self.stride)
            return np.ascontiguousarray(array[:, picked].T if self.axis == 0 else array[picked])

        return SampledLines(lines(image), True, None if mask is None else lines(mask))


def plane_parallel_lines(line_of_sight_array_axis, stride=4, offset=None):
    """The paper's line families: rows and columns of a slice (docs/science.md section 4).

    Parameters
    ----------
    line_of_sight_array_axis : {0, 1}
        Array axis of the slice along the line of sight.
    stride : int
        Cells between neighbouring lines, as for :class:`ArrayLines`.
    offset : int or None
        The first line, as for :class:`ArrayLines`; None is ``stride // 2``.

    Returns
    -------
    dict
        ``{"line_of_sight": ArrayLines, "transverse": ArrayLines}``.
    """
    if line_of_sight_array_axis not in (0, 1):
        raise BullseyeError(
            f"line_of_sight_array_axis must be 0 or 1, got {line_of_sight_array_axis!r}"
        )
    return {
        "line_of_sight": ArrayLines(line_of_sight_array_axis, stride, offset),
        "transverse": ArrayLines(1 - line_of_sight_array_axis, stride, offset),
    }


# --- geometries ---------------------------------------------------------------------


class SlicePlanes(NamedTuple):
    """The mesh planes of a slice set.

    ``plane_axis`` (``"x"``, ``"y"`` or ``"z"``) is normal to the slices; a slice's array
    axes are the other two in x, y, z order; ``line_of_sight_array_axis`` (0 or 1) is the one
    along the line of sight.
    """

    plane_axis: str
    line_of_sight_array_axis: int

    @property
    def array_axes(self):
        """The two axis names of a slice's array axes, in order."""
        return tuple(a for a in AXIS_NAMES if a != self.plane_axis)


class Geometry(ABC):
    """Where the observer is, as the slices and the path statistics need it.

    Subclasses are frozen dataclasses with a unique :attr:`kind`, registered in
    :data:`GEOMETRIES` to be read back from a slice file.
    """

    #: Name of the geometry in files (the ``geometry`` attribute).
    kind: ClassVar[str]

    @property
    @abstractmethod
    def line_of_sight(self):
        """The label recorded as a slice set's ``line_of_sight_axis`` (an axis name)."""

    def positions(self, snapshot, space):
        """Particle positions in real space, or in redshift space as this observer sees them.

        Parameters
        ----------
        snapshot : Snapshot
            The particles.
        space : {"real", "redshift"}
            Which space.

        Returns
        -------
        (N, 3) array
            Comoving positions in Mpc/h, in [0, box_size).
        """
        check_space(space)
        return snapshot.position if space == "real" else self.redshift_positions(snapshot)

    @abstractmethod
    def redshift_positions(self, snapshot):
        """Redshift-space positions (Mpc/h, wrapped into the box) of a snapshot's particles."""

    @abstractmethod
    def slice_planes(self, space):
        """The :class:`SlicePlanes` a slice set takes in ``space``."""

    @abstractmethod
    def line_families(self, space, stride=4, offset=None):
        """``{"line_of_sight": LineFamily, "transverse": LineFamily}`` on a slice in ``space``.

        ``stride`` is the spacing of the lines in cells and ``offset`` their start, None for
        ``stride // 2`` (see :class:`ArrayLines`)."""

    @abstractmethod
    def attributes(self):
        """The geometry as HDF5 attributes: ``{"geometry": kind, "geometry_...": ...}``."""

    @classmethod
    @abstractmethod
    def from_attributes(cls, attrs):
        """The geometry back from :meth:`attributes` (a mapping of plain values)."""


@dataclass(frozen=True)
class PlaneParallel(Geometry):
    """The distant observer: redshift-space distortion along one box axis.

    Redshift space is :func:`bullseye.fields.rsd.redshift_space` along ``axis``. Slices
    (docs/science.md section 3.2):

    - redshift space, the paper's planes: line of sight x or y -> planes of constant z, array
      axes (x, y); z -> planes of constant x, array axes (y, z);
    - real space ("256 slices along each direction"): each set takes the planes normal to its
      own axis, the axis that precedes ``axis`` cyclically, so that no plane is in two sets:
      x -> planes of constant z, array axes (x, y); y -> constant x, (y, z); z -> constant y,
      (x, z). In the plane normal to d the in-plane axis that follows d (x -> y -> z -> x)
      plays the line of sight. (Sharing the constant-z planes between real x and real y, as
      bullseye 0.4 did, makes mirror pairs: r_y = 1 / r_x and delta_phi_y = -delta_phi_x.)

    The lines are every ``stride``-th row and column, half a stride off the planes
    (:func:`plane_parallel_lines`).

    Attributes
    ----------
    axis : {"x", "y", "z"}
        The line of sight (0, 1, 2 and upper case are accepted and stored as the name).
    """

    axis: str = "z"
    kind: ClassVar[str] = "plane-parallel"

    def __post_init__(self):
        object.__setattr__(self, "axis", AXIS_NAMES[axis_index(self.axis)])

    @property
    def line_of_sight(self):
        return self.axis

    def redshift_positions(self, snapshot):
        return redshift_space(
            snapshot.position,
            snapshot.velocity,
            self.axis,
            snapshot.scale_factor,
            snapshot.cosmology(),
            snapshot.box_size,
        )

    def slice_planes(self, space):
        check_space(space)
        if space == "redshift":
            # The paper's planes: constant z unless the line of sight is z.
            normal = "x" if self.axis == "z" else "z"
        else:
            # The planes normal to the axis before this one (x -> z, y -> x, z -> y): one
            # family of planes per set, so that no real-space plane is in two sets.
            normal = AXIS_NAMES[(AXIS_NAMES.index(self.axis) - 1) % 3]
        array_axes = [a for a in AXIS_NAMES if a != normal]
        return SlicePlanes(normal, array_axes.index(self.axis))

    def line_families(self, space, stride=4, offset=None):
        return plane_parallel_lines(
            self.slice_planes(space).line_of_sight_array_axis, stride, offset
        )

    def attributes(self):
        return {"geometry": self.kind, "geometry_axis": self.axis}

    @classmethod
    def from_attributes(cls, attrs):
        if "geometry_axis" not in attrs:
            raise BullseyeError("plane-parallel geometry without its geometry_axis attribute")
        return cls(str(attrs["geometry_axis"]))


#: Geometries that a slice file can name, by :attr:`Geometry.kind`.
GEOMETRIES = {PlaneParallel.kind: PlaneParallel}


def as_geometry(geometry):
    """A :class:`Geometry` as it is, or an axis name as :class:`PlaneParallel` along it."""
    return geometry if isinstance(geometry, Geometry) else PlaneParallel(geometry)


def geometry_from_attributes(attrs):
    """The geometry named by a file's attributes (see :meth:`Geometry.attributes`).

    Raises :class:`BullseyeError` for an unknown ``geometry`` kind."""
    kind = attrs.get("geometry")
    if kind not in GEOMETRIES:
        known = ", ".join(GEOMETRIES)
        raise BullseyeError(f"unknown geometry {kind!r} (known: {known})")
    return GEOMETRIES[kind].from_attributes(attrs)


# --- cutting the planes -------------------------------------------------------------


def whole_cells(thickness):
    """A slice thickness in cells: an int when whole (as every thickness was before the
    real thicknesses of :mod:`bullseye.fields.slicing_rule`), else a float."""
    return int(thickness) if float(thickness).is_integer() else float(thickness)


def extract_slices(mesh, line_of_sight_axis, stride=4, thickness=1, space="redshift"):
    """Every ``stride``-th plane of a cubic mesh, normal to the slice-plane axis.

    A slice of thickness t starting at plane k is the mean of the t adjacent
    planes k, k+1, ..., k+t-1 (periodic), so t = 1 is one mesh plane. A thickness
    that is not a whole number of cells (:mod:`bullseye.fields.slicing_rule`) adds
    plane k + floor(t) with weight t - floor(t): the mean over a slab of t cells
    from the lower face of plane k, continuous in t.

    Parameters
    ----------
    mesh : (n, n, n) array
        Density contrast.
    line_of_sight_axis : {"x", "y", "z"} or Geometry
        Fixes the planes (:meth:`Geometry.slice_planes`).
    stride : int
        Keep planes 0, stride, 2*stride, ... (the paper keeps every 4th).
    thickness : int or float
        Cells averaged into one slice, at least 1 and at most ``stride``
        would keep slices disjoint (not required).
    space : {"real", "redshift"}
        The space of the slices (the geometry's planes may depend on it).

    Returns
    -------
    slices : (n_slices, n, n) float64 array
        Array axes the two axes other than the plane axis, in x, y, z order: (x, y) for
        planes of constant z, (x, z) for constant y, (y, z) for constant x.
    plane_index : (n_slices,) int array
        First mesh plane of each slice.
    """
    mesh = np.asarray(mesh)
    n = mesh.shape[0]
    if mesh.ndim != 3 or mesh.shape != (n, n, n):
        raise BullseyeError(f"mesh must be a cube, got shape {mesh.shape}")
    stride, cells = int(stride), float(thickness)
    if not 1 <= stride <= n:
        raise BullseyeError(f"stride must lie in [1, {n}] planes, got {stride}")
    if not 1 <= cells <= n:
        raise BullseyeError(f"thickness must lie in [1, {n}] cells, got {thickness}")
    thickness, fraction = int(np.floor(cells)), cells - np.floor(cells)
    normal = AXIS_NAMES.index(as_geometry(line_of_sight_axis).slice_planes(space).plane_axis)
    plane_index = np.arange(0, n, stride)

    def planes(first):
        # (plane, a, b) with a, b in x, y, z order; gathered along the mesh's
        # own axis (planes of constant z are strided: take them all at once)
        if first == 0:  # planes 0, stride, ...: a view, copied once below
            picked = mesh[(slice(None),) * normal + (slice(None, None, stride),)]
        else:
            picked = np.take(mesh, (plane_index + first) % n, axis=normal)
        return np.ascontiguousarray(np.moveaxis(picked, normal, 0), dtype=np.float64)

    slices = planes(0)
    for offset in range(1, thickness):
        slices += planes(offset)
    if fraction > 0:  # a partial last plane; whole thicknesses keep their exact sums
        slices += fraction * planes(thickness)
        slices /= cells
    elif thickness > 1:
        slices /= thickness
    return slices, plane_index


def mesh_size(snapshot, cell_size=None):
    """Cells per side: the run's particle grid, or the nearest to a chosen cell size.

    Parameters
    ----------
    snapshot : Snapshot
        The particles.
    cell_size : float, optional
        Wanted cell side in Mpc/h. The mesh has ``n = round(box / cell_size)``
        cells, so the actual cell is ``box / n``; a request more than 1% away
        from any such cell is refused.

    Returns
    -------
    int
        n, cells per side.
    """
    box = float(snapshot.box_size)
    if cell_size is not None:
        cell_size = float(cell_size)
        if not cell_size > 0 or not cell_size < box:
            raise BullseyeError(f"cell size must lie in (0, {box}) Mpc/h, got {cell_size}")
        n = max(1, round(box / cell_size))
        if abs(box / n - cell_size) > 0.01 * cell_size:
            raise BullseyeError(
                f"cell size {cell_size} Mpc/h does not divide the {box} Mpc/h box; "
                f"nearest is {box / n:.6g} Mpc/h ({n} cells)"
            )
        return n
    if "n_side" in snapshot.attrs:
        return int(snapshot.attrs["n_side"])
    n = round(snapshot.n_particles ** (1 / 3))
    if n**3 != snapshot.n_particles:
        raise BullseyeError(
            f"{snapshot.n_particles} particles are not a cubic grid: choose a cell size (Mpc/h)"
        )
    return n
