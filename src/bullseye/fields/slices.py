"""Slices of the density mesh, their correlation length, smoothing and thresholds.

Which planes are cut, and which lines cross a slice, is the slice set's geometry
(:mod:`bullseye.fields.geometry`, where :func:`extract_slices` lives); the slice set and its
file are :mod:`bullseye.fields.slice_file`. See docs/science.md
section 3, docs/fields.md and Thomas et al. (2003), section 2.
"""

import logging

import numpy as np

from .._errors import BullseyeError
from .._fft import irfftn, rfftn, wavenumbers
from .geometry import (
    as_geometry,
    check_space,
    extract_slices,
    whole_cells,
)
from .slice_file import SliceSet, read_slices, write_slices  # noqa: F401  (re-exported)

#: Reports slice sets whose r0 falls below one cell (one line per set).
log = logging.getLogger(__name__)

# --- the slice planes -----------------------------------------------------


def slice_geometry(line_of_sight_axis, space="redshift"):
    """``(plane_axis, line_of_sight_array_axis)`` of the slices for a line of sight.

    Parameters
    ----------
    line_of_sight_axis : {"x", "y", "z"} or Geometry
        The redshift direction (or the axis that plays it in real space), or a geometry.
    space : {"real", "redshift"}
        The space of the slices.

    Returns
    -------
    SlicePlanes
        A named pair: ``plane_axis`` (the axis normal to the slices; in redshift space ``"z"``
        for a line of sight x or y and ``"x"`` for z, in real space ``"z"``, ``"x"``, ``"y"``
        for x, y, z) and ``line_of_sight_array_axis`` (0 or 1, the array axis of each slice
        along the line of sight); see :meth:`Geometry.slice_planes`.
    """
    return as_geometry(line_of_sight_axis).slice_planes(space)


# --- correlation length and smoothing -------------------------------------


def _separation_bins(shape):
    """Per-cell bin index round(r) (cells) of the periodic separation, and the bins' mean r."""
    dx = np.arange(shape[0])
    dy = np.arange(shape[1])
    dx = np.minimum(dx, shape[0] - dx).astype(np.float64)
    dy = np.minimum(dy, shape[1] - dy).astype(np.float64)
    r = np.sqrt(dx[:, None] ** 2 + dy[None, :] ** 2).ravel()
    index = np.rint(r).astype(np.int64)
    counts = np.bincount(index)
    mean_r = np.bincount(index, weights=r) / np.maximum(counts, 1)
    return index, mean_r, counts


def correlation_functions(slices):
    """Azimuthally averaged 2-D correlation functions of slices, from FFTs.

    xi(r) = <delta(x) delta(x + r)> over the periodic slice, delta taken about
    the slice's own mean, computed as the inverse FFT of |delta_k|^2 and then
    averaged in bins of one cell: bin b holds the separations with
    round(|r|) = b (b = 0 is r = 0 alone, the variance).

    Parameters
    ----------
    slices : (n1, n2) or (m, n1, n2) array
        Unsmoothed density-contrast slices.

    Returns
    -------
    radius : (n_bins,) array
        Mean separation of each bin, in cells.
    xi : (n_bins,) or (m, n_bins) array
        Correlation function per bin (dimensionless).
    """
    slices = np.asarray(slices, dtype=np.float64)
    single = slices.ndim == 2
    batch = slices[None] if single else slices
    radius, binned = _binned_correlation(rfftn(batch, axes=(1, 2)), batch.shape[-2:])
    return radius, binned[0] if single else binned


def _binned_correlation(fk, shape):
    """(radius, xi) of a batch of slices from their 2-D ``rfftn`` (left unchanged)."""
    power = fk.real**2 + fk.imag**2
    power[:, 0, 0] = 0.0  # delta about each slice's own mean
    xi = irfftn(power, shape, axes=(1, 2)) / (shape[0] * shape[1])
    index, radius, counts = _separation_bins(shape)
    flat = xi.reshape(len(fk), -1)
    binned = np.stack([np.bincount(index, weights=row, minlength=len(counts)) for row in flat])
    binned /= np.maximum(counts, 1)
    keep = counts > 0
    return radius[keep], binned[:, keep]


