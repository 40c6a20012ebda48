"""Clusters and spanning filling factors: breadth-first and scipy twins, brute force
over every threshold, and fields whose answer is known."""

from collections import deque

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from bullseye import BullseyeError, clusters, spanning_filling_factor
from bullseye.stats import percolation
from bullseye.stats.thresholds import filling_factor_threshold

EDGES = ((-1, 0), (1, 0), (0, -1), (0, 1))
DIAGONALS = ((1, 1), (-1, -1), (1, -1), (-1, 1))


def _neighbours(field, threshold, i, j, periodic):
    """Occupied neighbours of (i, j) with the lattice step to each (Dominik & Shandarin)."""
    n0, n1 = field.shape
    for d0, d1 in EDGES + DIAGONALS:
        ii, jj = i + d0, j + d1
        if not periodic and not (0 <= ii < n0 and 0 <= jj < n1):
            continue
        ii, jj = ii % n0, jj % n1
        if not field[ii, jj] > threshold:
            continue
        if d0 and d1:
            # The 2x2 block shared by the pair, summed from its lower corner in
            # the order the definition lists it (so that rounding matches).
            bi, bj = (i if d0 > 0 else ii), (j if d1 > 0 else jj)
            bi1, bj1 = (bi + 1) % n0, (bj + 1) % n1
            total = field[bi, bj] + field[bi1, bj] + field[bi, bj1] + field[bi1, bj1]
            if not 0.25 * total > threshold:
                continue
        yield ii, jj, d0, d1


def twin_clusters(field, threshold, periodic=False):
    """Breadth-first labelling, numbered in order of first cell in C order.

    Also returns, per label, whether the cluster winds round the torus along
    each axis: two routes to one cell whose unwrapped positions differ."""
    n0, n1 = field.shape
    labels = np.zeros((n0, n1), dtype=int)
    winds = {}
    count = 0
    for i in range(n0):
        for j in range(n1):
            if labels[i, j] or not field[i, j] > threshold:
                continue
            count += 1
            labels[i, j] = count
            position = {(i, j): (i, j)}
            wind = [False, False]
            queue = deque([(i, j)])
            while queue:
                a, b = queue.popleft()
                for c, d, d0, d1 in _neighbours(field, threshold, a, b, periodic):
                    reached = (position[a, b][0] + d0, position[a, b][1] + d1)
                    if labels[c, d] == 0:
                        labels[c, d] = count
                        position[c, d] = reached
                        queue.append((c, d))
                    elif reached != position[c, d]:
                        wind[0] |= reached[0] != position[c, d][0]
                        wind[1] |= reached[1] != position[c, d][1]
            winds[count] = wind
    return labels, count, winds


def twin_spanning(field, axis, periodic=False):
    """Brute force over every filling factor k/N, clusters labelled afresh each time."""
    n = field.size
    for k in range(1, n):
        threshold = filling_factor_threshold(field, k / n)
        labels, count = clusters(field, threshold, periodic)
        if count == 0:  # tied values: nothing strictly above this threshold
            continue
        sizes = np.bincount(labels.ravel(), minlength=count + 1)[1:]
        largest = np.flatnonzero(sizes == sizes.max()) + 1
        if periodic:
            winds = twin_clusters(field, threshold, periodic)[2]
            if any(winds[label][axis] for label in largest):
                return k / n
            continue
        faces = (labels[0], labels[-1]) if axis == 0 else (labels[:, 0], labels[:, -1])
        if any(np.isin(label, faces[0]) and np.isin(label, faces[1]) for label in largest):
            return k / n
    # At k = N every cell is occupied and one cluster fills (and wraps) the slice.
    labels, count, winds = twin_clusters(field, field.min() - 1, periodic)
    assert count == 1 and (winds[1][axis] if periodic else True)
    return 1.0


def scipy_clusters(field, threshold):
    """Dominik & Shandarin clusters without wrap-around from scipy alone: the
    4-connected components of ``scipy.ndimage.label``, merged across each
    diagonal pair whose 2x2 block mean is above the threshold (connected
    components of the graph of those merges). Returns a component id per cell,
    -1 where unoccupied."""
    occupied = field > threshold
    four, count = ndimage.label(occupied)
    # Summed in the order of the definition, from the lower corner (rounding matches).
    means = 0.25 * (field[:-1, :-1] + field[1:, :-1] + field[:-1, 1:] + field[1:, 1:])
    main = (means > threshold) & occupied[:-1, :-1] & occupied[1:, 1:]
    anti = (means > threshold) & occupied[1:, :-1] & occupied[:-1, 1:]
    a = np.concatenate([four[:-1, :-1][main], four[1:, :-1][anti]])
    b = np.concatenate([four[1:, 1:][main], four[:-1, 1:][anti]])
    merges = coo_matrix((np.ones(a.size), (a, b)), shape=(count + 1, count + 1))
    component = connected_components(merges, directed=False)[1]
    return np.where(occupied, component[four], -1)


