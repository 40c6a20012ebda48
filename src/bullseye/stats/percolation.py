"""Clusters above a threshold and the filling factor at which the largest spans
(docs/science.md section 5; Dominik & Shandarin 1992 connectivity, as used by
Thomas et al. 2003, section 2.2).

Sites strictly above the threshold are occupied. Occupied edge neighbours are
connected; occupied diagonal neighbours are connected when the mean of the
2 x 2 block they share is above the threshold. Without wrap-around, the
largest cluster *spans* array axis ``d`` when it touches both faces normal to
``d`` (index 0 and index n - 1 along ``d``). With ``periodic=True`` the slice
is a torus and the face test means nothing; there the largest cluster spans
``d`` when it wraps round the torus along ``d``: it holds a closed path whose
winding number along ``d`` is non-zero (its periodic lift is unbounded along
``d``). When several clusters share the largest size, the largest cluster
spans if any of them does.

Filling factors are ``k / N`` for ``N`` cells, the threshold for each lying
midway between the k-th and (k+1)-th largest values
(:func:`bullseye.stats.thresholds.filling_factor_thresholds`).

The module reads in the order of the algorithm: one union-find over the cells
(:func:`_find`, :func:`_union`, :func:`_bond`); one sweep (:func:`_sweep`)
that occupies cells level by level, bonding each to its neighbours by the
connectivity rule; the clusters at one threshold, as the sweep's state at that
one level; and the spanning filling factors, as the first levels of the full
sweep over the cells in decreasing order, with the 2 x 2 saddle blocks as
events at their means.
"""

import numba
import numpy as np

from .._errors import BullseyeError

# --- the union-find -----------------------------------------------------------
#
# One integer per cell of the slice padded by a border of never-occupied cells,
# cell (i, j) at (i + 1) * (n1 + 2) + j + 1: 0 empty, > 0 the (padded) index of
# the parent, < 0 a root holding minus (size << _FLAG_BITS | flags). One array
# answers "occupied?", finds the root and holds the cluster's size and flags,
# so a new cell's neighbour tests and unions touch one array, which fits a
# core's L2 cache for 256 x 256. Without wrap-around the border spares every
# bounds test; on the torus neighbours wrap and the border stays empty.
#
# On the torus an ``offset`` array (padded cells x 2, int32) holds each cell's
# lattice position minus its parent's, in unwrapped cells along each axis
# (roots keep 0), for winding detection. Without wrap-around it is None, and
# numba compiles every function below without the offset arithmetic. (The
# helpers are plain njit functions, which LLVM inlines; numba's inline="always"
# would add reference counting of their array arguments to every cell's step.)

# Cluster flags: faces touched (no wrap-around) and windings (torus).
_LOW0, _HIGH0, _LOW1, _HIGH1, _WIND0, _WIND1 = 1, 2, 4, 8, 16, 32
_FLAG_BITS = 6
_FLAG_MASK = (1 << _FLAG_BITS) - 1
_ONE = 1 << _FLAG_BITS  # a cluster of one cell and no flags, packed
# Roots hold size << _FLAG_BITS: int32 holds it for slices of fewer than 2^25 cells.
_INT32_CELLS = 1 << (31 - _FLAG_BITS)


def _check_field(field):
    field = np.asarray(field, dtype=np.float64)
    if field.ndim != 2 or min(field.shape) < 2:
        raise BullseyeError(f"expected a 2-D field at least 2 x 2, got shape {field.shape}")
    if not np.all(np.isfinite(field)):
        raise BullseyeError("the field has non-finite values (NaN or inf)")
    return np.ascontiguousarray(field)


def _lattice(shape, periodic):
    """Empty union-find state for a slice of ``shape``, and offsets on the torus (else None)."""
    size = (shape[0] + 2) * (shape[1] + 2)
    state = np.zeros(size, dtype=np.int32 if shape[0] * shape[1] < _INT32_CELLS else np.int64)
    return state, (np.zeros((size, 2), dtype=np.int32) if periodic else None)


@numba.njit(cache=True, nogil=True)
def _find(state, offset, x):
    """Root of occupied cell ``x``, splitting its path (each cell on it then
    points to its grandparent); and x's lattice position minus the root's, in
    unwrapped cells ((0, 0) without ``offset``)."""
    d0 = 0
    d1 = 0
    while state[x] > 0:
        up = state[x]
        if offset is not None:
            d0 += offset[x, 0]
            d1 += offset[x, 1]
        if state[up] > 0:
            if offset is not None:
                offset[x, 0] += offset[up, 0]
                offset[x, 1] += offset[up, 1]
            state[x] = state[up]
        x = up
    return x, d0, d1


