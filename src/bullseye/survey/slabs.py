"""Planar slabs through the observer, their wedges on a 2-D grid, and smoothing that respects
the survey mask (docs/survey.md).

A slab is the set of points within ``thickness / 2`` (comoving Mpc/h, default the paper's
1.333 Mpc/h, one cell of its mesh) of a plane through the observer, given by the plane's
unit normal. Its galaxies are projected onto the plane: 2-D coordinates (u, v) along two
in-plane unit vectors, the observer at the origin, u towards the middle of the footprint (the
"radial" direction of the wedge) and v across it. The survey cuts a wedge out of the plane:
the cells whose centres lie inside the footprint and the distance range. The slabs of
:func:`survey_slabs` are tilted about the footprint's east direction at its centre, so that
for a strip near the equator they run close to constant Dec.

The density on the grid is the galaxies' cloud-in-cell counts over the counts the selection
expects (the mean density n(r) times the cell's volume, inside the wedge): delta = G / E - 1.
Smoothing respects the mask (:func:`masked_smooth`): the Gaussian-smoothed G over the
Gaussian-smoothed E, so that cells near the edge average only over the survey and a field
that is constant inside the mask stays that constant up to the edge.
"""

from dataclasses import dataclass

import numpy as np

from .._errors import BullseyeError
from .sky import radec_from_cartesian, unit_vectors

#: The paper's slice thickness, one cell of its 256^3 mesh in a 341.333 Mpc/h box (Mpc/h).
PAPER_THICKNESS = 341.333 / 256

#: Slab profiles (:class:`Slab`).
SLAB_PROFILES = ("top-hat", "cic")


@dataclass(frozen=True, eq=False)
class Slab:
    """A planar slab through the observer.

    Attributes
    ----------
    normal : (3,) array
        Unit normal of the slab's mid-plane (observer frame).
    axis_u : (3,) array
        In-plane unit vector of the 2-D coordinate u (towards the middle of the wedge).
    thickness : float
        Comoving Mpc/h.
    tilt : float
        Angle of the plane from the footprint's central plane, deg (a label).
    profile : {"top-hat", "cic"}
        Weight of a galaxy at distance d (Mpc/h) from the mid-plane: 1 for |d| <= t / 2
        (top-hat), or 1 - |d| / t for |d| < t (cic: the weight a plane of a cloud-in-cell
        mesh of cell t gives it, so that a slab is one plane of the box's mesh). Both have
        the effective thickness t.
    """

    normal: np.ndarray
    axis_u: np.ndarray
    thickness: float = PAPER_THICKNESS
    tilt: float = 0.0
    profile: str = "top-hat"

    def __post_init__(self):
        normal = np.asarray(self.normal, dtype=np.float64)
        axis_u = np.asarray(self.axis_u, dtype=np.float64)
        if normal.shape != (3,) or not np.linalg.norm(normal) > 0:
            raise BullseyeError(f"a slab normal must be a non-zero 3-vector, got {self.normal}")
        normal = normal / np.linalg.norm(normal)
        axis_u = axis_u - normal * (axis_u @ normal)  # in the plane
        if not np.linalg.norm(axis_u) > 1e-12:
            raise BullseyeError("the slab's u axis lies along its normal")
        if not self.thickness > 0:
            raise BullseyeError(f"slab thickness must be positive, got {self.thickness} Mpc/h")
        if self.profile not in SLAB_PROFILES:
            raise BullseyeError(f"slab profile must be top-hat or cic, got {self.profile!r}")
        object.__setattr__(self, "normal", normal)
        object.__setattr__(self, "axis_u", axis_u / np.linalg.norm(axis_u))

    @property
    def axis_v(self):
        """The second in-plane unit vector, normal x axis_u."""
        return np.cross(self.normal, self.axis_u)

    def contains(self, position):
        """True for observer-frame positions (Mpc/h) of non-zero weight: within half the
        thickness of the plane (top-hat) or within the thickness (cic)."""
        d = np.abs(np.asarray(position) @ self.normal)
        return d <= 0.5 * self.thickness if self.profile == "top-hat" else d < self.thickness

    def weights(self, position):
        """The profile's weight of observer-frame positions (Mpc/h), 0 outside the slab."""
        d = np.abs(np.asarray(position, dtype=np.float64) @ self.normal)
        if self.profile == "top-hat":
            return (d <= 0.5 * self.thickness).astype(np.float64)
        return np.clip(1.0 - d / self.thickness, 0.0, None)

    def project(self, position):
        """(M, 2) plane coordinates (u, v) in Mpc/h of observer-frame positions."""
        position = np.asarray(position, dtype=np.float64)
        return np.stack([position @ self.axis_u, position @ self.axis_v], axis=-1)

    def points(self, u, v):
        """Observer-frame points (Mpc/h) of plane coordinates (u, v)."""
        u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
        return u[..., None] * self.axis_u + v[..., None] * self.axis_v