def _first_crossing(radius, xi, level=1.0):
    """Radius where xi first falls below ``level``, linear between bins; NaN if never."""
    below = np.flatnonzero(xi < level)
    if len(below) == 0 or below[0] == 0:
        return np.nan
    b = below[0]
    r1, r2, x1, x2 = radius[b - 1], radius[b], xi[b - 1], xi[b]
    return r1 + (x1 - level) / (x1 - x2) * (r2 - r1)


def correlation_length(slice2d, cell_size, fallback="raise", return_fallback=False):
    """Correlation length r0 of a slice: where its 2-D xi first falls to 1.

    xi is the azimuthal average of :func:`correlation_functions` (unsmoothed
    slice, FFTs, bins of one cell); r0 is interpolated linearly in r between
    the last bin with xi >= 1 and the first with xi < 1 (docs/science.md sec. 3).

    Parameters
    ----------
    slice2d : (n1, n2) or (m, n1, n2) array
        Unsmoothed density contrast.
    cell_size : float
        Cell side in Mpc/h.
    fallback : {"raise", "median"}
        For a batch: what a slice whose xi never crosses 1 gets. ``"raise"``
        stops with an error; ``"median"`` gives it the median r0 of the
        batch's other slices (a slice through a void of a small box can have
        a variance below 1, where the paper's rule is silent). Use
        ``return_fallback`` to see which slices got it.
    return_fallback : bool
        Also return a boolean array, True for the slices given the median.

    Returns
    -------
    float or (m,) array
        r0 in Mpc/h (with the boolean fallback array when ``return_fallback``).

    Raises
    ------
    BullseyeError
        When xi never crosses 1 (xi(0), the variance, is below 1: the slice is
        too smooth to have a correlation length, e.g. cells much larger than
        r0; or xi stays above 1 out to half the slice).
    """
    radius, xi = correlation_functions(slice2d)
    return _correlation_length_of(radius, xi, cell_size, fallback, return_fallback)


def _correlation_length_of(radius, xi, cell_size, fallback="raise", return_fallback=False):
    """:func:`correlation_length` from the binned xi (one row per slice, or one)."""
    rows = xi[None] if xi.ndim == 1 else xi
    r0 = np.array([_first_crossing(radius, row) for row in rows])
    bad = np.flatnonzero(~np.isfinite(r0))
    used_fallback = ~np.isfinite(r0)
    if fallback == "median" and xi.ndim == 2 and 0 < len(bad) < len(r0):
        r0[bad] = np.median(r0[np.isfinite(r0)])
        bad = bad[:0]
    if len(bad):
        row = rows[bad[0]]
        why = (
            f"its variance xi(0) = {row[0]:.3g} is below 1"
            if row[0] < 1
            else "xi stays above 1 out to half the slice"
        )
        where = f"slice {bad[0]}" if xi.ndim == 2 else "the slice"
        raise BullseyeError(f"no correlation length for {where}: {why}")
    r0 *= float(cell_size)
    out = float(r0[0]) if xi.ndim == 1 else r0
    return (out, used_fallback) if return_fallback else out


def smooth(slice2d, sigma_cells):
    """Periodic Gaussian smoothing exp(-r^2 / 2 lambda^2) of slices, in Fourier space.

    Each Fourier mode is multiplied by the continuum Gaussian's transform
    exp(-k^2 lambda^2 / 2), so the kernel integrates to one (the mean is kept)
    and no real-space kernel is truncated.

    Parameters
    ----------
    slice2d : (n1, n2) or (m, n1, n2) array
        Fields to smooth.
    sigma_cells : float or (m,) array
        lambda in cells, one per slice or one for all; 0 leaves a slice as is.

    Returns
    -------
    array
        Smoothed fields, float64, shaped like ``slice2d``.
    """
    field = np.asarray(slice2d, dtype=np.float64)
    single = field.ndim == 2
    batch = field[None] if single else field
    sigma = np.broadcast_to(np.asarray(sigma_cells, dtype=np.float64), (len(batch),))
    if np.any(~(sigma >= 0)):
        raise BullseyeError(f"smoothing length must be >= 0 cells, got {sigma_cells}")
    out = _smoothed(rfftn(batch, axes=(1, 2)), batch.shape[-2:], sigma)
    return out[0] if single else out


