"""Per-slice statistics of a slice ensemble: path lengths and spanning filling factors
(docs/science.md sections 4-5; Thomas et al. 2003, sections 2.1-2.2).

:func:`measure_slices` turns a stack of slices into a table (a dict of equal
length columns, one row per slice and filling factor) of mean path lengths,
path counts and spanning filling factors; :func:`path_length_ratios` and
:func:`spanning_difference` derive the per-slice ratio line of sight /
transverse and delta_phi = phi_L - phi_T from it.

"Line of sight" paths run along the lines of the ``"line_of_sight"`` family of
the slices' geometry (:meth:`bullseye.fields.slices.SliceSet.line_families`), by
default every ``stride``-th line along the slice's line-of-sight array axis, from
``stride // 2`` (half a stride off the slice planes, docs/science.md section 4.1);
"transverse" paths along the ``"transverse"`` family. The spanning filling factor
``spanning_phi_los`` is the one at which the largest cluster spans the
line-of-sight array axis (touches both faces normal to it).
"""

import os
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .._errors import BullseyeError
from ..fields.geometry import LINE_FAMILIES, LineFamily, plane_parallel_lines
from .paths import _curve, _line_values
from .percolation import _descending_order, _spanning_pair

#: Column infix of each line family.
_DIRECTIONS = {"line_of_sight": "los", "transverse": "transverse"}

#: Columns of :func:`measure_slices`, in order; lengths in cells.
COLUMNS = (
    "slice",
    "filling_factor",
    "void_mean_los_cells",
    "void_mean_transverse_cells",
    "void_count_los",
    "void_count_transverse",
    "structure_mean_los_cells",
    "structure_mean_transverse_cells",
    "structure_count_los",
    "structure_count_transverse",
    "spanning_phi_los",
    "spanning_phi_transverse",
)


def _measure_one(field, line_of_sight_array_axis, filling_factors, lines, periodic, stored=None):
    """Columns (except slice and filling factor) for one float64 slice, as a dict of arrays.

    ``stored``: the slice as given, when float32 (its order is the same and
    found without checking that float64 values fit float32)."""
    n = field.size
    order = _descending_order(field if stored is None else stored)
    descending = field.ravel()[order]
    # Thresholds exactly as bullseye.stats.thresholds.filling_factor_thresholds, from this one sort.
    k = np.clip(np.rint(filling_factors * n).astype(np.int64), 1, n - 1)
    thresholds = 0.5 * (descending[k - 1] + descending[k])
    out = {}
    for family, direction in _DIRECTIONS.items():
        totals, counts = _curve(_line_values(field, lines[family]), thresholds)
        with np.errstate(invalid="ignore", divide="ignore"):
            means = np.where(counts > 0, totals / np.maximum(counts, 1), np.nan)
        for row, kind in enumerate(("void", "structure")):
            out[f"{kind}_mean_{direction}_cells"] = means[row]
            out[f"{kind}_count_{direction}"] = counts[row]
    spanning = _spanning_pair(field, periodic, order)
    out["spanning_phi_los"] = np.full(k.size, spanning[line_of_sight_array_axis])
    out["spanning_phi_transverse"] = np.full(k.size, spanning[1 - line_of_sight_array_axis])
    return out


def _checked_lines(lines, line_of_sight_array_axis, stride, offset):
    """The two line families of :func:`measure_slices`: as given, or rows and columns."""
    if line_of_sight_array_axis not in (0, 1):
        raise BullseyeError(
            f"line_of_sight_array_axis must be 0 or 1, got {line_of_sight_array_axis!r}"
        )
    if lines is None:
        stride = 4 if stride is None else stride
        return plane_parallel_lines(line_of_sight_array_axis, stride, offset)
    if stride is not None or offset is not None:
        raise BullseyeError("give line families or a stride and offset, not both")
    if (
        not isinstance(lines, Mapping)
        or set(lines) != set(LINE_FAMILIES)
        or not all(isinstance(family, LineFamily) for family in lines.values())
    ):
        raise BullseyeError(f"lines must map {' and '.join(LINE_FAMILIES)} to line families")
    return dict(lines)


