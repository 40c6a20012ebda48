"""The friends-of-friends kernel: a cell list and a union-find, in numba.

Particles are sorted into cubic cells of side >= the linking length, so every friend of
a particle lies in its own cell or one of the 26 around it (periodic). Each unordered pair
of neighbouring cells is visited once and every pair of particles closer than the linking
length (minimum-image distance, <= counts) is joined in a union-find. The groups are the
connected components, whatever the visiting order; their labels are numbered by each
group's smallest particle index, so they too depend on nothing but the positions (not on
thread count either: the kernel is serial).
"""

import numba
import numpy as np

#: Most cells per side: the cell ids (ix n + iy) n + iz stay far inside int64.
_MAX_CELLS_PER_SIDE = 1 << 20


@numba.njit(cache=True)
def _find(parent, i):
    # Path halving: every visited node points to its grandparent.
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@numba.njit(cache=True)
def _union(parent, i, j):
    ri = _find(parent, i)
    rj = _find(parent, j)
    if ri < rj:
        parent[rj] = ri
    elif rj < ri:
        parent[ri] = rj


@numba.njit(cache=True)
def _link_cells(pos, cell_ids, starts, n_cells, box, link2, parent):
    """Join every pair closer than sqrt(link2) (Mpc/h) in neighbouring occupied cells.

    ``pos`` and ``cell_ids`` are in cell order (each cell contiguous, ids ascending), so
    the pair loops read memory in order; ``parent`` is over that order.
    """
    n_occupied = len(starts) - 1
    neighbours = np.empty(27, dtype=np.int64)
    half = 0.5 * box
    for c in range(n_occupied):
        cid = cell_ids[starts[c]]
        iz = cid % n_cells
        iy = (cid // n_cells) % n_cells
        ix = cid // (n_cells * n_cells)
        count = 0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                for dz in range(-1, 2):
                    jx = (ix + dx) % n_cells
                    jy = (iy + dy) % n_cells
                    jz = (iz + dz) % n_cells
                    other = (jx * n_cells + jy) * n_cells + jz
                    if other < cid:
                        continue  # the pair (other, cid) is visited from ``other``
                    seen = False
                    for k in range(count):
                        if neighbours[k] == other:
                            seen = True  # fewer than 3 cells per side: offsets repeat
                    if not seen:
                        neighbours[count] = other
                        count += 1
        for k in range(count):
            other = neighbours[k]
            # The occupied cell ``other``, by bisection of the sorted cell ids.
            lo, hi = c, n_occupied
            while lo < hi:
                mid = (lo + hi) // 2
                if cell_ids[starts[mid]] < other:
                    lo = mid + 1
                else:
                    hi = mid
            if lo == n_occupied or cell_ids[starts[lo]] != other:
                continue
            for p in range(starts[c], starts[c + 1]):
                q_start = p + 1 if lo == c else starts[lo]
                for q in range(q_start, starts[lo + 1]):
                    d2 = 0.0
                    for d in range(3):
                        delta = pos[p, d] - pos[q, d]
                        if delta > half:
                            delta -= box
                        elif delta < -half:
                            delta += box
                        d2 += delta * delta
                    if d2 <= link2:
                        _union(parent, p, q)


@numba.njit(cache=True)
def _labels(parent, order):
    """Group label per particle, numbered in the order of each group's smallest index.

    ``parent`` is over the cell order; ``order[s]`` is the particle at cell-order place s.
    """
    n = len(parent)
    root_of = np.empty(n, dtype=np.int64)
    for s in range(n):
        root_of[order[s]] = _find(parent, s)
    label_of_root = np.full(n, -1, dtype=np.int64)
    labels = np.empty(n, dtype=np.int64)
    next_label = 0
    for i in range(n):
        root = root_of[i]
        if label_of_root[root] < 0:
            label_of_root[root] = next_label
            next_label += 1
        labels[i] = label_of_root[root]
    return labels


def fof_labels(position, box_size, linking_length):
    """Friends-of-friends group of each particle in a periodic box.

    Parameters
    ----------
    position : (N, 3) array
        Comoving positions, Mpc/h (wrapped into [0, box_size)).
    box_size : float
        Box side, Mpc/h.
    linking_length : float
        Particles at most this far apart (Mpc/h, periodic minimum-image distance) are
        friends; groups are the connected components of the friendship graph.

    Returns
    -------
    (N,) int64
        Group label per particle: 0, 1, ... in the order of each group's smallest particle
        index (a lone particle is a group of one).
    """
    box = float(box_size)
    link = float(linking_length)
    pos = np.asarray(position, dtype=np.float64) % box
    pos[pos >= box] = 0.0  # float rounding of a tiny negative value
    n = len(pos)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    n_cells = int(min(max(box // link, 1), _MAX_CELLS_PER_SIDE))
    cell = np.minimum((pos * (n_cells / box)).astype(np.int64), n_cells - 1)
    cell_ids = (cell[:, 0] * n_cells + cell[:, 1]) * n_cells + cell[:, 2]
    order = np.argsort(cell_ids, kind="stable")
    sorted_ids = cell_ids[order]
    starts = np.flatnonzero(np.r_[True, sorted_ids[1:] != sorted_ids[:-1], True])
    parent = np.arange(n, dtype=np.int64)
    _link_cells(pos[order], sorted_ids, starts, n_cells, box, link * link, parent)
    return _labels(parent, order)
