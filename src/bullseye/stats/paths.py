"""Path lengths between contour crossings of a 2-D field (docs/science.md section 4).

Thomas et al. (2003), section 2.1, after Ryden & Melott (1988, 1989): along
lines of a slice, a *structure path* runs from an up-crossing of the threshold
to the next down-crossing, a *void path* from a down-crossing to the next
up-crossing. Crossings are located by linear interpolation between cell
centres, lines wrap around periodically, and "above" the threshold means
strictly greater. A line with no crossing at all is one path of length ``2 n``
cells when it lies wholly on that path's side (void below, structure above),
the paper's rule for empty columns; otherwise it contributes nothing.

All lengths are in cells (multiply by the slice's cell size for Mpc/h).

The lines are a :class:`bullseye.fields.geometry.LineFamily`, whose sampled
sequences the path kernels walk: an array axis and a stride stand for
:class:`~bullseye.fields.geometry.ArrayLines` with its default offset ``stride // 2``,
where line ``l`` along ``axis=0`` is ``field[:, stride // 2 + l * stride]`` and along
``axis=1`` it is ``field[stride // 2 + l * stride, :]``: half a stride off the multiples of
the stride where the slice planes sit (docs/science.md section 4.1).
"""

import numba
import numpy as np

from .._errors import BullseyeError
from ..fields.geometry import ArrayLines, LineFamily
from .thresholds import filling_factor_thresholds

KINDS = ("void", "structure")


def _check_field(field):
    field = np.asarray(field, dtype=np.float64)
    if field.ndim != 2 or field.size == 0:
        raise BullseyeError(f"expected a non-empty 2-D field, got shape {field.shape}")
    if not np.all(np.isfinite(field)):
        raise BullseyeError("the field has non-finite values (NaN or inf)")
    return field


def _check_kind(kind):
    if kind not in KINDS:
        raise BullseyeError(f"kind must be 'void' or 'structure', got {kind!r}")


def _line_family(axis, stride):
    """The lines of a call: a :class:`LineFamily` as given, or every ``stride``-th line
    (default 4) along array axis ``axis``, from ``stride // 2``."""
    if isinstance(axis, LineFamily):
        if stride is not None:
            raise BullseyeError("give a line family or a stride, not both")
        return axis
    return ArrayLines(axis, 4 if stride is None else stride)


def _line_values(field, lines):
    """The values of ``field`` along a family's lines, a contiguous (n_lines, n) float64
    array of closed loops as the path kernels take them."""
    sampled = lines.sample(field)
    if not sampled.periodic:
        raise BullseyeError("path lengths along open lines are not implemented yet")
    if sampled.valid is not None and not np.all(sampled.valid):
        raise BullseyeError("path lengths along masked lines are not implemented yet")
    values = np.ascontiguousarray(sampled.values, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] == 0:
        raise BullseyeError(f"lines must be (n_lines, n) with n >= 1, got {values.shape}")
    return values


@numba.njit(cache=True, nogil=True)
def _line_path_lengths(line, threshold, structure, out, n_out):
    """Append the lengths (cells) of one line's paths of one kind to ``out``.

    ``structure`` selects up-to-down paths, otherwise down-to-up. Returns the
    new number of entries in ``out``.
    """
    n = line.shape[0]
    position = np.empty(n)
    is_up = np.empty(n, dtype=np.bool_)
    m = 0
    for i in range(n):
        a = line[i]
        b = line[i + 1 if i + 1 < n else 0]
        if (a > threshold) != (b > threshold):
            position[m] = i + (threshold - a) / (b - a)
            is_up[m] = b > threshold
            m += 1
    if m == 0:
        if (line[0] > threshold) == structure:
            out[n_out] = 2.0 * n
            n_out += 1
        return n_out
    for c in range(m):
        # A structure path starts at an up-crossing, a void path at a down-crossing;
        # crossings alternate, so the path ends at the next crossing round the line.
        if is_up[c] == structure:
            if c + 1 < m:
                out[n_out] = position[c + 1] - position[c]
            else:
                out[n_out] = (position[0] - position[c]) + n
            n_out += 1
    return n_out