@numba.njit(cache=True, nogil=True)
def _union(state, offset, ra, rb, d0, d1):
    """Join the clusters of distinct roots ``ra``, ``rb`` (union by size), rb's
    lattice position being ra's plus (d0, d1) unwrapped cells; the new root."""
    a = -state[ra]
    b = -state[rb]
    if a < b:  # sizes sit above the flags, so this compares sizes first
        ra, rb = rb, ra
        d0, d1 = -d0, -d1
    state[rb] = ra
    state[ra] = -(((a >> _FLAG_BITS) + (b >> _FLAG_BITS)) << _FLAG_BITS | ((a | b) & _FLAG_MASK))
    if offset is not None:
        offset[rb, 0] = d0
        offset[rb, 1] = d1
    return ra


@numba.njit(cache=True, nogil=True)
def _spans(packed):
    """(spans axis 0, spans axis 1) for a packed root: both faces, or a winding."""
    s0 = (packed & 3) == 3 or (packed & _WIND0) != 0
    s1 = (packed & 12) == 12 or (packed & _WIND1) != 0
    return s0, s1


@numba.njit(cache=True, nogil=True)
def _note(largest, packed):
    """Record a cluster that has just grown to its packed size and flags;
    ``largest`` holds the largest size and, per axis, how many clusters of
    that size span (sizes only grow, so each cluster is counted once)."""
    size = packed >> _FLAG_BITS
    s0, s1 = _spans(packed)
    if size > largest[0]:
        largest[0] = size
        largest[1] = s0
        largest[2] = s1
    elif size == largest[0]:
        largest[1] += s0
        largest[2] += s1


@numba.njit(cache=True, nogil=True)
def _wind(state, root, along0, along1, largest):
    """Add windings along axis 0 and/or 1 to the cluster of ``root`` (its size unchanged)."""
    old = -state[root]
    new = old | (_WIND0 if along0 else 0) | (_WIND1 if along1 else 0)
    if new != old:
        state[root] = -new
        if new >> _FLAG_BITS == largest[0]:
            o0, o1 = _spans(old)
            s0, s1 = _spans(new)
            largest[1] += s0 - o0
            largest[2] += s1 - o1


@numba.njit(cache=True, nogil=True)
def _bond(state, offset, root, p0, p1, q, step0, step1, largest):
    """Bond a cell of the cluster of ``root``, at lattice position (p0, p1) from
    the root, to occupied cell ``q`` one lattice step (step0, step1) from it,
    maybe across the wrap. Returns the joined cluster's root and the cell's
    position from it. On the torus a bond inside one cluster whose positions
    disagree closes a path round it: the mismatch, a multiple of the period,
    is a winding."""
    rq, q0, q1 = _find(state, offset, q)
    # Position of rq minus root implied by this bond, in unwrapped cells.
    d0 = p0 + step0 - q0
    d1 = p1 + step1 - q1
    if rq != root:
        joined = _union(state, offset, root, rq, d0, d1)
        _note(largest, -state[joined])
        if joined != root:
            return joined, p0 - d0, p1 - d1
    elif offset is not None and (d0 != 0 or d1 != 0):
        _wind(state, root, d0 != 0, d1 != 0, largest)
    return root, p0, p1


# --- the sweep (Dominik & Shandarin 1992 connectivity) ---------------------------


@numba.njit(cache=True, nogil=True)
def _block_mean(field, i, j):
    """Mean of the 2 x 2 block with lower corner (i, j), wrapping round the edges."""
    n0, n1 = field.shape
    i1 = i + 1 if i + 1 < n0 else 0
    j1 = j + 1 if j + 1 < n1 else 0
    return 0.25 * (field[i, j] + field[i1, j] + field[i, j1] + field[i1, j1])


@numba.njit(cache=True, nogil=True)
def _steps(i, j, n0, n1, periodic):
    """Padded index steps from cell (i, j) to the rows above and below and the
    columns left and right (across the wrap on the torus, else into the border
    at the edges); the row above and column left (wrapped on the torus: the
    lower corners of the blocks shared with those diagonals); and the faces
    of the slice the cell lies on (none on the torus)."""
    w = n1 + 2
    up, down, left, right = -w, w, -1, 1
    i_up = i - 1
    j_left = j - 1
    faces = 0
    if periodic:
        if i == 0:
            up, i_up = (n0 - 1) * w, n0 - 1
        if i == n0 - 1:
            down = -(n0 - 1) * w
        if j == 0:
            left, j_left = n1 - 1, n1 - 1
        if j == n1 - 1:
            right = 1 - n1
    else:
        faces = (
            (i == 0) * _LOW0 | (i == n0 - 1) * _HIGH0 | (j == 0) * _LOW1 | (j == n1 - 1) * _HIGH1
        )
    return up, down, left, right, i_up, j_left, faces