def brute_force_spanning(field, axis, periodic=False):
    """phi_axis from clusters found afresh at every filling factor k/N, independently
    of bullseye's union-find: scipy twin (faces), breadth-first twin (windings)."""
    n = field.size
    for k in range(1, n):
        threshold = filling_factor_threshold(field, k / n)
        if periodic:
            labels, _, winds = twin_clusters(field, threshold, periodic=True)
            labels = np.where(labels > 0, labels, -1)
        else:
            labels = scipy_clusters(field, threshold)
        ids, sizes = np.unique(labels[labels >= 0], return_counts=True)
        if ids.size == 0:  # tied values: nothing strictly above this threshold
            continue
        for label in ids[sizes == sizes.max()]:
            if periodic:
                spans = winds[label][axis]
            else:
                mask = np.moveaxis(labels == label, axis, 0)
                spans = mask[0].any() and mask[-1].any()
            if spans:
                return k / n
    return 1.0


def same_partition(labels, twin):
    """Whether bullseye's labels (0 unoccupied) and a twin's (-1 unoccupied) group the
    occupied cells alike: the pairs (label, twin label) are a one-to-one map."""
    occupied = labels > 0
    if not np.array_equal(occupied, twin >= 0):
        return False
    if not occupied.any():
        return True
    pairs = np.unique(np.stack([labels[occupied], twin[occupied]]), axis=1)
    return pairs.shape[1] == np.unique(pairs[0]).size == np.unique(pairs[1]).size


def random_field(rng, max_side):
    """Gaussian, smoothed, float32-valued or few-valued (ties) random field."""
    shape = (rng.integers(2, max_side + 1), rng.integers(2, max_side + 1))
    kind = rng.integers(4)
    field = rng.standard_normal(shape)
    if kind == 1:
        return ndimage.gaussian_filter(field, 1.5, mode="wrap")
    if kind == 2:
        return field.astype(np.float32).astype(np.float64)
    if kind == 3:
        return rng.integers(0, 3, shape) * 0.5
    return field


@pytest.mark.parametrize("seed", range(20))
def test_clusters_match_scipy_label_with_diagonal_rule(seed):
    rng = np.random.default_rng(3000 + seed)
    field = random_field(rng, 30)
    for phi in (0.2, 0.45, 0.6, 0.8):
        threshold = filling_factor_threshold(field, phi)
        labels, count = clusters(field, threshold)
        twin = scipy_clusters(field, threshold)
        assert count == np.unique(twin[twin >= 0]).size
        assert same_partition(labels, twin)


@pytest.mark.parametrize("seed", range(30))
def test_spanning_matches_scipy_brute_force_over_every_threshold(seed):
    # Up to 30 x 30 cells, so that clusters merge many times over before spanning.
    rng = np.random.default_rng(4000 + seed)
    field = random_field(rng, 30 if seed % 3 == 0 else 10)
    for axis in (0, 1):
        assert spanning_filling_factor(field, axis) == brute_force_spanning(field, axis)


@pytest.mark.parametrize("seed", range(20))
def test_periodic_spanning_matches_breadth_first_windings(seed):
    rng = np.random.default_rng(5000 + seed)
    field = random_field(rng, 9)
    for axis in (0, 1):
        assert spanning_filling_factor(field, axis, periodic=True) == brute_force_spanning(
            field, axis, periodic=True
        )