def survey_slabs(
    footprint, max_distance, thickness=PAPER_THICKNESS, stride=4, tilts=None, profile="top-hat"
):
    """Slabs through the observer across a footprint, tilted about its central east axis.

    The plane of tilt t (deg) contains the footprint's east direction (normal x u) at its centre
    (RA_c, Dec_c) and the direction (RA_c, Dec_c + t); its u axis points along the latter.
    Tilts run across the Dec range at a step of ``stride * thickness / max_distance`` rad, so
    that neighbouring slabs are ``stride`` thicknesses apart at the far edge (the paper keeps
    every 4th plane) and disjoint beyond a quarter of the depth; the two outermost half steps
    are left out.

    Parameters
    ----------
    footprint : Footprint
        The sky covered.
    max_distance : float
        Depth of the survey, Mpc/h.
    thickness : float
        Slab thickness, Mpc/h.
    stride : float
        Slab spacing at the far edge, in thicknesses.
    tilts : array_like, optional
        The tilts in deg instead.
    profile : {"top-hat", "cic"}
        The slabs' profile (:class:`Slab`).

    Returns
    -------
    list of Slab
    """
    ra_c, dec_c = footprint.centre
    centre = unit_vectors(ra_c, dec_c)
    ra, dec = np.radians(ra_c), np.radians(dec_c)
    north = np.array([-np.sin(dec) * np.cos(ra), -np.sin(dec) * np.sin(ra), np.cos(dec)])
    if tilts is None:
        step = np.degrees(stride * thickness / float(max_distance))
        half = 0.5 * (footprint.dec_max - footprint.dec_min)
        count = int(np.floor(2 * half / step))
        if count < 1:
            raise BullseyeError(
                f"the footprint's {2 * half:g} deg in Dec holds no slab at a spacing of "
                f"{step:.3g} deg"
            )
        tilts = (np.arange(count) - (count - 1) / 2) * step
    out = []
    for tilt in np.atleast_1d(np.asarray(tilts, dtype=np.float64)):
        t = np.radians(tilt)
        axis_u = np.cos(t) * centre + np.sin(t) * north
        normal = -np.sin(t) * centre + np.cos(t) * north
        out.append(Slab(normal, axis_u, float(thickness), float(tilt), profile))
    return out


@dataclass(frozen=True, eq=False)
class WedgeGrid:
    """The 2-D grid of one slab's wedge.

    Attributes
    ----------
    slab : Slab
        The slab.
    cell_size : float
        Cell side, Mpc/h.
    origin : (2,) array
        Plane coordinates (u, v) of the lower corner of cell (0, 0), Mpc/h; array axis 0 runs
        along u, axis 1 along v.
    mask : (n_u, n_v) bool array
        True for the cells whose centres lie inside the footprint and distance range.
    distance : (n_u, n_v) array
        Distance of each cell centre from the observer, Mpc/h.
    """

    slab: Slab
    cell_size: float
    origin: np.ndarray
    mask: np.ndarray
    distance: np.ndarray

    @property
    def shape(self):
        return self.mask.shape

    def cell_coordinates(self, uv):
        """Continuous cell coordinates (cell (i, j) centred at (i, j)) of plane points (Mpc/h)."""
        return (np.asarray(uv, dtype=np.float64) - self.origin) / self.cell_size - 0.5


def _wedge_cells(slab, footprint, centres_u, centres_v, min_distance, max_distance):
    """(mask, distance) of the plane cells centred at ``centres_u`` x ``centres_v`` (Mpc/h):
    inside the footprint and the distance range, and their distances (Mpc/h)."""
    u, v = np.meshgrid(centres_u, centres_v, indexing="ij")
    ra, dec, distance = radec_from_cartesian(slab.points(u, v).reshape(-1, 3))
    mask = (distance > min_distance) & (distance <= max_distance) & footprint.contains(ra, dec)
    return mask.reshape(u.shape), distance.reshape(u.shape)