@numba.njit(cache=True, nogil=True)
def _sweep(field, order, threshold, events, event_means, state, offset):
    """Occupy cells level by level; the first levels k at which the largest
    cluster spans array axis 0, and 1 (the number of levels + 1 for never).

    ``threshold`` None: the spanning sweep, ``order`` every cell by decreasing
    value and level k = 1 .. N-1 at threshold u_k midway between the k-th and
    (k+1)-th largest values (filling factor k / N). A number: one level at that
    threshold, ``order`` the cells above it.

    At level k the cells of ``order`` above u_k come in, in that order, each
    bonded to its occupied edge neighbours and to an occupied diagonal
    neighbour when their 2 x 2 block's mean is above u_k and neither cell
    between them is occupied (else edges join them through it, and on the
    torus the two routes round one block close no winding); a new cell hangs
    under its first occupied edge neighbour's root, which spares a union. Then
    the saddle pairs of ``events`` (:func:`_saddle_events`) whose block mean is
    now above u_k join: a saddle pair's mean is below both its cells, so both
    came in at earlier levels, when the threshold was still above the mean.
    Spanning is read once per level, so cells tied in value may come in any
    order. ``offset`` is None without wrap-around, else the torus's offsets.
    """
    n0, n1 = field.shape
    flat = field.ravel()
    periodic = offset is not None
    if threshold is None:
        n_levels = order.size - 1
        values = np.empty(order.size)
        for r in range(order.size):
            values[r] = flat[order[r]]
    else:
        n_levels = 1
    never = n_levels + 1
    first0 = never
    first1 = never
    largest = np.zeros(3, dtype=np.int64)
    ptr = 0
    e = 0
    for k in range(1, n_levels + 1):
        if threshold is None:
            u = 0.5 * (values[k - 1] + values[k])
        else:
            u = threshold
        while ptr < order.size and (values[ptr] if threshold is None else flat[order[ptr]]) > u:
            c = order[ptr]
            ptr += 1
            i = c // n1
            j = c - i * n1
            p = (i + 1) * (n1 + 2) + j + 1
            up, down, left, right, i_up, j_left, faces = _steps(i, j, n0, n1, periodic)
            o_up = state[p + up] != 0
            o_down = state[p + down] != 0
            o_left = state[p + left] != 0
            o_right = state[p + right] != 0
            if o_up or o_down or o_left or o_right:
                if o_up:
                    first, step0, step1 = p + up, -1, 0
                elif o_down:
                    first, step0, step1 = p + down, 1, 0
                elif o_left:
                    first, step0, step1 = p + left, 0, -1
                else:
                    first, step0, step1 = p + right, 0, 1
                root, p0, p1 = _find(state, offset, first)
                p0 -= step0
                p1 -= step1
                state[p] = root
                if offset is not None:
                    offset[p, 0] = p0
                    offset[p, 1] = p1
                packed = (-state[root] + _ONE) | faces
                state[root] = -packed
                _note(largest, packed)
                if o_down and o_up:
                    root, p0, p1 = _bond(state, offset, root, p0, p1, p + down, 1, 0, largest)
                if o_left and (o_up or o_down):
                    root, p0, p1 = _bond(state, offset, root, p0, p1, p + left, 0, -1, largest)
                if o_right and (o_up or o_down or o_left):
                    root, p0, p1 = _bond(state, offset, root, p0, p1, p + right, 0, 1, largest)
            else:
                root, p0, p1 = p, 0, 0
                state[p] = -(_ONE | faces)
                _note(largest, _ONE | faces)
            # A block mean is read only when its diagonal neighbour is occupied,
            # which a border cell never is: blocks straddle the edges only on the torus.
            q = p + down + right
            if not (o_down or o_right) and state[q] != 0 and _block_mean(field, i, j) > u:
                root, p0, p1 = _bond(state, offset, root, p0, p1, q, 1, 1, largest)
            q = p + up + left
            if not (o_up or o_left) and state[q] != 0 and _block_mean(field, i_up, j_left) > u:
                root, p0, p1 = _bond(state, offset, root, p0, p1, q, -1, -1, largest)
            q = p + down + left
            if not (o_down or o_left) and state[q] != 0 and _block_mean(field, i, j_left) > u:
                root, p0, p1 = _bond(state, offset, root, p0, p1, q, 1, -1, largest)
            q = p + up + right
            if not (o_up or o_right) and state[q] != 0 and _block_mean(field, i_up, j) > u:
                _bond(state, offset, root, p0, p1, q, -1, 1, largest)
        while e < events.size and event_means[e] > u:
            b = events[e] >> 1
            anti = events[e] & 1
            e += 1
            i = b // n1
            j = b - i * n1
            i1 = i + 1 if i + 1 < n0 else 0
            j1 = j + 1 if j + 1 < n1 else 0
            if anti:  # (i + 1, j) to (i, j + 1)
                p, q, step0 = (i1 + 1) * (n1 + 2) + j + 1, (i + 1) * (n1 + 2) + j1 + 1, -1
            else:  # (i, j) to (i + 1, j + 1)
                p, q, step0 = (i + 1) * (n1 + 2) + j + 1, (i1 + 1) * (n1 + 2) + j1 + 1, 1
            root, p0, p1 = _find(state, offset, p)
            _bond(state, offset, root, p0, p1, q, step0, 1, largest)
        if first0 == never and largest[1] > 0:
            first0 = k
        if first1 == never and largest[2] > 0:
            first1 = k
        if first0 != never and first1 != never:
            break
    return first0, first1


