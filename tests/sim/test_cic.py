"""The fast CIC kernels against the reference kernels of ``_cic_reference`` (and those
against a pure-Python transcription of the rule); adjointness; determinism."""

import numba
import numpy as np
import pytest

from bullseye.sim import _cic
from bullseye.sim import _cic_reference as reference


def _brute_force_paint(positions, n, box, weights):
    """Direct transcription of the CIC rule, one particle and one corner at a time."""
    cell = box / n
    out = np.zeros((n, n, n))
    for x, w in zip(positions, weights, strict=True):
        u = x / cell - 0.5
        base = np.floor(u).astype(int)
        frac = u - base
        for corner in np.ndindex(2, 2, 2):
            c = np.array(corner)
            weight = np.prod(np.where(c == 1, frac, 1 - frac))
            out[tuple((base + c) % n)] += w * weight
    return out


@pytest.fixture
def particles():
    rng = np.random.default_rng(42)
    # Include positions outside [0, box): they must wrap periodically.
    positions = rng.uniform(-3.0, 13.0, (3000, 3))
    weights = rng.uniform(0.5, 1.5, 3000)
    return positions, weights


@pytest.mark.parametrize("n", [6, 7])  # even and odd meshes (odd: the wrap slab)
def test_paint_matches_brute_force(particles, n):
    positions, weights = particles
    mesh = _cic.paint(positions, n, 10.0, weights=weights)
    ref = _brute_force_paint(positions, n, 10.0, weights)
    # Same float64 arithmetic, different summation order: rounding only.
    np.testing.assert_allclose(mesh, ref, rtol=0, atol=1e-12)
    assert mesh.sum() == pytest.approx(weights.sum(), rel=1e-13)
    twin = reference.paint(positions, n, 10.0, weights=weights)
    np.testing.assert_allclose(twin, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mesh, twin, rtol=0, atol=1e-12)


def test_paint_matches_reference_in_float32(particles):
    # float32 weights and sums, in a different order: a few float32 roundings of
    # the cell totals (up to ~20 particles a cell here).
    positions, weights = particles
    mesh = _cic.paint(positions, 9, 10.0, weights=weights, dtype=np.float32)
    twin = reference.paint(positions, 9, 10.0, weights=weights, dtype=np.float32)
    assert mesh.dtype == twin.dtype == np.float32
    np.testing.assert_allclose(mesh, twin, rtol=1e-5, atol=1e-5)


def test_readout_is_adjoint_of_paint(particles):
    positions, weights = particles
    rng = np.random.default_rng(1)
    field = rng.standard_normal((8, 8, 8))
    lhs = np.sum(_cic.paint(positions, 8, 10.0, weights=weights) * field)
    rhs = np.sum(weights * reference.readout(field, positions, 10.0))
    assert lhs == pytest.approx(rhs, rel=1e-12)
    lhs = np.sum(reference.paint(positions, 8, 10.0, weights=weights) * field)
    assert lhs == pytest.approx(rhs, rel=1e-12)


def test_readout_of_linear_field_is_exact():
    # CIC interpolation reproduces a field linear in x between cell centres.
    n, box = 8, 8.0
    centres = np.arange(n) + 0.5
    field = np.broadcast_to(centres[None, :, None] * 2.0, (n, n, n)).copy()
    positions = np.array([[1.0, 2.2, 3.3], [4.0, 5.9, 0.7]])
    np.testing.assert_allclose(reference.readout(field, positions, box), 2 * positions[:, 1])


