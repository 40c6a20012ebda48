"""The ``fof`` kind: friends-of-friends groups against a brute-force O(N^2) twin across the
periodic boundary, and the members of groups above a size."""

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from _snapshots import points_snapshot
from bullseye import BullseyeError
from bullseye.tracers import fof_members, halos, make_tracers


def _brute_force_labels(position, box_size, linking_length):
    """Groups from every pair's minimum-image distance (O(N^2))."""
    d = position[:, None, :] - position[None, :, :]
    d -= box_size * np.round(d / box_size)
    friends = np.sqrt(np.sum(d**2, axis=-1)) < linking_length
    return connected_components(friends, directed=False)[1]


def _same_partition(a, b):
    """True when two labelings put the same particles together."""
    pairs = {(x, y) for x, y in zip(a.tolist(), b.tolist(), strict=True)}
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


def test_fof_groups_match_a_brute_force_twin_across_the_periodic_boundary():
    rng = np.random.default_rng(3)
    box = 10.0
    # clumps straddling the faces and corners, and a uniform background
    centres = np.array([[0.1, 5.0, 5.0], [9.9, 9.9, 0.05], [5.0, 5.0, 5.0]])
    clumps = [c + 0.3 * rng.standard_normal((40, 3)) for c in centres]
    position = np.concatenate([*clumps, rng.uniform(0, box, (300, 3))]) % box
    for linking in (0.2, 0.5, 0.9):
        fast = halos.fof_labels(position, box, linking)
        slow = _brute_force_labels(position, box, linking)
        assert _same_partition(fast, slow), linking
    # a clump cut by a face is one group only with the periodic wrap
    labels = halos.fof_labels(position, box, 0.5)
    assert len(set(labels[:40].tolist())) < 5


def test_fof_tracers_keep_the_groups_above_the_size():
    rng = np.random.default_rng(5)
    box = 32.0
    clump = 16.0 + 0.05 * rng.standard_normal((30, 3))  # one tight group of 30
    lattice = (np.indices((16, 16, 16)).reshape(3, -1).T + 0.5) * 2.0  # spacing 2 > 0.2 * 2
    snapshot = points_snapshot(np.concatenate([clump, lattice]) % box, box)
    tags = fof_members.fof_tracers(snapshot, min_group_size=20)
    assert tags[:30].all() and not tags[30:].any()
    assert not fof_members.fof_tracers(snapshot, min_group_size=31).any()


def test_the_kind_keeps_the_member_particles_and_refuses_a_bad_linking_length():
    rng = np.random.default_rng(5)
    clump = 16.0 + 0.05 * rng.standard_normal((30, 3))
    lattice = (np.indices((16, 16, 16)).reshape(3, -1).T + 0.5) * 2.0
    snapshot = points_snapshot(np.concatenate([clump, lattice]) % 32.0, 32.0)
    tracers = make_tracers(snapshot, "fof", min_group_size=20)
    np.testing.assert_array_equal(tracers.position, snapshot.position[:30])
    with pytest.raises(BullseyeError, match="linking length"):
        make_tracers(snapshot, "fof", linking_length=1.5)
