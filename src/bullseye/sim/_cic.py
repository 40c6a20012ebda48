"""The fast cloud-in-cell (CIC) kernels: paint particles onto a periodic mesh, and
the N-body kick that reads the force meshes back at the particles.

The CIC rule itself, its one weight function :func:`~bullseye.sim._cic_reference.cic_weights`
and plain serial twins of paint and readout are in :mod:`bullseye.sim._cic_reference`;
every kernel here takes its cells and weights from that function, and the tests
hold each kernel against the twins.

Painting is threaded and deterministic, by two schemes that share one rule:
threads own disjoint groups of mesh planes, and every mesh cell receives its
contributions in one fixed order for any number of threads, so the result is
bit-identical and no thread needs a private mesh.

- Explicit positions (:func:`paint`): particles are ordered by a stable
  counting sort on their mesh slab (the plane ``i0`` of the lower CIC corner);
  a particle of slab ``i0`` writes only to planes ``i0`` and ``i0 + 1``, so all
  even slabs are painted at once by different threads, then all odd slabs.
- Lattice particles (:func:`paint_lattice`, the N-body solver): particles are
  given as float32 displacements from a Lagrangian lattice (particle
  ``p = i*n^2 + j*n + k`` starts at ``((i, j, k) + 1/2) * box/n``), so no
  position array has to be stored, and they stay close to their lattice
  plane. The lattice is cut into fixed chunks of ``_LATTICE_CHUNK`` planes; a
  chunk paints, in particle order, the particles whose lower CIC plane lies
  within a margin of less than half a chunk around the chunk's own planes, so
  even chunks can run at once, then odd chunks. The few particles that moved
  further are painted afterwards, chunk by chunk, in particle order (how few:
  docs/benchmarks.md). No sort and no gather: the particles stream, and the
  lattice index is counted along. Each lattice row is done in two phases: its
  stencils in a loop that LLVM vectorizes (:func:`_lattice_row_stencils`),
  then the scalar scatter.

The N-body kick (:func:`kick_drift_lattice`) reads the three force meshes at
each particle in a vectorized loop as well (the mesh reads become gathers).
Vector loops call the weight function branch-free, scalar loops with the test
that skips the periodic wrap; the cells and weights are the same, so every
kernel gives the meshes and momenta of the scalar CIC rule.

Inside the kernels a coordinate is measured in mesh cells from the first
cell centre, ``u = x / cell - 1/2``, formed in float64 as
``u = index * lattice_step + origin + source * inv_cell`` (``lattice_step = 0``
for explicit positions).
"""

import numba
import numpy as np

from ._cic_reference import as_positions, cic_weights

#: Fixed number of particle chunks of the counting sort; independent of the
#: thread count so that the sorted order (and hence the sums) never depends on it.
_SORT_CHUNKS = 16


@numba.njit(cache=True, inline="always")
def _lattice_index(p, lattice_n, inv_n, inv_n2):
    """(i, j, k) of lattice particle ``p = i*n^2 + j*n + k``.

    ``(p + 1/2) / n^2`` is at least ``1/(2 n^2)`` from an integer while the float64
    product with the rounded reciprocal errs by at most ``2^-52 (p + 1/2) / n^2``,
    so truncation is exact for ``p < 2^50``.
    """
    n2 = lattice_n * lattice_n
    i = np.int64((p + 0.5) * inv_n2)
    r = p - i * n2
    j = np.int64((r + 0.5) * inv_n)
    return i, j, r - j * lattice_n


@numba.njit(cache=True, inline="always")
def _flat(p):
    """Index ``p`` as unsigned: numba then skips its negative-index wraparound, which
    (three selects per subscript) cost more than the CIC arithmetic itself."""
    return np.uint64(p)