# --- clusters at one threshold --------------------------------------------------


@numba.njit(cache=True, nogil=True)
def _labels(state, offset, n0, n1):
    """Cluster labels from the union-find state, numbered by first cell in C order."""
    labels = np.zeros((n0, n1), dtype=np.int64)
    label_of_root = np.zeros(state.size, dtype=np.int64)
    count = 0
    for i in range(n0):
        for j in range(n1):
            p = (i + 1) * (n1 + 2) + j + 1
            if state[p] != 0:
                r = _find(state, offset, p)[0]
                if label_of_root[r] == 0:
                    count += 1
                    label_of_root[r] = count
                labels[i, j] = label_of_root[r]
    return labels, count


def clusters(field, threshold, periodic=False):
    """Label the connected clusters of cells above a threshold.

    The spanning sweep run for one level at ``threshold``: the occupied cells
    come in (in C order) and bond to their neighbours. No saddle events are
    needed, since each diagonal pair is tested at that one threshold when its
    later cell comes in.

    Parameters
    ----------
    field : (n0, n1) array_like
        The slice; any finite values.
    threshold : float
        Level in the units of ``field``; occupied cells are ``field > threshold``.
    periodic : bool
        Connect across opposite edges (the slice as a torus), 2 x 2 blocks included.

    Returns
    -------
    labels : (n0, n1) numpy.ndarray of int64
        0 for unoccupied cells, 1..count for clusters, numbered in order of
        their first cell in C (row-major) order.
    count : int
        Number of clusters.
    """
    field = _check_field(field)
    threshold = float(threshold)
    occupied = np.flatnonzero(field.ravel() > threshold).astype(np.int32)
    state, offset = _lattice(field.shape, bool(periodic))
    no_events = np.empty(0, dtype=np.int32), np.empty(0)
    _sweep(field, occupied, threshold, *no_events, state, offset)
    labels, count = _labels(state, offset, *field.shape)
    return labels, int(count)


# --- the spanning filling factor ------------------------------------------------
#
# Cells join in order of decreasing value. The order comes from one sort of
# packed 64-bit keys (value key, cell index); ties may come in any order, since
# the state is only inspected once every cell above a threshold is in. Saddle
# blocks (a 2 x 2 block whose mean lies below both cells of one diagonal, so
# that diagonal connects only once the threshold falls below the mean) are
# events, merged into the same descending order by their means.


@numba.njit(cache=True, nogil=True)
def _packed_keys(single, index_bits):
    """Sort keys for a descending order of float32 values, as float64 patterns.

    Bit 61 set, then an order-reversing 32-bit key of the value, then the cell
    index in the low ``index_bits`` bits: positive, normal, finite float64
    numbers whose ascending order is the cells' descending order (the float64
    sort is the fastest numpy has)."""
    bits = single.view(np.uint32)
    out = np.empty(bits.size, dtype=np.uint64)
    top = np.uint64(1) << np.uint64(61)
    shift = np.uint64(index_bits)
    for c in range(bits.size):
        b = bits[c]
        key = b if b & np.uint32(0x80000000) else ~b & np.uint32(0x7FFFFFFF)
        out[c] = top | (np.uint64(key) << shift) | np.uint64(c)
    return out.view(np.float64)