def wedge_grid(slab, footprint, max_distance, cell_size=None, min_distance=0.0):
    """The grid and mask of a slab's wedge: the cells of the plane inside the survey.

    The grid covers the wedge's bounding box (cells of ``cell_size`` Mpc/h, default the slab
    thickness), found on the full disc of radius ``max_distance`` and cropped.
    """
    cell = float(slab.thickness if cell_size is None else cell_size)
    if not cell > 0:
        raise BullseyeError(f"cell size must be positive, got {cell} Mpc/h")
    n = int(np.ceil(max_distance / cell))
    span = [(-n, n), (-n, n)]
    # A thin, distant wedge fills little of its disc: find its bounding box on a coarse grid
    # first (blocks of `coarse` cells, the distance range widened by a block's diagonal and
    # the box by a block each side), then fill in the cells there only.
    coarse = max(n // 64, 1)
    if coarse > 1:
        blocks = (np.arange(-n, n, coarse) + 0.5 * coarse) * cell
        pad = coarse * cell * np.sqrt(2.0)
        rough, _ = _wedge_cells(
            slab, footprint, blocks, blocks, max(min_distance - pad, 0.0), max_distance + pad
        )
        if rough.any():
            for axis, keep in enumerate((rough.any(axis=1), rough.any(axis=0))):
                first, last = np.flatnonzero(keep)[[0, -1]]
                span[axis] = (max(-n + (first - 1) * coarse, -n), min(-n + (last + 2) * coarse, n))
    centres = [(np.arange(lo, hi) + 0.5) * cell for lo, hi in span]
    mask, distance = _wedge_cells(slab, footprint, *centres, min_distance, max_distance)
    edges = [
        mask[0].any() and span[0][0] > -n,
        mask[-1].any() and span[0][1] < n,
        mask[:, 0].any() and span[1][0] > -n,
        mask[:, -1].any() and span[1][1] < n,
    ]
    if any(edges):  # the coarse pass missed part of the wedge: do it all
        centres = [(np.arange(-n, n) + 0.5) * cell] * 2
        mask, distance = _wedge_cells(slab, footprint, *centres, min_distance, max_distance)
    if not mask.any():
        raise BullseyeError(
            f"empty footprint: the slab at tilt {slab.tilt:g} deg misses the survey"
        )
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    crop = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    origin = np.array([centres[0][rows[0]], centres[1][cols[0]]]) - 0.5 * cell
    return WedgeGrid(slab, cell, origin, mask[crop], distance[crop])


def paint_cic_2d(grid, uv, weight=None):
    """Cloud-in-cell counts of plane points (u, v in Mpc/h) on a wedge grid (non-periodic:
    the shares of cells off the grid are dropped)."""
    x = grid.cell_coordinates(uv)
    weight = np.ones(len(x)) if weight is None else np.asarray(weight, dtype=np.float64)
    base = np.floor(x).astype(np.int64)
    frac = x - base
    n0, n1 = grid.shape
    out = np.zeros(n0 * n1)
    for d0 in (0, 1):
        for d1 in (0, 1):
            i, j = base[:, 0] + d0, base[:, 1] + d1
            w = weight * np.where(d0, frac[:, 0], 1 - frac[:, 0])
            w = w * np.where(d1, frac[:, 1], 1 - frac[:, 1])
            ok = (i >= 0) & (i < n0) & (j >= 0) & (j < n1)
            out += np.bincount(i[ok] * n1 + j[ok], weights=w[ok], minlength=n0 * n1)
    return out.reshape(n0, n1)


def masked_smooth(field, mask, sigma_cells, weight=None):
    """Gaussian smoothing that respects a mask: S(field * w) / S(w) inside the mask.

    ``w`` is the mask (or ``weight`` times the mask, e.g. the expected counts); S is the
    Gaussian exp(-r^2 / 2 sigma^2) with zero outside the grid (scipy.ndimage, truncated at 4
    sigma). The same kernel in numerator and denominator makes a constant field inside the
    mask come out as that constant, up to rounding, in every masked cell, edge cells included.

    Parameters
    ----------
    field : (n0, n1) array
        Values (only those inside the mask are used).
    mask : (n0, n1) bool array
        Cells inside the survey.
    sigma_cells : float
        Gaussian sigma in cells.
    weight : (n0, n1) array, optional
        Weights of the cells (default 1).

    Returns
    -------
    (n0, n1) array
        Smoothed values inside the mask, 0 outside.
    """
    from scipy.ndimage import gaussian_filter

    mask = np.asarray(mask, dtype=bool)
    w = mask.astype(np.float64) if weight is None else np.where(mask, weight, 0.0)
    numerator = gaussian_filter(np.where(mask, field, 0.0) * w, sigma_cells, mode="constant")
    denominator = gaussian_filter(w, sigma_cells, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        out = numerator / denominator
    return np.where(mask & (denominator > 0), out, 0.0)


def wedge_density(grid, uv, expected_density, smoothing_length, weight=None):
    """Smoothed density contrast of a slab's galaxies on its wedge grid.

    Parameters
    ----------
    grid : WedgeGrid
        The wedge.
    uv : (M, 2) array
        Plane coordinates of the slab's galaxies, Mpc/h.
    expected_density : callable
        n(r) in galaxies per (Mpc/h)^3 at distance r (Mpc/h): the selection.
    smoothing_length : float
        Gaussian sigma, Mpc/h.
    weight : (M,) array, optional
        Galaxy weights.

    Returns
    -------
    (n_u, n_v) array
        delta = S(G) / S(E) - 1 inside the mask (0 outside), G the CIC counts, E the expected
        counts n(r) cell^2 thickness.
    """
    counts = paint_cic_2d(grid, uv, weight)
    cell_volume = grid.cell_size**2 * grid.slab.thickness
    expected = np.asarray(expected_density(grid.distance), dtype=np.float64) * cell_volume
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(expected > 0, counts / expected, 0.0)
    mask = grid.mask & (expected > 0)
    # S(ratio * E) / S(E) = S(G) / S(E): the mask-respecting smoothing weighted by E.
    smoothed = masked_smooth(ratio, mask, smoothing_length / grid.cell_size, weight=expected)
    return np.where(mask, smoothed - 1.0, 0.0)