@numba.njit(cache=True, parallel=True)
def _slab_sort(source, inv_cell, n, counts, order, slab_start):
    """Stable counting sort of particles by mesh slab ``i0`` (the lower CIC plane).

    ``source`` is the flat (3 N,) view of the (N, 3) positions; ``counts`` is
    (chunks, n) scratch; ``order`` receives the particle indices, ``slab_start``
    (n + 1) the start of each slab in ``order``.
    """
    n_particles = source.shape[0] // 3
    chunks = counts.shape[0]
    chunk = (n_particles + chunks - 1) // chunks
    inv_n = 1.0 / n
    t = np.float64
    for c in numba.prange(chunks):
        counts[c, :] = 0
        for p in range(min(c * chunk, n_particles), min((c + 1) * chunk, n_particles)):
            i0 = cic_weights(source[_flat(3 * p)] * inv_cell - 0.5, n, inv_n, t, False)[0]
            counts[c, i0] += 1
    running = 0
    for s in range(n):
        slab_start[s] = running
        for c in range(chunks):
            count = counts[c, s]
            counts[c, s] = running
            running += count
    slab_start[n] = running
    for c in numba.prange(chunks):
        for p in range(min(c * chunk, n_particles), min((c + 1) * chunk, n_particles)):
            i0 = cic_weights(source[_flat(3 * p)] * inv_cell - 0.5, n, inv_n, t, False)[0]
            order[counts[c, i0]] = p
            counts[c, i0] += 1


@numba.njit(cache=True, inline="always")
def _plane_weights(wy0, wy1, wz0, wz1):
    """The weights of the four (y, z) cells of a stencil plane, in the order
    (j0 k0, j0 k1, j1 k0, j1 k1)."""
    return wy0 * wz0, wy0 * wz1, wy1 * wz0, wy1 * wz1


@numba.njit(cache=True, inline="always")
def _stencil(u, v, w, n, inv_n, t, branch_free):
    """CIC stencil at mesh coordinates (u, v, w) (cells, float64) of an n^3 mesh.

    Returns, as one flat tuple, the flat (unsigned) offsets of the 8 cells in the
    order (i0 j0 k0, i0 j0 k1, i0 j1 k0, i0 j1 k1, i1 ...), the x weights
    (lower, upper) and the 4 :func:`_plane_weights`, in scalar type ``t`` (the
    mesh dtype); ``inv_n = 1.0 / n``, ``branch_free`` as in ``cic_weights``.
    """
    i0, i1, wx0, wx1 = cic_weights(u, n, inv_n, t, branch_free)
    j0, j1, wy0, wy1 = cic_weights(v, n, inv_n, t, branch_free)
    k0, k1, wz0, wz1 = cic_weights(w, n, inv_n, t, branch_free)
    r00 = _flat((i0 * n + j0) * n)
    r01 = _flat((i0 * n + j1) * n)
    r10 = _flat((i1 * n + j0) * n)
    r11 = _flat((i1 * n + j1) * n)
    c0, c1 = _flat(k0), _flat(k1)
    w00, w01, w10, w11 = _plane_weights(wy0, wy1, wz0, wz1)
    return (
        r00 + c0, r00 + c1, r01 + c0, r01 + c1, r10 + c0, r10 + c1, r11 + c0, r11 + c1,
        wx0, wx1, w00, w01, w10, w11,
    )  # fmt: skip


@numba.njit(cache=True, inline="always")
def _sum8(mesh, s):
    """CIC sum of the flat ``mesh`` over a :func:`_stencil` ``s``."""
    return s[8] * (
        mesh[s[0]] * s[10] + mesh[s[1]] * s[11] + mesh[s[2]] * s[12] + mesh[s[3]] * s[13]
    ) + s[9] * (mesh[s[4]] * s[10] + mesh[s[5]] * s[11] + mesh[s[6]] * s[12] + mesh[s[7]] * s[13])


@numba.njit(cache=True, inline="always")
def _add_pairs(out, o00, o01, o10, o11, c1, tx0, tx1, w00, w01, w10, w11):
    """Add the CIC weights to the flat mesh ``out``: the four lower-z cells ``o..``
    and each one's upper-z neighbour ``o.. + c1`` (unsigned offsets, wrapping)."""
    out[o00] += tx0 * w00
    out[o00 + c1] += tx0 * w01
    out[o01] += tx0 * w10
    out[o01 + c1] += tx0 * w11
    out[o10] += tx1 * w00
    out[o10 + c1] += tx1 * w01
    out[o11] += tx1 * w10
    out[o11 + c1] += tx1 * w11