def measure_slices(
    slices,
    line_of_sight_array_axis,
    filling_factors,
    stride=None,
    periodic=False,
    threads=None,
    lines=None,
    offset=None,
):
    """Path-length and percolation statistics of every slice, as table columns.

    Parameters
    ----------
    slices : (n_slices, n0, n1) array_like
        The smoothed slices (density contrast, or any field).
    line_of_sight_array_axis : {0, 1}
        Array axis of each slice along the line of sight (of the spanning, and of
        the default lines).
    filling_factors : array_like of float
        Filling factors in (0, 1) at which to measure paths.
    stride : int, optional
        Without ``lines``: use every ``stride``-th row and column (default the paper's 4).
    periodic : bool
        Spanning by winding round the periodic slice instead of touching faces.
    threads : int, optional
        Slices measured in parallel; default the number of CPUs. Results do not
        depend on it: each slice is measured on its own.
    lines : dict, optional
        ``{"line_of_sight": LineFamily, "transverse": LineFamily}``, the lines the
        paths run along, e.g. a slice set's ``line_families(stride)``
        (:mod:`bullseye.fields.geometry`). Default: every ``stride``-th line along and
        across ``line_of_sight_array_axis``, from ``offset``.
    offset : int, optional
        Without ``lines``: the first row and column, in [0, stride); default ``stride // 2``,
        half a stride off the slice planes (docs/science.md section 4.1).

    Returns
    -------
    dict of numpy.ndarray
        Columns :data:`COLUMNS`, one row per slice and filling factor (slice
        major): ``slice`` (index), ``filling_factor``, ``{void,structure}_mean_
        {los,transverse}_cells`` (mean path length in cells, NaN with no path),
        ``{void,structure}_count_{los,transverse}`` (number of paths),
        ``spanning_phi_{los,transverse}`` (filling factor at which the largest
        cluster first spans that direction, in (0, 1]; repeated on each row of a slice).
    """
    from .percolation import _check_field

    slices = np.asarray(slices)
    if slices.ndim != 3:
        raise BullseyeError(f"expected slices shaped (n_slices, n0, n1), got {slices.shape}")
    lines = _checked_lines(lines, line_of_sight_array_axis, stride, offset)
    phi = np.atleast_1d(np.asarray(filling_factors, dtype=np.float64))
    if phi.ndim != 1 or phi.size == 0 or np.any(~(phi > 0) | ~(phi < 1)):
        raise BullseyeError(f"filling factors must lie in (0, 1), got {filling_factors}")
    n_slices = slices.shape[0]

    def one(s):
        field = _check_field(slices[s])
        stored = slices[s] if slices.dtype == np.float32 else None
        return _measure_one(field, line_of_sight_array_axis, phi, lines, bool(periodic), stored)

    workers = threads or os.cpu_count() or 1
    if workers > 1 and n_slices > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            rows = list(pool.map(one, range(n_slices)))
    else:
        rows = [one(s) for s in range(n_slices)]
    table = {
        "slice": np.repeat(np.arange(n_slices, dtype=np.int64), phi.size),
        "filling_factor": np.tile(phi, n_slices),
    }
    for name in COLUMNS[2:]:
        if n_slices:
            table[name] = np.concatenate([row[name] for row in rows])
        else:
            table[name] = np.empty(0, dtype=np.int64 if "count" in name else np.float64)
    return table


def _per_slice(table, name):
    """Column ``name`` reshaped to (n_slices, n_filling_factors), and the filling factors."""
    slice_index = np.asarray(table["slice"])
    phi = np.asarray(table["filling_factor"], dtype=np.float64)
    n_slices = np.unique(slice_index).size
    if n_slices == 0 or phi.size % n_slices:
        raise BullseyeError("table is not one row per slice and filling factor")
    values = np.asarray(table[name]).reshape(n_slices, -1)
    return values, phi.reshape(n_slices, -1)[0]


def path_length_ratios(table, kind):
    """Per-slice ratio r_j = mean_L / mean_T of ``kind`` path lengths (paper eq. 2).

    Parameters
    ----------
    table : dict of array
        Columns from :func:`measure_slices` (or a CSV of ``bullseye measure``).
    kind : {"void", "structure"}
        Path kind.

    Returns
    -------
    filling_factors : (K,) numpy.ndarray
    ratios : (n_slices, K) numpy.ndarray
        NaN where a slice has no path of that kind in a direction: such slices
        are left out of that filling factor's ratio.
    n_left_out : (K,) numpy.ndarray of int
        How many slices were left out at each filling factor.
    """
    if kind not in ("void", "structure"):
        raise BullseyeError(f"kind must be 'void' or 'structure', got {kind!r}")
    los, phi = _per_slice(table, f"{kind}_mean_los_cells")
    transverse, _ = _per_slice(table, f"{kind}_mean_transverse_cells")
    ratios = np.asarray(los, dtype=np.float64) / np.asarray(transverse, dtype=np.float64)
    return phi, ratios, np.isnan(ratios).sum(axis=0)


def spanning_difference(table):
    """Per-slice delta_phi = phi_L - phi_T of the spanning filling factors (paper sec. 2.2).

    Returns
    -------
    (n_slices,) numpy.ndarray
        Dimensionless filling factor differences, one per slice.
    """
    los, _ = _per_slice(table, "spanning_phi_los")
    transverse, _ = _per_slice(table, "spanning_phi_transverse")
    return np.asarray(los[:, 0], dtype=np.float64) - np.asarray(transverse[:, 0], dtype=np.float64)
