"""Clusters above a threshold and the filling factor at which the largest spans
(SCIENCE.md section 5; Dominik & Shandarin 1992 connectivity, as used by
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
"""

import numba
import numpy as np

from .._errors import BullseyeError

# Cluster flags: faces touched (non-periodic) and windings (periodic).
_LOW0, _HIGH0, _LOW1, _HIGH1, _WIND0, _WIND1 = 1, 2, 4, 8, 16, 32
# Lattice steps to the neighbours of a cell: edges first, then diagonals.
_NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1), (1, 1), (-1, -1), (1, -1), (-1, 1))


def _check_field(field):
    field = np.asarray(field, dtype=np.float64)
    if field.ndim != 2 or min(field.shape) < 2:
        raise BullseyeError(f"expected a 2-D field at least 2 x 2, got shape {field.shape}")
    if not np.all(np.isfinite(field)):
        raise BullseyeError("the field has non-finite values (NaN or inf)")
    return np.ascontiguousarray(field)


@numba.njit(cache=True, nogil=True)
def _block_mean(field, i, j):
    """Mean of the 2 x 2 block with lower corner (i, j), wrapping round the edges."""
    n0, n1 = field.shape
    i1 = i + 1 if i + 1 < n0 else 0
    j1 = j + 1 if j + 1 < n1 else 0
    return 0.25 * (field[i, j] + field[i1, j] + field[i, j1] + field[i1, j1])


