"""The FoF tracers of the bias model the calibration never saw are the project's one FoF
(bullseye.tracers.find_halos): the same particles as the scipy groups they used before
(cKDTree pairs and connected components, kept here as the reference)."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

import bullseye
from bullseye.tracers import fof_members


def _scipy_fof_tracers(snapshot, min_group_size, linking_length=0.2):
    """fof_members.fof_tracers as it was before the one FoF (0.8.0)."""
    box = float(snapshot.box_size)
    position = np.asarray(snapshot.position, dtype=np.float64) % box
    position[position >= box] = 0.0
    n = len(position)
    link = linking_length * box / n ** (1 / 3)
    pairs = cKDTree(position, boxsize=box).query_pairs(link, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), (n, n))
    labels = connected_components(graph, directed=False)[1]
    return np.bincount(labels)[labels] >= min_group_size


@pytest.fixture(scope="module")
def snapshot():
    config = bullseye.SimulationConfig(n_side=32, box_size=42.667, steps=10, seed=2)
    return bullseye.simulate(bullseye.PAPER_LOW, config)


@pytest.mark.parametrize("min_group_size", [5, fof_members.MIN_GROUP_SIZE, 20])
def test_fof_tracers_are_the_particles_of_the_groups_before(snapshot, min_group_size):
    tags = fof_members.fof_tracers(snapshot, min_group_size)
    assert 0 < tags.sum() < len(tags)  # a clustered box: some groups, not all particles
    np.testing.assert_array_equal(tags, _scipy_fof_tracers(snapshot, min_group_size))