@pytest.mark.parametrize("periodic", [False, True])
def test_sweep_with_64_bit_state_matches_32_bit(periodic):
    # Slices of 2^25 cells or more get an int64 state (sizes packed above 6 flag
    # bits); the same kernel must give the same answer with either width.
    rng = np.random.default_rng(6)
    for _ in range(6):
        field = ndimage.gaussian_filter(rng.standard_normal((40, 33)), 1.5, mode="wrap")
        order = percolation._descending_order(field)
        events = percolation._saddle_events(field, periodic)
        answers = []
        for dtype in (np.int32, np.int64):
            state, offset = percolation._lattice(field.shape, periodic)
            answers.append(
                percolation._sweep(field, order, None, *events, state.astype(dtype), offset)
            )
        assert answers[0] == answers[1]
        phi = (
            spanning_filling_factor(field, 0, periodic),
            spanning_filling_factor(field, 1, periodic),
        )
        assert phi == (answers[0][0] / field.size, answers[0][1] / field.size)


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("seed", range(12))
def test_clusters_match_breadth_first_twin(seed, periodic):
    rng = np.random.default_rng(seed)
    field = rng.standard_normal((rng.integers(2, 12), rng.integers(2, 12)))
    for phi in (0.2, 0.45, 0.6, 0.8):
        threshold = filling_factor_threshold(field, phi)
        labels, count = clusters(field, threshold, periodic)
        twin_labels, twin_count, _ = twin_clusters(field, threshold, periodic)
        assert count == twin_count
        np.testing.assert_array_equal(labels, twin_labels)


def test_diagonal_rule_both_ways():
    field = np.array([[1.0, 0.0], [0.0, 1.0]])  # block mean 0.5
    assert clusters(field, 0.4)[1] == 1  # mean above: the diagonal pair joins
    assert clusters(field, 0.6)[1] == 2  # mean below: two clusters
    assert clusters(field[::-1], 0.4)[1] == 1  # the other diagonal
    assert clusters(field[::-1], 0.6)[1] == 2


def test_a_block_mean_equal_to_the_threshold_does_not_join():
    # "Above" is strict for block means too. Values 3 > 2 > 1 > 0 with the 3 and
    # 2 on a diagonal: at level k = 2 the threshold is (2 + 1) / 2 = 1.5, exactly
    # their block's mean (2 + 3 + 1 + 0) / 4, so they join only at k = 3, when
    # the 1 comes in. The four orientations put the later cell (the 2) at each
    # corner, so each of the sweep's four diagonal tests sees the tie.
    base = np.array([[2.0, 0.0], [1.0, 3.0]])
    for field in (base, base[::-1], base[:, ::-1], base[::-1, ::-1]):
        assert clusters(field, 1.5)[1] == 2
        for axis in (0, 1):
            assert spanning_filling_factor(field, axis) == 3 / 4
            assert brute_force_spanning(field, axis) == 3 / 4


def test_clusters_bracketed_by_scipy_4_and_8_connectivity():
    rng = np.random.default_rng(5)
    field = ndimage.gaussian_filter(rng.standard_normal((40, 40)), 1.5)
    for phi in (0.2, 0.4, 0.6):
        threshold = filling_factor_threshold(field, phi)
        occupied = field > threshold
        _, four = ndimage.label(occupied)
        _, eight = ndimage.label(occupied, structure=np.ones((3, 3)))
        count = clusters(field, threshold)[1]
        assert eight <= count <= four
    binary = rng.random((30, 30)) < 0.5
    # Every block holding a diagonal pair has mean >= (2 * 3 + 2 * 0.9) / 4 > 0.99:
    # diagonals always join, as in 8-connectivity.
    lifted = np.where(binary, 3.0, 0.9)
    _, eight = ndimage.label(binary, structure=np.ones((3, 3)))
    assert clusters(lifted, 0.99)[1] == eight
    # A diagonal-only pair's block mean is (2 - 200) / 4: never joins, 4-connectivity.
    high = np.where(binary, 1.0, -100.0)
    _, four = ndimage.label(binary)
    assert clusters(high, 0.5)[1] == four


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("seed", range(25))
def test_spanning_matches_brute_force(seed, periodic):
    rng = np.random.default_rng(1000 + seed)
    field = rng.standard_normal((rng.integers(2, 9), rng.integers(2, 9)))
    if seed % 5 == 0:
        field = ndimage.gaussian_filter(field, 1.0, mode="wrap")
    for axis in (0, 1):
        assert spanning_filling_factor(field, axis, periodic) == twin_spanning(
            field, axis, periodic
        )


@pytest.mark.parametrize("periodic", [False, True])
@pytest.mark.parametrize("seed", range(12))
def test_spanning_with_ties_and_float32_values_matches_brute_force(seed, periodic):
    # Few distinct values: many tied cells and tied 2x2 means, which the sweep's
    # packed-key sort may order either way; and float32 values in a float64 array
    # (how slices are stored), the sort's fast path.
    rng = np.random.default_rng(2000 + seed)
    shape = (rng.integers(2, 9), rng.integers(2, 9))
    if seed % 2:
        field = rng.integers(0, 4, shape).astype(np.float64)
    else:
        field = rng.standard_normal(shape).astype(np.float32).astype(np.float64)
    for axis in (0, 1):
        assert spanning_filling_factor(field, axis, periodic) == twin_spanning(
            field, axis, periodic
        )