def _smoothed(fk, shape, sigma):
    """Inverse transform of a batch's ``rfftn`` (changed in place) times the
    Gaussian exp(-k^2 lambda^2 / 2), lambda = ``sigma`` cells per slice."""
    k1 = wavenumbers(shape[0], shape[0])  # rad per cell
    k2 = wavenumbers(shape[1], shape[1], real=True)
    k_squared = k1[:, None] ** 2 + k2[None, :] ** 2
    fk *= np.exp(-0.5 * sigma[:, None, None] ** 2 * k_squared[None])
    return irfftn(fk, shape, axes=(1, 2))


# --- the slice ensemble -----------------------------------------------------


def slices_from_mesh(
    mesh, cell_size, space, axis, stride=4, thickness=1, smoothing_fraction=0.5,
    extra_smoothing=0.0, **extra,
):  # fmt: skip
    """The smoothed slice ensemble of a density mesh (see :func:`slice_ensemble`)."""
    if not smoothing_fraction >= 0:
        raise BullseyeError(f"smoothing fraction must be >= 0, got {smoothing_fraction}")
    geometry = as_geometry(axis)
    planes = geometry.slice_planes(space)
    raw, plane_index = extract_slices(mesh, geometry, stride, thickness, space)
    shape = raw.shape[-2:]
    # One forward transform serves r0 (through |delta_k|^2) and the smoothing,
    # exactly as correlation_length(raw) and smooth(raw, ...) would compute them.
    fk = rfftn(raw, axes=(1, 2))
    del raw
    radius, xi = _binned_correlation(fk, shape)
    r0, fallback = _correlation_length_of(
        radius, xi, cell_size, fallback="median", return_fallback=True
    )
    smoothing = smoothing_fraction * r0
    if extra_smoothing > 0:  # Gaussians add in quadrature (fields.slicing_rule)
        smoothing = np.hypot(smoothing, float(extra_smoothing))
    smoothed = _smoothed(fk, shape, smoothing / cell_size).astype(np.float32)
    below_cell = r0 < cell_size
    if below_cell.any():
        _report_below_cell(
            r0 / cell_size, space, geometry.line_of_sight, smoothing_fraction, **extra
        )
    return SliceSet(
        slices=smoothed,
        correlation_length=r0,
        smoothing_length=smoothing,
        plane_index=plane_index.astype(np.int64),
        correlation_length_fallback=fallback,
        correlation_length_below_cell=below_cell,
        space=space,
        line_of_sight_axis=geometry.line_of_sight,
        plane_axis=planes.plane_axis,
        line_of_sight_array_axis=planes.line_of_sight_array_axis,
        geometry=geometry,
        cell_size=float(cell_size),
        stride=int(stride),
        thickness=whole_cells(thickness),
        smoothing_fraction=float(smoothing_fraction),
        extra_smoothing=float(extra_smoothing),
        **extra,
    )


def _report_below_cell(r0_cells, space, axis, smoothing_fraction, biased=False, source=""):
    """One warning line for a slice set some of whose r0 (in cells) are below one cell:
    their Gaussian is narrower than ``smoothing_fraction`` of a cell, which leaves the
    CIC mesh nearly as it is, so their path statistics measure cell-scale structure."""
    below = r0_cells < 1
    origin = f"{source}: " if source else ""
    log.warning(
        f"slices ({origin}{space} space, line of sight {axis}{', biased' if biased else ''}): "
        f"r0 below one cell in {np.count_nonzero(below)} of {len(r0_cells)} slices "
        f"(min {r0_cells.min():.2g} cells): their smoothing length is under "
        f"{smoothing_fraction:g} cell, nearly the raw CIC mesh"
    )