@numba.njit(cache=True, nogil=True)
def _unpacked_order(packed, index_bits):
    mask = (np.uint64(1) << np.uint64(index_bits)) - np.uint64(1)
    bits = packed.view(np.uint64)
    out = np.empty(bits.size, dtype=np.int32)
    for r in range(bits.size):
        out[r] = np.int32(bits[r] & mask)
    return out


def _descending_order(field):
    """Flat C indices of a finite 2-D field by decreasing value (ties in any order).

    A float32 field, or a float64 one holding float32 values (slices are stored
    as float32), is ordered by one float64 sort of packed keys, ~3x faster
    than ``numpy.argsort``; any other field by ``numpy.argsort``."""
    flat = np.ravel(field)
    index_bits = max(1, (flat.size - 1).bit_length())
    single = flat if flat.dtype == np.float32 else flat.astype(np.float32)
    if index_bits <= 29 and (single is flat or np.array_equal(single, flat)):
        packed = _packed_keys(np.ascontiguousarray(single), index_bits)
        packed.sort()
        return _unpacked_order(packed, index_bits)
    return np.argsort(flat)[::-1].astype(np.int32)


@numba.njit(cache=True, nogil=True)
def _saddles(field, periodic):
    """Saddle blocks: code 2 * (lower corner, flat) + (1 for the anti-diagonal), mean.

    A block whose mean m is below both cells of its main diagonal (i, j),
    (i+1, j+1), or of its anti-diagonal (i+1, j), (i, j+1), joins that pair
    only once the threshold is below m; the other pair (m is not below both
    of its cells: both diagonals cannot be, m being the mean) joins when its
    later cell comes in. Blocks wrap round the edges when ``periodic``."""
    n0, n1 = field.shape
    nb0 = n0 if periodic else n0 - 1
    nb1 = n1 if periodic else n1 - 1
    codes = np.empty(nb0 * nb1, dtype=np.int32)
    means = np.empty(nb0 * nb1)
    s = 0
    for i in range(nb0):
        i1 = i + 1 if i + 1 < n0 else 0
        for j in range(nb1):
            j1 = j + 1 if j + 1 < n1 else 0
            m = _block_mean(field, i, j)
            main = m < min(field[i, j], field[i1, j1])
            anti = m < min(field[i1, j], field[i, j1])
            codes[s] = 2 * (i * n1 + j) + anti
            means[s] = m
            s += main | anti
    return codes[:s], means[:s]


def _saddle_events(field, periodic):
    """Saddle codes and means, by decreasing mean (see :func:`_saddles`)."""
    codes, means = _saddles(field, periodic)
    by_mean = np.argsort(means)[::-1]
    return codes[by_mean], means[by_mean]


def _spanning_pair(field, periodic, order=None):
    """(phi_0, phi_1) for a checked, contiguous float64 field; ``order`` from
    :func:`_descending_order` when the caller has it.

    Spanning only once every cell is in (never before level N) is phi = 1."""
    if order is None:
        order = _descending_order(field)
    events, event_means = _saddle_events(field, periodic)
    state, offset = _lattice(field.shape, periodic)
    first0, first1 = _sweep(field, order, None, events, event_means, state, offset)
    return first0 / field.size, first1 / field.size


def spanning_filling_factor(field, axis, periodic=False):
    """The smallest filling factor at which the largest cluster spans an axis.

    Found exactly, as the first event of one sweep over the cells and 2 x 2
    block means in decreasing order with a union-find that tracks the largest
    cluster and the faces it touches (or, periodic, its windings). Bisection
    would be wrong: "the largest cluster spans" is not monotonic in the
    threshold, since a non-spanning blob can overtake a spanning filament.

    Parameters
    ----------
    field : (n0, n1) array_like
        The slice; any finite values.
    axis : {0, 1}
        Array axis to span: touch both faces normal to it (index 0 and n - 1),
        or with ``periodic`` wrap round along it.
    periodic : bool
        Treat the slice as a torus and require a winding along ``axis``.

    Returns
    -------
    float
        Filling factor ``k / N`` in (0, 1], N the number of cells; 1.0 when the
        largest cluster spans only once every cell is occupied.
    """
    if axis not in (0, 1):
        raise BullseyeError(f"axis must be 0 or 1, got {axis!r}")
    return float(_spanning_pair(_check_field(field), bool(periodic))[axis])