@numba.njit(cache=True, inline="always")
def _add8(out, s, w):
    """Add weight ``w`` to the flat mesh ``out`` over a :func:`_stencil` ``s``."""
    c1 = s[1] - s[0]  # the z step, the same for the four rows (uint64 arithmetic wraps)
    _add_pairs(out, s[0], s[2], s[4], s[6], c1, s[8] * w, s[9] * w, s[10], s[11], s[12], s[13])


@numba.njit(cache=True)
def _paint_slab(source, inv_cell, weights, order, slab_start, slab, out):
    """Add the particles of slab ``slab`` (sorted order) to planes ``slab`` and
    ``slab + 1`` of the flat n^3 mesh ``out``.

    Weights are formed in the mesh dtype (float32 arithmetic for a float32 mesh:
    the rounding of the sums themselves, ~1e-7, is no smaller).
    """
    n = slab_start.shape[0] - 1
    inv_n = 1.0 / n
    t = out.dtype.type
    weighted = weights.shape[0] != 0
    for q in range(slab_start[slab], slab_start[slab + 1]):
        p = order[_flat(q)]
        x = _flat(3 * p)
        s = _stencil(
            source[x] * inv_cell - 0.5,
            source[x + _flat(1)] * inv_cell - 0.5,
            source[x + _flat(2)] * inv_cell - 0.5,
            n,
            inv_n,
            t,
            False,
        )
        _add8(out, s, t(weights[_flat(p)]) if weighted else t(1))