@numba.njit(cache=True, nogil=True)
def _path_lengths(lines, threshold, structure):
    n_lines, n = lines.shape
    # At most n/2 paths of one kind per line with crossings, one without.
    out = np.empty(n_lines * (n // 2 + 1))
    n_out = 0
    for l in range(n_lines):
        n_out = _line_path_lengths(lines[l], threshold, structure, out, n_out)
    return out[:n_out].copy()


def path_lengths(field, threshold, axis, kind, stride=None):
    """Lengths of all paths of one kind along a family of lines of a 2-D field.

    Parameters
    ----------
    field : (n0, n1) array_like
        The slice (e.g. smoothed density contrast); any finite values.
    threshold : float
        Contour level, in the units of ``field``; "above" means ``> threshold``.
    axis : {0, 1} or LineFamily
        Array axis the lines run along (lines ``field[:, j]`` for ``axis=0``), or
        a :class:`bullseye.fields.geometry.LineFamily` (e.g. ``ArrayLines(0, 4, offset=0)``
        for lines on the multiples of 4, or a slice set's ``line_families()``).
    kind : {"void", "structure"}
        "void": down-crossing to the next up-crossing; "structure": up to down.
    stride : int, optional
        With an array axis: use every ``stride``-th line from ``stride // 2`` (2, 6, 10, ...
        for the paper's 4, the default). Not with a family, which has its own.

    Returns
    -------
    numpy.ndarray
        Path lengths in cells, line by line in order of their starting crossing.
        A line wholly on the path's side of the threshold gives one path of
        ``2 * n`` cells (``n`` the line length); one wholly on the other side none.
    """
    field = _check_field(field)
    _check_kind(kind)
    lines = _line_values(field, _line_family(axis, stride))
    return _path_lengths(lines, float(threshold), kind == "structure")


@numba.njit(cache=True, nogil=True, inline="always")
def _count_below(padded, x):
    """Number of entries of ascending ``padded`` below x, by a branch-free search.

    ``padded`` has a power-of-two length P and ends with +inf (never below a
    finite x); the result is the index of the first unpadded value >= x."""
    pos = 0
    half = padded.shape[0] >> 1
    while half > 0:
        pos += half * (padded[pos + half - 1] < x)
        half >>= 1
    return pos


@numba.njit(cache=True, nogil=True)
def _curve_sums(lines, thresholds, totals, counts):
    """Totals (cells) and counts of void and structure paths for ascending thresholds.

    ``totals[0]``/``counts[0]`` are voids, ``[1]`` structures, for each threshold.
    Each interpolated segment between neighbouring cell centres contributes the
    part of it below (void) or above (structure) each threshold, and one
    crossing where the threshold lies in [min, max); a line's void paths total
    its length below the threshold and number its up-crossings, which is the
    same as summing the path lengths of :func:`path_lengths`. Each cell's
    position among the thresholds is found once, and a segment's from its
    two cells' (the position is monotonic in the value).
    """
    k = thresholds.shape[0]
    n_lines, n = lines.shape
    size = 1
    while size <= k:
        size *= 2
    padded = np.full(size, np.inf)
    padded[:k] = thresholds
    below = np.zeros(k)
    above = np.zeros(k)
    below_full = np.zeros(k + 1)  # difference arrays over the threshold index
    above_full = np.zeros(k + 1)
    crossings = np.zeros(k + 1, dtype=np.int64)
    empty_below = np.zeros(k + 1, dtype=np.int64)
    empty_above = np.zeros(k + 1, dtype=np.int64)
    index = np.empty(n, dtype=np.int64)
    for l in range(n_lines):
        line = lines[l]
        index_min = k
        index_max = 0
        for i in range(n):
            index[i] = _count_below(padded, line[i])
            index_min = min(index_min, index[i])
            index_max = max(index_max, index[i])
        for i in range(n):
            i1 = i + 1 if i + 1 < n else 0
            a = line[i]
            b = line[i1]
            if a == b:
                below_full[index[i]] += 1.0
                above_full[0] += 1.0
                above_full[index[i]] -= 1.0
                continue
            lo = min(a, b)
            hi = max(a, b)
            j_lo = min(index[i], index[i1])
            j_hi = max(index[i], index[i1])
            # threshold < lo: all above; lo <= threshold < hi: a crossing; >= hi: all below.
            above_full[0] += 1.0
            above_full[j_lo] -= 1.0
            below_full[j_hi] += 1.0
            crossings[j_lo] += 1
            crossings[j_hi] -= 1
            per_unit = 1.0 / (hi - lo)
            for j in range(j_lo, j_hi):
                below[j] += (thresholds[j] - lo) * per_unit
                above[j] += (hi - thresholds[j]) * per_unit
        # Wholly below (max <= threshold) or wholly above (min > threshold): the 2n rule.
        empty_below[index_max] += 1
        empty_above[0] += 1
        empty_above[index_min] -= 1
    run_below = 0.0
    run_above = 0.0
    run_crossings = 0
    run_empty_below = 0
    run_empty_above = 0
    for j in range(k):
        run_below += below_full[j]
        run_above += above_full[j]
        run_crossings += crossings[j]
        run_empty_below += empty_below[j]
        run_empty_above += empty_above[j]
        # An empty line's segments already give n cells; the rule makes it 2n.
        totals[0, j] = below[j] + run_below + n * run_empty_below
        totals[1, j] = above[j] + run_above + n * run_empty_above
        counts[0, j] = run_crossings // 2 + run_empty_below
        counts[1, j] = run_crossings // 2 + run_empty_above


def _curve(lines, thresholds):
    """(totals, counts), each (2, K): voids then structures, for any threshold order,
    of the sampled ``lines`` (from :func:`_line_values`)."""
    thresholds = np.asarray(thresholds, dtype=np.float64)
    order = np.argsort(thresholds, kind="stable")
    totals = np.empty((2, thresholds.size))
    counts = np.empty((2, thresholds.size), dtype=np.int64)
    _curve_sums(lines, thresholds[order], totals, counts)
    totals_out = np.empty_like(totals)
    counts_out = np.empty_like(counts)
    totals_out[:, order] = totals
    counts_out[:, order] = counts
    return totals_out, counts_out


def path_length_curve(field, filling_factors, axis, kind, stride=None):
    """Mean path length and number of paths for many filling factors at once.

    The thresholds for all filling factors come from one sort of the field, and
    every line is passed once for all of them.

    Parameters
    ----------
    field : (n0, n1) array_like
        The slice.
    filling_factors : array_like of float
        Fractions of cells above the threshold, in (0, 1); see
        :func:`bullseye.stats.thresholds.filling_factor_thresholds`.
    axis : {0, 1} or LineFamily
        Array axis the lines run along, or a family of lines (see :func:`path_lengths`).
    kind : {"void", "structure"}
        Path kind.
    stride : int, optional
        With an array axis: use every ``stride``-th line from ``stride // 2`` (default 4).

    Returns
    -------
    means : numpy.ndarray of float
        Mean path length in cells per filling factor; NaN where there is no path.
    counts : numpy.ndarray of int
        Number of paths per filling factor.
    """
    field = _check_field(field)
    _check_kind(kind)
    lines = _line_values(field, _line_family(axis, stride))
    thresholds = np.atleast_1d(filling_factor_thresholds(field, filling_factors))
    totals, counts = _curve(lines, thresholds)
    row = KINDS.index(kind)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.where(counts[row] > 0, totals[row] / counts[row], np.nan)
    return means, counts[row].copy()


def mean_path_length(field, filling_factor, axis, kind, stride=None):
    """Mean length (cells) of the ``kind`` paths at one filling factor.

    The threshold leaves ``filling_factor`` of the cells strictly above it
    (midway between sorted values, docs/science.md section 3); see
    :func:`path_lengths` for the paths.

    Parameters
    ----------
    field : (n0, n1) array_like
        The slice.
    filling_factor : float
        Fraction of cells above the threshold, in (0, 1).
    axis : {0, 1} or LineFamily
        Array axis the lines run along, or a family of lines (see :func:`path_lengths`).
    kind : {"void", "structure"}
        Path kind.
    stride : int, optional
        With an array axis: use every ``stride``-th line from ``stride // 2`` (default 4).

    Returns
    -------
    float
        Mean path length in cells; NaN when there is no path of that kind.
    """
    field = _check_field(field)
    lengths = path_lengths(
        field, filling_factor_thresholds(field, filling_factor), axis, kind, stride
    )
    return float(lengths.mean()) if lengths.size else float("nan")