@numba.njit(cache=True, nogil=True)
def _root(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@numba.njit(cache=True, nogil=True)
def _link(parent, a, b):
    ra = _root(parent, a)
    rb = _root(parent, b)
    if ra < rb:
        parent[rb] = ra
    elif rb < ra:
        parent[ra] = rb


@numba.njit(cache=True, nogil=True)
def _labels(field, threshold, periodic):
    n0, n1 = field.shape
    parent = np.arange(n0 * n1)
    last0 = n0 if periodic else n0 - 1
    last1 = n1 if periodic else n1 - 1
    for i in range(n0):
        i1 = i + 1 if i + 1 < n0 else 0
        for j in range(n1):
            j1 = j + 1 if j + 1 < n1 else 0
            here = field[i, j] > threshold
            if here and i < last0 and field[i1, j] > threshold:
                _link(parent, i * n1 + j, i1 * n1 + j)
            if here and j < last1 and field[i, j1] > threshold:
                _link(parent, i * n1 + j, i * n1 + j1)
            if i < last0 and j < last1 and _block_mean(field, i, j) > threshold:
                if here and field[i1, j1] > threshold:
                    _link(parent, i * n1 + j, i1 * n1 + j1)
                if field[i1, j] > threshold and field[i, j1] > threshold:
                    _link(parent, i1 * n1 + j, i * n1 + j1)
    labels = np.zeros((n0, n1), dtype=np.int64)
    label_of_root = np.zeros(n0 * n1, dtype=np.int64)
    count = 0
    for i in range(n0):
        for j in range(n1):
            if field[i, j] > threshold:
                r = _root(parent, i * n1 + j)
                if label_of_root[r] == 0:
                    count += 1
                    label_of_root[r] = count
                labels[i, j] = label_of_root[r]
    return labels, count


def clusters(field, threshold, periodic=False):
    """Label the connected clusters of cells above a threshold.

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
    labels, count = _labels(field, float(threshold), bool(periodic))
    return labels, int(count)


# --- the spanning sweep -------------------------------------------------------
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
            a = field[i, j]
            b = field[i1, j]
            c = field[i, j1]
            d = field[i1, j1]
            m = 0.25 * (a + b + c + d)  # as _block_mean, so that rounding matches
            main = m < min(a, d)
            anti = m < min(b, c)
            codes[s] = 2 * (i * n1 + j) + anti
            means[s] = m
            s += main | anti
    return codes[:s], means[:s]


def _saddle_events(field, periodic):
    """Saddle codes and means, by decreasing mean (see :func:`_saddles`)."""
    codes, means = _saddles(field, periodic)
    by_mean = np.argsort(means)[::-1]
    return codes[by_mean], means[by_mean]


# Cluster state of the non-periodic sweep, one int32 per cell of the slice
# padded by a border of never-occupied cells (so no bounds tests): 0 empty,
# > 0 the (padded) index of the parent, < 0 a root holding minus
# (size << _FLAG_BITS | face flags). One array answers "occupied?", finds the
# root and holds the cluster's size and faces, so a new cell's neighbour tests
# and unions touch one array, which fits a core's L2 cache for 256 x 256.
_FLAG_BITS = 6
_FLAG_MASK = (1 << _FLAG_BITS) - 1


@numba.njit(cache=True, nogil=True, inline="always")
def _state_root(state, x):
    """Root of occupied cell ``x``, halving its path."""
    while state[x] > 0:
        up = state[x]
        if state[up] > 0:
            state[x] = state[up]
        x = up
    return x


@numba.njit(cache=True, nogil=True, inline="always")
def _note_packed(largest, packed):
    """:func:`_note_grown` for a packed size and face flags."""
    size = packed >> _FLAG_BITS
    s0 = (packed & 3) == 3
    s1 = (packed & 12) == 12
    if size > largest[0]:
        largest[0] = size
        largest[1] = s0
        largest[2] = s1
    elif size == largest[0]:
        largest[1] += s0
        largest[2] += s1


@numba.njit(cache=True, nogil=True, inline="always")
def _merge_roots(state, ra, rb, largest):
    """Join the clusters of distinct roots ``ra``, ``rb`` (union by size); the new root."""
    a = -state[ra]
    b = -state[rb]
    if a < b:  # sizes sit above the flags, so this compares sizes first
        ra, rb = rb, ra
    merged = ((a >> _FLAG_BITS) + (b >> _FLAG_BITS)) << _FLAG_BITS | ((a | b) & _FLAG_MASK)
    state[rb] = ra
    state[ra] = -merged
    _note_packed(largest, merged)
    return ra


@numba.njit(cache=True, nogil=True, inline="always")
def _join_root(state, root, q, largest):
    rq = _state_root(state, q)
    if rq != root:
        return _merge_roots(state, root, rq, largest)
    return root


@numba.njit(cache=True, nogil=True)
def _sweep_faces(field, order, events, event_means):
    """(phi_0, phi_1) without wrap-around: the first levels k / N at which the
    largest cluster touches both faces normal to array axis 0, and 1.

    Level k = 1 .. N-1 has threshold u_k midway between the k-th and (k+1)-th
    largest values; ``order`` lists the cells by decreasing value and
    ``events`` the saddle blocks by decreasing mean (:func:`_saddle_events`).
    A new cell joins its occupied edge neighbours, and a diagonal neighbour
    when neither cell between them is occupied (else edges join them already)
    and their block's mean is above u_k; saddle pairs join when u_k falls
    below their block's mean (both cells are in by then).
    """
    n0, n1 = field.shape
    n = n0 * n1
    w = n1 + 2
    flat = field.ravel()
    descending = np.empty(n)
    for r in range(n):
        descending[r] = flat[order[r]]
    n_events = events.shape[0]
    state = np.zeros((n0 + 2) * w, dtype=np.int32)
    largest = np.zeros(3, dtype=np.int64)
    one = 1 << _FLAG_BITS
    phi0 = 1.0
    phi1 = 1.0
    found0 = False
    found1 = False
    ptr = 0
    e = 0
    for k in range(1, n):
        u = 0.5 * (descending[k - 1] + descending[k])
        while ptr < n and descending[ptr] > u:
            c = order[ptr]
            ptr += 1
            i = c // n1
            j = c - i * n1
            p = c + 2 * i + w + 1  # padded index
            faces = (
                (i == 0) * _LOW0
                | (i == n0 - 1) * _HIGH0
                | (j == 0) * _LOW1
                | (j == n1 - 1) * _HIGH1
            )
            up = state[p - w] != 0
            down = state[p + w] != 0
            left = state[p - 1] != 0
            right = state[p + 1] != 0
            if up or down or left or right:
                # Hang the new cell under its first occupied edge neighbour's root.
                first = p - w if up else (p + w if down else (p - 1 if left else p + 1))
                root = _state_root(state, first)
                packed = (-state[root] + one) | faces
                state[root] = -packed
                state[p] = root
                _note_packed(largest, packed)
                if down and up:
                    root = _join_root(state, root, p + w, largest)
                if left and (up or down):
                    root = _join_root(state, root, p - 1, largest)
                if right and (up or down or left):
                    root = _join_root(state, root, p + 1, largest)
            else:
                root = p
                state[p] = -(one | faces)
                _note_packed(largest, one | faces)
            # Diagonal neighbours; border cells are never occupied, so the block
            # mean is read only for blocks inside the slice.
            if not (down or right) and state[p + w + 1] != 0 and _block_mean(field, i, j) > u:
                root = _join_root(state, root, p + w + 1, largest)
            if not (up or left) and state[p - w - 1] != 0:
                if _block_mean(field, i - 1, j - 1) > u:
                    root = _join_root(state, root, p - w - 1, largest)
            if not (down or left) and state[p + w - 1] != 0 and _block_mean(field, i, j - 1) > u:
                root = _join_root(state, root, p + w - 1, largest)
            if not (up or right) and state[p - w + 1] != 0 and _block_mean(field, i - 1, j) > u:
                root = _join_root(state, root, p - w + 1, largest)
        while e < n_events and event_means[e] > u:
            code = events[e]
            e += 1
            b = code >> 1
            p = b + 2 * (b // n1) + w + 1  # padded lower corner
            if code & 1:
                ra = _state_root(state, p + w)
                rb = _state_root(state, p + 1)
            else:
                ra = _state_root(state, p)
                rb = _state_root(state, p + w + 1)
            if ra != rb:
                _merge_roots(state, ra, rb, largest)
        if not found0 and largest[1] > 0:
            found0 = True
            phi0 = k / n
        if not found1 and largest[2] > 0:
            found1 = True
            phi1 = k / n
        if found0 and found1:
            break
    return phi0, phi1


# The periodic sweep keeps, per cell, an int32 parent (a root holds minus its
# cluster's size), the unwrapped lattice offset to its parent, and uint8 flags
# (windings) at roots.


@numba.njit(cache=True, nogil=True)
def _find(parent, offset, x):
    """Root of ``x``, compressing its path; ``offset[x]`` becomes x's lattice
    position minus its root's, in unwrapped cells along each axis (roots keep 0)."""
    r = x
    d0 = 0
    d1 = 0
    while parent[r] >= 0:
        d0 += offset[r, 0]
        d1 += offset[r, 1]
        r = parent[r]
    while x != r:
        nxt = parent[x]
        e0 = offset[x, 0]
        e1 = offset[x, 1]
        parent[x] = r
        offset[x, 0] = d0
        offset[x, 1] = d1
        d0 -= e0
        d1 -= e1
        x = nxt
    return r


@numba.njit(cache=True, nogil=True)
def _spans(flags, periodic):
    if periodic:
        return (flags & _WIND0) != 0, (flags & _WIND1) != 0
    return (flags & 3) == 3, (flags & 12) == 12


@numba.njit(cache=True, nogil=True)
def _note_grown(largest, size, flags, periodic):
    """Record a cluster that has just reached ``size``; ``largest`` holds the
    largest size and, per axis, how many clusters of that size span."""
    s0, s1 = _spans(flags, periodic)
    if size > largest[0]:
        largest[0] = size
        largest[1] = s0
        largest[2] = s1
    elif size == largest[0]:
        largest[1] += s0
        largest[2] += s1


@numba.njit(cache=True, nogil=True)
def _connect(parent, offset, flags, p, q, step0, step1, largest):
    """Connect cell q = p + step (a lattice step, maybe across the wrap) on the torus."""
    rp = _find(parent, offset, p)
    rq = _find(parent, offset, q)
    # Position of rq minus rp implied by this bond, in unwrapped cells.
    d0 = offset[p, 0] + step0 - offset[q, 0]
    d1 = offset[p, 1] + step1 - offset[q, 1]
    if rp == rq:
        # A closed path; a mismatch is a multiple of the period: a winding.
        if d0 != 0 or d1 != 0:
            old = flags[rp]
            new = old | (_WIND0 if d0 != 0 else 0) | (_WIND1 if d1 != 0 else 0)
            if new != old:
                flags[rp] = new
                if -parent[rp] == largest[0]:
                    o0, o1 = _spans(old, True)
                    s0, s1 = _spans(new, True)
                    largest[1] += s0 - o0
                    largest[2] += s1 - o1
        return
    if parent[rp] > parent[rq]:  # rp is the smaller cluster: hang it under rq
        parent[rq] += parent[rp]
        parent[rp] = rq
        offset[rp, 0] = -d0
        offset[rp, 1] = -d1
        root, other = rq, rp
    else:
        parent[rp] += parent[rq]
        parent[rq] = rp
        offset[rq, 0] = d0
        offset[rq, 1] = d1
        root, other = rp, rq
    flags[root] |= flags[other]
    _note_grown(largest, -parent[root], flags[root], True)


@numba.njit(cache=True, nogil=True)
def _sweep_torus(field, order, events, event_means):
    """(phi_0, phi_1) on the torus: the first levels at which the largest
    cluster winds round array axis 0, and 1 (see :func:`_sweep_faces`)."""
    n0, n1 = field.shape
    n = n0 * n1
    flat = field.ravel()
    descending = np.empty(n)
    for r in range(n):
        descending[r] = flat[order[r]]
    n_events = events.shape[0]
    parent = np.full(n, -1, dtype=np.int32)
    offset = np.zeros((n, 2), dtype=np.int32)
    flags = np.zeros(n, dtype=np.uint8)
    occupied = np.zeros(n, dtype=np.bool_)
    largest = np.zeros(3, dtype=np.int64)
    phi0 = 1.0
    phi1 = 1.0
    found0 = False
    found1 = False
    ptr = 0
    e = 0
    for k in range(1, n):
        u = 0.5 * (descending[k - 1] + descending[k])
        while ptr < n and descending[ptr] > u:
            c = order[ptr]
            ptr += 1
            i = c // n1
            j = c - i * n1
            occupied[c] = True
            _note_grown(largest, 1, 0, True)
            for step0, step1 in _NEIGHBOURS:
                ii = (i + step0) % n0
                jj = (j + step1) % n1
                q = ii * n1 + jj
                if not occupied[q]:
                    continue
                if step0 != 0 and step1 != 0:
                    # With either other cell of their block occupied the pair is
                    # already joined through it by edges (done first, above).
                    if occupied[ii * n1 + j] or occupied[i * n1 + jj]:
                        continue
                    # The block shared by the diagonal pair has its lower corner at
                    # the smaller index along each axis.
                    bi = i if step0 > 0 else ii
                    bj = j if step1 > 0 else jj
                    if not _block_mean(field, bi, bj) > u:
                        continue
                _connect(parent, offset, flags, c, q, step0, step1, largest)
        while e < n_events and event_means[e] > u:
            code = events[e]
            e += 1
            b = code >> 1
            bi = b // n1
            bj = b - bi * n1
            bi1 = bi + 1 if bi + 1 < n0 else 0
            bj1 = bj + 1 if bj + 1 < n1 else 0
            if code & 1:
                _connect(parent, offset, flags, bi1 * n1 + bj, bi * n1 + bj1, -1, 1, largest)
            else:
                _connect(parent, offset, flags, bi * n1 + bj, bi1 * n1 + bj1, 1, 1, largest)
        if not found0 and largest[1] > 0:
            found0 = True
            phi0 = k / n
        if not found1 and largest[2] > 0:
            found1 = True
            phi1 = k / n
        if found0 and found1:
            break
    return phi0, phi1


def _spanning_pair(field, periodic, order=None):
    """(phi_0, phi_1) for a checked, contiguous float64 field; ``order`` from
    :func:`_descending_order` when the caller has it."""
    if order is None:
        order = _descending_order(field)
    events, event_means = _saddle_events(field, periodic)
    sweep = _sweep_torus if periodic else _sweep_faces
    return sweep(field, order, events, event_means)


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