def test_paint_lattice_equals_paint_of_positions():
    n_side, box = 6, 12.0
    rng = np.random.default_rng(3)
    displacement = rng.normal(0, 1.5, (n_side**3, 3)).astype(np.float32)
    index = np.indices((n_side,) * 3).reshape(3, -1).T
    positions = (index + 0.5) * (box / n_side) + displacement.astype(np.float64) + 0.25
    mesh = _cic.paint_lattice(displacement, n_side, 12, box, dtype=np.float64, offset=0.25)
    np.testing.assert_allclose(mesh, reference.paint(positions, 12, box), atol=1e-12)
    # The readout at lattice particles: a kick from zero momentum by a force that
    # is ``field`` along y and zero along x and z, without drift.
    field = rng.standard_normal((12, 12, 12))
    out = np.zeros((n_side**3, 3))
    zero = np.zeros_like(field)
    _cic.kick_drift_lattice((zero, field, zero), displacement, n_side, box, out, 2.0, 0.0, 0.25)
    expected = 2.0 * reference.readout(field, positions, box)
    np.testing.assert_allclose(out[:, 1], expected, atol=1e-12)
    assert not out[:, [0, 2]].any()


def test_paint_bit_identical_for_any_thread_count(particles):
    positions, weights = particles
    positions = np.concatenate([positions] * 20)
    weights = np.concatenate([weights] * 20)
    saved = numba.get_num_threads()
    try:
        results = []
        for threads in sorted({1, 2, saved}):
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            results.append(_cic.paint(positions, 16, 10.0, weights=weights, dtype=np.float32))
    finally:
        numba.set_num_threads(saved)
    for other in results[1:]:
        assert np.array_equal(results[0], other)


@pytest.mark.parametrize("chunk", [3, 4, 5, 8, 64])
@pytest.mark.parametrize("mesh_factor", [1, 2])
def test_chunked_lattice_paint_equals_paint_of_positions(chunk, mesh_factor):
    # Chunks of a few planes with displacements of several cells and some of 20
    # cells: many particles fall outside their chunk's window and are painted
    # afterwards; the mesh must still be the brute CIC sum. spill_fraction huge:
    # the skipped list overflows and the chunk is rescanned instead.
    n_side, box = 24, 30.0
    rng = np.random.default_rng(3)
    displacement = rng.normal(0, 2.0, (n_side**3, 3)).astype(np.float32)
    displacement[::97] += 25.0
    displacement[::89] -= 70.0  # more than two boxes: the general periodic wrap
    index = np.indices((n_side,) * 3).reshape(3, -1).T
    offset = 0.25 if mesh_factor == 1 else 0.0
    positions = (index + 0.5) * (box / n_side) + displacement.astype(np.float64) + offset
    n_mesh = n_side * mesh_factor
    twin = reference.paint(positions, n_mesh, box)
    mesh = _cic.paint_lattice(
        displacement, n_side, n_mesh, box, dtype=np.float64, offset=offset, chunk=chunk
    )
    np.testing.assert_allclose(mesh, twin, rtol=0, atol=1e-12)
    step, origin, inv_cell = _cic._lattice_geometry(n_side, n_mesh, box, offset)
    rescanned = np.zeros_like(mesh)
    _cic._paint_lattice_chunked(
        displacement, n_side, step, origin, inv_cell, rescanned, chunk, spill_fraction=10**9
    )
    assert np.array_equal(rescanned, mesh)  # same particles, same order


def test_lattice_chunk_windows_never_share_a_plane():
    # The chunks of one pass (even ones, odd ones; an odd count's last chunk alone) run
    # at once: their written planes [lo, hi + 1] must be pairwise disjoint, periodically,
    # and together the windows must cover every plane.
    import itertools

    for n_side, n_mesh, chunk in [(256, 256, 32), (96, 192, 32), (100, 100, 7), (48, 48, 16)]:
        step, origin, _ = _cic._lattice_geometry(n_side, n_mesh, 100.0, 0.0)
        _, lo, hi = _cic._lattice_chunks(n_side, n_mesh, step, origin, chunk)
        n_chunks = len(lo)
        assert n_chunks >= 3
        planes = [
            {int(p) % n_mesh for p in range(int(a), int(b) + 2)}
            for a, b in zip(lo, hi, strict=True)
        ]
        paired = n_chunks - n_chunks % 2
        for parity in range(2):
            for a, b in itertools.combinations(range(parity, paired, 2), 2):
                assert not planes[a] & planes[b], (n_side, a, b)
        assert set().union(*planes) == set(range(n_mesh))