def test_a_column_spans_when_complete():
    n = 10
    field = np.random.default_rng(0).uniform(0, 1, (n, n))
    field[:, 3] = 5.0 + np.arange(n) / 100
    assert spanning_filling_factor(field, 0) == n / n**2
    assert spanning_filling_factor(field, 0, periodic=True) == n / n**2
    assert spanning_filling_factor(field, 1) > n / n**2


def test_largest_cluster_can_stop_spanning():
    # A filament down column 0 (8 cells, spanning axis 0) and, apart from it, a
    # blob that grows past it without touching the faces of axis 0.
    field = np.zeros((8, 8))
    field[:, 0] = 10.0 + np.arange(8) / 100
    blob = [(3, 4), (3, 5), (4, 4), (4, 5), (2, 4), (5, 5), (3, 3), (4, 6), (2, 5)]
    for rank, (i, j) in enumerate(blob):
        field[i, j] = 9.0 - rank / 100
    n = field.size
    assert spanning_filling_factor(field, 0) == 8 / n
    # At 17/n the blob (9 cells) is the largest and does not span: not monotonic.
    threshold = filling_factor_threshold(field, 17 / n)
    labels, count = clusters(field, threshold)
    sizes = np.bincount(labels.ravel())[1:]
    largest = np.argmax(sizes) + 1
    assert sizes.max() == 9 and not (labels[0] == largest).any()


def test_periodic_needs_a_winding_not_two_faces():
    # Column 2 fills from both ends of axis 0: its first two cells are joined
    # across the wrap and touch both faces, yet the cluster winds round the torus
    # only when the column is complete (k = 6), as the face test does without wrap.
    field = np.zeros((6, 6))
    field[[0, 5, 4, 3, 2, 1], 2] = [5.0, 4.0, 3.5, 3.0, 2.0, 1.0]
    n = field.size
    labels, _ = clusters(field, filling_factor_threshold(field, 2 / n), periodic=True)
    assert labels[0, 2] == labels[5, 2] != 0
    assert spanning_filling_factor(field, 0, periodic=True) == 6 / n
    assert spanning_filling_factor(field, 0) == 6 / n


@pytest.mark.parametrize("periodic", [False, True])
def test_transposition_and_reflection_invariance(periodic):
    rng = np.random.default_rng(9)
    field = ndimage.gaussian_filter(rng.standard_normal((48, 40)), 2.0, mode="wrap")
    phi0 = spanning_filling_factor(field, 0, periodic)
    phi1 = spanning_filling_factor(field, 1, periodic)
    assert spanning_filling_factor(field.T, 1, periodic) == phi0
    assert spanning_filling_factor(field.T, 0, periodic) == phi1
    assert spanning_filling_factor(field[::-1], 0, periodic) == phi0
    assert spanning_filling_factor(field[:, ::-1], 1, periodic) == phi1
    for phi in (phi0, phi1):
        assert 0 < phi <= 1 and phi * field.size == round(phi * field.size)


def test_isotropic_field_spans_near_one_half():
    # Gaussian fields are symmetric under sign flip and, with the 2x2 rule, the
    # occupied and empty sets are dual: the spanning filling factor sits near 1/2,
    # equal along both axes within the scatter between fields.
    rng = np.random.default_rng(4)
    phis = []
    for _ in range(8):
        field = ndimage.gaussian_filter(rng.standard_normal((96, 96)), 2.0, mode="wrap")
        phis.append([spanning_filling_factor(field, a) for a in (0, 1)])
    phis = np.array(phis)
    difference = phis[:, 0] - phis[:, 1]
    assert abs(difference.mean()) < 4 * difference.std(ddof=1) / np.sqrt(len(difference))
    assert abs(phis.mean() - 0.5) < 0.05


def test_bad_arguments():
    with pytest.raises(BullseyeError):
        spanning_filling_factor(np.zeros((4, 4)), 2)
    with pytest.raises(BullseyeError):
        spanning_filling_factor(np.zeros((1, 4)), 0)
    with pytest.raises(BullseyeError):
        clusters(np.zeros(4), 0.0)