@numba.njit(cache=True, parallel=True)
def _paint_sorted(source, inv_cell, weights, order, slab_start, out):
    # Slabs 2t and 2t+1 write disjoint plane pairs within one parity pass; an
    # odd n leaves the last slab (which wraps onto plane 0) to a pass of its own.
    n = slab_start.shape[0] - 1
    n_even = n - n % 2
    for parity in range(2):
        for t in numba.prange(n_even // 2):
            _paint_slab(source, inv_cell, weights, order, slab_start, 2 * t + parity, out)
    if n % 2:
        _paint_slab(source, inv_cell, weights, order, slab_start, n - 1, out)


#: Lattice planes per chunk of the lattice paint. Fixed (the summation order must not
#: depend on the thread count); its margin of 15 planes leaves few particles of a
#: paper run to the serial pass (docs/benchmarks.md).
_LATTICE_CHUNK = 32


@numba.njit(cache=True, inline="always")
def _lattice_row_stencils(
    source, base, u0, v0, step, origin, inv_cell, n, inv_n, lo, hi, outside, row
):
    """Phase 1 of the lattice paint, for the lattice row starting at particle
    ``base``: per particle the flat index of its lower CIC cell (-1 if the
    particle is to be skipped: its unwrapped lower plane ``floor(u)`` is outside
    ``[lo, hi]``, or inside if ``outside``), the flat-index steps to the upper
    cell along x, y and z (periodic), and the three upper weights of
    :func:`~bullseye.sim._cic_reference.cic_weights`. Written as seven separate
    streams of ``row``, branch-free, so that LLVM vectorizes the loop; the
    scatter of phase 2 cannot be."""
    rr, di, dj, dk, wx, wy, wz = row
    t = wx.dtype.type
    nn = n * n
    for k in range(rr.shape[0]):
        x = _flat(3 * (base + k))
        u = u0 + source[x] * inv_cell
        v = v0 + source[x + _flat(1)] * inv_cell
        w = k * step + origin + source[x + _flat(2)] * inv_cell
        i0, i1, _, upper_x = cic_weights(u, n, inv_n, t, True)
        j0, j1, _, upper_y = cic_weights(v, n, inv_n, t, True)
        k0, k1, _, upper_z = cic_weights(w, n, inv_n, t, True)
        f = np.floor(u)
        skip = (f < lo or f > hi) != outside
        q = _flat(k)
        rr[q] = -1 if skip else (i0 * n + j0) * n + k0
        di[q] = (i1 - i0) * nn
        dj[q] = (j1 - j0) * n
        dk[q] = k1 - k0
        wx[q] = upper_x
        wy[q] = upper_y
        wz[q] = upper_z


@numba.njit(cache=True)
def _paint_lattice_chunk(
    source, lattice_n, step, origin, inv_cell, start, stop, lo, hi, n, out, spill, outside
):
    """Paint the particles of lattice planes [start, stop) whose lower CIC plane
    (unwrapped) lies in [lo, hi] (or, if ``outside``, those whose plane does not);
    return how many were skipped. The first ``len(spill)`` of those are listed
    in ``spill`` (particle indices).

    Row by row: :func:`_lattice_row_stencils` forms the stencils in vector code,
    then the eight weights are added in particle order, with the products of
    :func:`_add8` (bit-identical to painting by :func:`_stencil`). The row keeps
    only the upper weight ``d`` of each axis and the lower one is formed here
    as ``1 - d``, in the mesh dtype as in ``cic_weights``: three row streams
    fewer than keeping both (docs/benchmarks.md).
    """
    t = out.dtype.type
    inv_n = 1.0 / n
    skipped = 0
    capacity = spill.shape[0]
    row = (
        np.empty(lattice_n, np.int64), np.empty(lattice_n, np.int64),
        np.empty(lattice_n, np.int64), np.empty(lattice_n, np.int64),
        np.empty(lattice_n, t), np.empty(lattice_n, t), np.empty(lattice_n, t),
    )  # fmt: skip
    rr, di, dj, dk, wx, wy, wz = row
    one = t(1)
    for i in range(start, stop):
        u0 = i * step + origin
        for j in range(lattice_n):
            v0 = j * step + origin
            base = (i * lattice_n + j) * lattice_n
            _lattice_row_stencils(
                source, base, u0, v0, step, origin, inv_cell, n, inv_n, lo, hi, outside, row
            )
            for k in range(lattice_n):
                q = _flat(k)
                r = rr[q]
                if r < 0:
                    if skipped < capacity:
                        spill[skipped] = base + k
                    skipped += 1
                    continue
                o00 = _flat(r)
                o01 = _flat(r + dj[q])
                o10 = _flat(r + di[q])
                o11 = _flat(r + di[q] + dj[q])
                tx1, dy, dz = wx[q], wy[q], wz[q]
                tx0 = one - tx1
                w00, w01, w10, w11 = _plane_weights(one - dy, dy, one - dz, dz)
                # The z neighbour is the next float except at the periodic edge:
                # with a literal offset LLVM pairs each two adds into one.
                if dk[q] == 1:
                    _add_pairs(out, o00, o01, o10, o11, _flat(1), tx0, tx1, w00, w01, w10, w11)
                else:
                    c1 = _flat(dk[q])
                    _add_pairs(out, o00, o01, o10, o11, c1, tx0, tx1, w00, w01, w10, w11)
    return skipped


@numba.njit(cache=True)
def _paint_lattice_spill(
    source, lattice_n, step, origin, inv_cell, start, stop, lo, hi, n, out, spill, skipped
):
    """Paint the particles of one chunk that :func:`_paint_lattice_chunk` skipped, in
    particle order: from its list, or by a rescan if the list overflowed."""
    t = out.dtype.type
    inv_lattice_n = 1.0 / lattice_n
    inv_n = 1.0 / n
    if skipped <= spill.shape[0]:
        for q in range(skipped):
            p = spill[q]
            i, j, k = _lattice_index(p, lattice_n, inv_lattice_n, inv_lattice_n * inv_lattice_n)
            x = _flat(3 * p)
            s = _stencil(
                i * step + origin + source[x] * inv_cell,
                j * step + origin + source[x + _flat(1)] * inv_cell,
                k * step + origin + source[x + _flat(2)] * inv_cell,
                n,
                inv_n,
                t,
                False,
            )
            _add8(out, s, t(1))
        return
    # np.bool_, not a literal: numba compiles a callee once per literal argument value, and
    # this kernel is the slowest of a cold run to compile (twice cost seconds; issue 24).
    _paint_lattice_chunk(
        source, lattice_n, step, origin, inv_cell, start, stop, lo, hi, n, out, spill[:0],
        np.bool_(True),
    )  # fmt: skip


@numba.njit(cache=True, parallel=True)
def _paint_lattice(
    source, lattice_n, step, origin, inv_cell, starts, lo, hi, n, out, spill, skipped
):
    """Chunked lattice paint (module docstring): even chunks at once, then odd ones,
    then (odd chunk count) the last, then every chunk's skipped particles in order."""
    n_chunks = starts.shape[0] - 1
    n_paired = n_chunks - n_chunks % 2
    for parity in range(2):
        for t in numba.prange(n_paired // 2):
            c = 2 * t + parity
            skipped[c] = _paint_lattice_chunk(
                source, lattice_n, step, origin, inv_cell, starts[c], starts[c + 1],
                lo[c], hi[c], n, out, spill[c], np.bool_(False),
            )  # fmt: skip
    for c in range(n_paired, n_chunks):
        skipped[c] = _paint_lattice_chunk(
            source, lattice_n, step, origin, inv_cell, starts[c], starts[c + 1],
            lo[c], hi[c], n, out, spill[c], np.bool_(False),
        )  # fmt: skip
    for c in range(n_chunks):
        if skipped[c]:
            _paint_lattice_spill(
                source, lattice_n, step, origin, inv_cell, starts[c], starts[c + 1],
                lo[c], hi[c], n, out, spill[c], skipped[c],
            )  # fmt: skip


@numba.njit(cache=True, inline="always")
def _kick_particle(fx, fy, fz, t, n, inv_n, source, momentum, x, u0, v0, w0, inv_cell, kick):
    """``momentum[x + c] += kick * F_c`` for the particle whose flat (N, 3) offset is
    ``x`` and lattice point (u0, v0, w0) (mesh cells); float64 arithmetic."""
    y, z = x + _flat(1), x + _flat(2)
    s = _stencil(
        u0 + source[x] * inv_cell,
        v0 + source[y] * inv_cell,
        w0 + source[z] * inv_cell,
        n,
        inv_n,
        t,
        True,
    )
    momentum[x] = momentum[x] + kick * np.float64(_sum8(fx, s))
    momentum[y] = momentum[y] + kick * np.float64(_sum8(fy, s))
    momentum[z] = momentum[z] + kick * np.float64(_sum8(fz, s))


@numba.njit(cache=True, parallel=True)
def _kick_drift_lattice(force, n, source, lattice_n, step, origin, inv_cell, momentum, kick, drift):
    """The fused N-body kick and drift of lattice-displaced particles (flat arrays).

    The three meshes of ``force`` are read at one CIC stencil per particle:
    ``momentum[p, c] += kick * F_c(x_p)``; then, if ``drift != 0``,
    ``source[p] += drift * momentum[p]`` (the stored, rounded momentum). float64
    arithmetic; the lattice is walked plane by plane (no index arithmetic).
    The stencil is branch-free and the drift test is taken out of the row loop,
    so that LLVM vectorizes it (the 24 mesh reads become gathers).
    """
    fx, fy, fz = force
    t = fx.dtype.type
    inv_n = 1.0 / n
    for i in numba.prange(lattice_n):
        u0 = i * step + origin
        for j in range(lattice_n):
            v0 = j * step + origin
            base = (i * lattice_n + j) * lattice_n
            if drift == 0.0:
                for k in range(lattice_n):
                    x = _flat(3 * (base + k))
                    w0 = k * step + origin
                    _kick_particle(fx, fy, fz, t, n, inv_n, source, momentum, x, u0, v0, w0,
                                   inv_cell, kick)  # fmt: skip
            else:
                for k in range(lattice_n):
                    x = _flat(3 * (base + k))
                    w0 = k * step + origin
                    _kick_particle(fx, fy, fz, t, n, inv_n, source, momentum, x, u0, v0, w0,
                                   inv_cell, kick)  # fmt: skip
                    y, z = x + _flat(1), x + _flat(2)
                    source[x] = source[x] + drift * np.float64(momentum[x])
                    source[y] = source[y] + drift * np.float64(momentum[y])
                    source[z] = source[z] + drift * np.float64(momentum[z])


def _flat_view(array):
    """The flat view of a C-contiguous array (the kernels write through it)."""
    if not array.flags.c_contiguous:
        raise ValueError("the mesh and particle arrays written in place must be C-contiguous")
    return array.reshape(-1)


def _index_dtype(n_particles):
    return np.int32 if n_particles < 2**31 else np.int64


def _paint(source, inv_cell, weights, out):
    n_mesh = out.shape[0]
    w = np.empty(0) if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    if w.shape[0] not in (0, len(source)):
        raise ValueError(f"weights must have length {len(source)}, got {w.shape[0]}")
    index = _index_dtype(len(source))
    order = np.empty(len(source), dtype=index)
    slab_start = np.empty(n_mesh + 1, dtype=index)
    counts = np.empty((_SORT_CHUNKS, n_mesh), dtype=index)
    flat = source.reshape(-1)
    _slab_sort(flat, inv_cell, n_mesh, counts, order, slab_start)
    del counts
    _paint_sorted(flat, inv_cell, w, order, slab_start, _flat_view(out))
    return out


def paint(positions, n_mesh, box_size, weights=None, dtype=np.float64):
    """CIC mass assignment of particles onto an ``n_mesh``^3 periodic mesh.

    Threaded; the result is bit-identical for any number of numba threads.

    Parameters
    ----------
    positions : (N, 3) array
        Comoving positions in Mpc/h; wrapped periodically into [0, box_size).
    n_mesh : int
        Cells per side.
    box_size : float
        Box side in Mpc/h.
    weights : (N,) array, optional
        Mass per particle (default 1).
    dtype : numpy dtype
        Dtype of the returned mesh (the sums are formed in it).

    Returns
    -------
    (n_mesh, n_mesh, n_mesh) array
        Summed particle weight per cell (a count for unit weights).
    """
    source = as_positions(positions)
    n_mesh = int(n_mesh)
    out = np.zeros((n_mesh, n_mesh, n_mesh), dtype=dtype)
    return _paint(source, n_mesh / float(box_size), weights, out)


def _lattice_geometry(n_side, n_mesh, box_size, offset):
    """(step, origin, inv_cell) of lattice particles in mesh-cell coordinates."""
    inv_cell = n_mesh / float(box_size)
    lattice_cell = float(box_size) / n_side
    return lattice_cell * inv_cell, (0.5 * lattice_cell + offset) * inv_cell - 0.5, inv_cell


def paint_lattice(
    displacement, n_side, n_mesh, box_size, out=None, dtype=np.float32, offset=0.0,
    chunk=_LATTICE_CHUNK,
):  # fmt: skip
    """CIC paint of unit-mass particles given as displacements from their lattice.

    Particle ``p = i*n_side^2 + j*n_side + k`` sits at
    ``((i, j, k) + 1/2) * box_size/n_side + displacement[p]``.

    Parameters
    ----------
    displacement : (n_side^3, 3) float32 or float64
        Displacement from the Lagrangian lattice point, Mpc/h.
    n_side : int
        Particles per side of the lattice.
    n_mesh : int
        Mesh cells per side.
    box_size : float
        Box side in Mpc/h.
    out : (n_mesh, n_mesh, n_mesh) array, optional
        Mesh to overwrite (saves an allocation).
    dtype : numpy dtype
        Dtype of a newly allocated mesh.
    offset : float
        Shift (Mpc/h) added to every particle along all three axes (equivalently,
        the mesh is shifted by ``-offset``).
    chunk : int
        Lattice planes per chunk of the threaded scheme (module docstring); the
        result depends on it only through the rounding of the sums.

    Returns
    -------
    (n_mesh, n_mesh, n_mesh) array
        Particle count per cell.
    """
    source = as_positions(displacement)
    n_side, n_mesh = int(n_side), int(n_mesh)
    if len(source) != n_side**3:
        raise ValueError(f"displacement must have n_side^3 = {n_side**3} rows")
    if out is None:
        out = np.zeros((n_mesh, n_mesh, n_mesh), dtype=dtype)
    else:
        out[...] = 0
    step, origin, inv_cell = _lattice_geometry(n_side, n_mesh, box_size, offset)
    return _paint_lattice_chunked(source, n_side, step, origin, inv_cell, out, chunk)


def _lattice_chunks(n_side, n_mesh, step, origin, chunk):
    """Lattice-plane bounds of the chunks and each chunk's window of lower CIC planes.

    Returns ``starts`` (n_chunks + 1 lattice planes) and float64 ``lo``, ``hi``: a
    chunk paints in its pass the particles whose unwrapped lower plane
    ``floor(u)`` lies in ``[lo, hi]``. Chunks ``c`` and ``c + 2`` then write disjoint
    planes (``hi_c + 1 < lo_{c+2}``, periodically). With fewer than three chunks no
    two chunks share a pass and the windows are unbounded.
    """
    n_chunks = max(1, n_side // chunk)
    starts = (np.arange(n_chunks + 1, dtype=np.int64) * n_side) // n_chunks
    if n_chunks < 3:
        return starts, np.full(n_chunks, -np.inf), np.full(n_chunks, np.inf)
    bounds = np.floor(starts * step + origin)
    bounds[-1] = bounds[0] + n_mesh  # the periodic image of the first bound, exactly
    margin = (np.diff(bounds).min() - 1) // 2
    return starts, bounds[:-1] - margin, bounds[1:] - 1 + margin


def _paint_lattice_chunked(source, n_side, step, origin, inv_cell, out, chunk, spill_fraction=16):
    """:func:`_paint_lattice` with its scratch: per chunk a list of up to
    1/``spill_fraction`` of its particles that fell outside its window."""
    starts, lo, hi = _lattice_chunks(n_side, out.shape[0], step, origin, chunk)
    n_chunks = len(starts) - 1
    capacity = max(16, int(np.diff(starts).max()) * n_side * n_side // spill_fraction)
    spill = np.empty((n_chunks, capacity), dtype=np.int64)
    skipped = np.zeros(n_chunks, dtype=np.int64)
    _paint_lattice(
        source.reshape(-1), n_side, step, origin, inv_cell, starts, lo, hi, out.shape[0],
        _flat_view(out), spill, skipped,
    )  # fmt: skip
    return out


def kick_drift_lattice(force, displacement, n_side, box_size, momentum, kick, drift, offset=0.0):
    """The fused N-body kick and drift of lattice-displaced particles, in place.

    ``momentum += kick * F(x)`` with ``F`` the three components ``force`` read
    by CIC at each particle, then ``displacement += drift * momentum``. Particles
    (and ``offset``) as in :func:`paint_lattice`; each particle is independent,
    so the result does not depend on the thread count.

    Parameters
    ----------
    force : tuple of three (n_mesh, n_mesh, n_mesh) arrays of one dtype
        Force components on the mesh (cell centres).
    displacement : (n_side^3, 3) float32 or float64, C-contiguous
        Displacement from the Lagrangian lattice, Mpc/h; updated by the drift.
    n_side : int
        Particles per side of the lattice.
    box_size : float
        Box side in Mpc/h.
    momentum : (n_side^3, 3) float32 or float64
        Updated by the kick (units of ``kick * force``).
    kick, drift : float
        Kick factor (momentum per unit force) and drift factor (Mpc/h per unit
        momentum); ``drift = 0`` leaves the displacement unchanged.
    offset : float
        Shift (Mpc/h) added to every particle along all three axes.
    """
    n_side = int(n_side)
    if displacement.shape != (n_side**3, 3) or momentum.shape != displacement.shape:
        raise ValueError(f"displacement and momentum must have shape ({n_side**3}, 3)")
    force = tuple(np.ascontiguousarray(f) for f in force)
    if len(force) != 3 or len({(f.shape, f.dtype) for f in force}) != 1:
        raise ValueError("force must be three meshes of one shape and dtype")
    n = force[0].shape[0]
    step, origin, inv_cell = _lattice_geometry(n_side, n, box_size, offset)
    _kick_drift_lattice(
        tuple(f.reshape(-1) for f in force),
        n,
        _flat_view(displacement),
        n_side,
        step,
        origin,
        inv_cell,
        _flat_view(momentum),
        float(kick),
        float(drift),
    )