def slice_ensemble(
    snapshot,
    space,
    axis,
    tags=None,
    stride=4,
    thickness=1,
    cell_size=None,
    smoothing_fraction=0.5,
    source="",
    mesh=None,
    extra_smoothing=0.0,
):
    """The paper's smoothed slices of one snapshot in one space and geometry.

    Builds the CIC density mesh once (all particles, or the tagged ones), takes
    every ``stride``-th plane normal to the plane axis (docs/science.md sec. 3),
    measures each slice's correlation length r0 on the unsmoothed slice and
    smooths it with a Gaussian of lambda = ``smoothing_fraction`` * r0, its own
    (Thomas et al. 2003, sec. 2). All slices go through batched 2-D FFTs.

    Parameters
    ----------
    snapshot : Snapshot
        The particles.
    space : {"real", "redshift"}
        Real or redshift space.
    axis : {"x", "y", "z"} or Geometry
        Line of sight: the redshift direction, or the axis that plays it in
        real space, for the plane-parallel geometry along it; or any
        :class:`bullseye.fields.geometry.Geometry`.
    tags : (N,) bool array, optional
        The biased field: only these particles.
    stride : int
        Keep every ``stride``-th plane (paper: 4).
    thickness : int or float
        Cells averaged into each slice (paper: 1; :mod:`bullseye.fields.slicing_rule`).
    cell_size : float, optional
        Mesh cell in Mpc/h; default the particle grid.
    smoothing_fraction : float
        lambda / r0 (paper: 1/2).
    extra_smoothing : float
        Mpc/h, added in quadrature to lambda (paper: 0; :mod:`bullseye.fields.slicing_rule`).
    source : str
        Recorded as the slices' origin (the snapshot's path).
    mesh : (n, n, n) array, optional
        The density contrast already built for this snapshot, space, tags and
        cell size (for redshift space, along ``axis``), e.g. by
        :func:`bullseye.fields.mesh.snapshot_mesh`, to share one mesh between several
        calls (the three real-space lines of sight, or the multipoles); its
        cell is ``snapshot.box_size / n``. Default: built here.

    Returns
    -------
    SliceSet
    """
    from .mesh import snapshot_mesh

    geometry = as_geometry(axis)
    if mesh is None:
        mesh, cell = snapshot_mesh(snapshot, space, geometry, tags=tags, cell_size=cell_size)
    else:
        mesh = np.asarray(mesh)
        n = mesh.shape[0]
        if mesh.ndim != 3 or mesh.shape != (n, n, n):
            raise BullseyeError(f"mesh must be a cube, got shape {mesh.shape}")
        cell = float(snapshot.box_size) / n
    return slices_from_mesh(
        mesh,
        cell,
        space,
        geometry,
        stride=stride,
        thickness=thickness,
        smoothing_fraction=smoothing_fraction,
        extra_smoothing=extra_smoothing,
        biased=tags is not None,
        source=str(source),
    )


def slice_ensembles(
    snapshot,
    spaces=("real", "redshift"),
    axes=("x", "y", "z"),
    tags=None,
    stride=4,
    thickness=1,
    cell_size=None,
    smoothing_fraction=0.5,
    source="",
    extra_smoothing=0.0,
):
    """Every (space, line of sight) slice ensemble of one snapshot, sharing work.

    The same sets as :func:`slice_ensemble` called for each pair, bit for bit,
    but the real-space mesh is painted once for all real-space lines of sight
    (each takes its own planes: normal to z, x, y for x, y, z); each
    redshift-space mesh is built once and freed before the next.

    Parameters
    ----------
    snapshot : Snapshot
        The particles.
    spaces : sequence of {"real", "redshift"}
        Spaces wanted.
    axes : sequence of {"x", "y", "z"} or Geometry
        Lines of sight wanted (for real space, the axis that plays it), or geometries.
    tags, stride, thickness, cell_size, smoothing_fraction, source, extra_smoothing
        As for :func:`slice_ensemble`.

    Returns
    -------
    dict
        ``{(space, axis): SliceSet}`` in the order of ``spaces`` then ``axes``.
    """
    from .mesh import snapshot_mesh

    for space in spaces:
        check_space(space)
    geometries = {axis: as_geometry(axis) for axis in axes}
    options = dict(
        tags=tags,
        stride=stride,
        thickness=thickness,
        cell_size=cell_size,
        smoothing_fraction=smoothing_fraction,
        source=source,
        extra_smoothing=extra_smoothing,
    )
    out = {}
    for space in dict.fromkeys(spaces):
        if space == "real":
            mesh, _ = snapshot_mesh(snapshot, "real", "z", tags=tags, cell_size=cell_size)
            for axis, geometry in geometries.items():
                out[space, axis] = slice_ensemble(snapshot, space, geometry, mesh=mesh, **options)
            del mesh
        else:
            for axis, geometry in geometries.items():
                out[space, axis] = slice_ensemble(snapshot, space, geometry, **options)
    return out