def test_chunked_lattice_paint_bit_identical_for_any_thread_count():
    n_side, box = 40, 50.0
    displacement = np.random.default_rng(4).normal(0, 3.0, (n_side**3, 3)).astype(np.float32)
    saved = numba.get_num_threads()
    try:
        results = []
        for threads in sorted({1, 2, saved}):
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            results.append(_cic.paint_lattice(displacement, n_side, n_side, box, chunk=4))
    finally:
        numba.set_num_threads(saved)
    for other in results[1:]:
        assert np.array_equal(results[0], other)


@numba.njit
def _corners(u, n, branch_free):
    """(lower, upper, lower weight, upper weight) of ``cic_weights`` in float64."""
    out = np.empty((len(u), 4))
    for p in range(len(u)):
        lower, upper, w0, w1 = reference.cic_weights(u[p], n, 1.0 / n, np.float64, branch_free)
        out[p, 0], out[p, 1], out[p, 2], out[p, 3] = lower, upper, w0, w1
    return out


@numba.njit
def _stencils(uvw, n, branch_free):
    out = np.empty((len(uvw), 14))
    for p in range(len(uvw)):
        s = _cic._stencil(uvw[p, 0], uvw[p, 1], uvw[p, 2], n, 1.0 / n, np.float32, branch_free)
        out[p, 0], out[p, 1], out[p, 2], out[p, 3] = s[0], s[1], s[2], s[3]
        out[p, 4], out[p, 5], out[p, 6], out[p, 7] = s[4], s[5], s[6], s[7]
        out[p, 8], out[p, 9], out[p, 10], out[p, 11] = s[8], s[9], s[10], s[11]
        out[p, 12], out[p, 13] = s[12], s[13]
    return out


def _modulo_stencils(uvw, n):
    """The :func:`_cic._stencil` rows by numpy's floor and modulo (float32 weights)."""
    lower = np.floor(uvw) % n
    upper = (lower + 1) % n
    d = (uvw - np.floor(uvw)).astype(np.float32)
    w0, w1 = np.float32(1) - d, d
    (i0, j0, k0), (i1, j1, k1) = lower.T, upper.T
    cells = [(i, j, k) for i in (i0, i1) for j in (j0, j1) for k in (k0, k1)]
    offsets = [(i * n + j) * n + k for i, j, k in cells]
    plane = [w0[:, 1] * w0[:, 2], w0[:, 1] * w1[:, 2], w1[:, 1] * w0[:, 2], w1[:, 1] * w1[:, 2]]
    return np.stack([*offsets, w0[:, 0], w1[:, 0], *plane], axis=1)


@pytest.mark.parametrize("n", [7, 12, 256])
def test_branch_free_corner_equals_modulo_corner(n):
    # The branch-free wrap (quotient from the rounded 1/n, corrected by a cell),
    # and the scalar loops' test that skips it, must give the cell of floor(u) mod n
    # and the weight u - floor(u) exactly, at the awkward values too: multiples of
    # n, just below them, far images.
    rng = np.random.default_rng(n)
    edges = np.array([0.0, -0.0, n, -n, 3 * n, n - 1e-13, -1e-13, 1e-300, 2.0**40 * n + 0.5])
    edges = np.concatenate([edges, -edges, edges + 0.5, np.arange(-3 * n, 3 * n) - 1e-9])
    u = np.concatenate([edges, rng.uniform(-5 * n, 5 * n, 5000), rng.normal(0, 1e9, 500)])
    got, scalar = _corners(u, n, True), _corners(u, n, False)
    assert np.array_equal(got, scalar)
    d = u - np.floor(u)
    modulo = np.stack([np.floor(u) % n, (np.floor(u) % n + 1) % n, 1 - d, d], axis=1)
    assert np.array_equal(got, modulo)
    uvw = rng.uniform(-2 * n, 3 * n, (3000, 3))
    assert np.array_equal(_stencils(uvw, n, True), _stencils(uvw, n, False))
    assert np.array_equal(_stencils(uvw, n, True), _modulo_stencils(uvw, n))


def test_branch_free_corner_stays_on_the_mesh_for_non_finite_input():
    # A NaN or inf position must not turn into an index outside the mesh.
    for branch_free in (True, False):
        cells = _corners(np.array([np.nan, np.inf, -np.inf]), 8, branch_free)[:, :2]
        assert np.array_equal(cells, [[0, 1], [0, 1], [0, 1]])


@pytest.mark.parametrize("mesh_factor", [1, 2])
def test_kick_drift_lattice_equals_readout_of_positions(mesh_factor):
    # Brute twin: p += kick * F_c(x) read by the explicit-position CIC, then
    # x += drift * p, for particles spread over several cells and some beyond a box.
    n_side, box = 10, 20.0
    n_mesh = n_side * mesh_factor
    rng = np.random.default_rng(7)
    displacement = rng.normal(0, 3.0, (n_side**3, 3))
    displacement[::37] += 2.5 * box
    displacement[::41] -= 1.7 * box
    momentum = rng.normal(0, 1.0, (n_side**3, 3))
    force = tuple(rng.standard_normal((n_mesh,) * 3) for _ in range(3))
    offset = 0.25 if mesh_factor == 1 else 0.0
    index = np.indices((n_side,) * 3).reshape(3, -1).T
    positions = (index + 0.5) * (box / n_side) + displacement + offset
    kick, drift = 0.7, -0.3
    readout = np.stack([reference.readout(f, positions, box) for f in force], 1)
    expected_p = momentum + kick * readout
    expected_x = displacement + drift * expected_p
    _cic.kick_drift_lattice(force, displacement, n_side, box, momentum, kick, drift, offset)
    np.testing.assert_allclose(momentum, expected_p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(displacement, expected_x, rtol=0, atol=1e-12)
    before = displacement.copy()
    _cic.kick_drift_lattice(force, displacement, n_side, box, momentum, kick, 0.0, offset)
    assert np.array_equal(displacement, before)  # drift 0: positions untouched


def test_lattice_kernels_match_reference_in_float32():
    # The PM's own dtypes: float32 displacements, momenta and meshes. The fast
    # kernels form u from the lattice geometry, the twins from positions, so a
    # float32 weight can differ by an ulp; the paint also sums in another order.
    n_side, box, offset = 12, 18.0, 0.75
    rng = np.random.default_rng(11)
    displacement = rng.normal(0, 2.0, (n_side**3, 3)).astype(np.float32)
    momentum = rng.normal(0, 1.0, (n_side**3, 3)).astype(np.float32)
    index = np.indices((n_side,) * 3).reshape(3, -1).T
    positions = (index + 0.5) * (box / n_side) + displacement.astype(np.float64) + offset
    mesh = _cic.paint_lattice(displacement, n_side, n_side, box, offset=offset)
    assert mesh.dtype == np.float32
    twin = reference.paint(positions, n_side, box, dtype=np.float32)
    np.testing.assert_allclose(mesh, twin, rtol=0, atol=1e-5)
    force = tuple(rng.standard_normal((n_side,) * 3).astype(np.float32) for _ in range(3))
    readout = np.stack([reference.readout(f, positions, box) for f in force], 1)
    expected_p = momentum + 0.7 * readout.astype(np.float64)
    expected_x = displacement + 0.2 * expected_p.astype(np.float32).astype(np.float64)
    _cic.kick_drift_lattice(force, displacement, n_side, box, momentum, 0.7, 0.2, offset)
    np.testing.assert_allclose(momentum, expected_p, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(displacement, expected_x, rtol=1e-6, atol=1e-6)
