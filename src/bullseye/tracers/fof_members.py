"""Member particles of friends-of-friends groups: the ``fof`` tracer kind.

The particles of friends-of-friends groups (Davis et al. 1985, ApJ 292, 371) of at
least a minimum membership, the linking length in units of the mean interparticle
spacing; a bias model the calibration never saw (issue 14).

The groups use scipy's cKDTree (periodic ``boxsize``) for the pairs closer than the
linking length and scipy.sparse.csgraph for their connected components: both are
dependencies already, exact (every pair within the linking length, no approximation),
and take seconds for 128^3 particles.
"""

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .._errors import BullseyeError
from .kind import TracerKind

#: Linking length of the groups, in units of the mean interparticle spacing.
LINKING_LENGTH = 0.2
#: Default smallest group (particles) of the FoF tracers: b = 1.93 (sigma8 ratio), tracer
#: fraction 0.34, in a 128^3-particle 170.667 Mpc/h box at Omega_m 0.3, sigma8 0.93 (5
#: particles give b = 1.87, 20 give 2.00, 80 give 2.41: the particles are too heavy for
#: groups of b 1.5).
MIN_GROUP_SIZE = 10


def fof_labels(position, box_size, linking_length):
    """Friends-of-friends group of each particle in a periodic box.

    Parameters
    ----------
    position : (N, 3) array
        Comoving positions, Mpc/h, in [0, box_size).
    box_size : float
        Box side, Mpc/h.
    linking_length : float
        Particles closer than this (Mpc/h, periodic distance) are friends.

    Returns
    -------
    (N,) int
        Group label per particle (0, 1, ...; a lone particle is a group of one).
    """
    position = np.asarray(position, dtype=np.float64) % float(box_size)
    position[position >= box_size] = 0.0  # float rounding: cKDTree wants [0, box)
    n = len(position)
    pairs = cKDTree(position, boxsize=float(box_size)).query_pairs(
        float(linking_length), output_type="ndarray"
    )
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), (n, n))
    _, labels = connected_components(graph, directed=False)
    return labels


def fof_tracers(snapshot, min_group_size=MIN_GROUP_SIZE, linking_length=LINKING_LENGTH):
    """Particles of groups of at least ``min_group_size`` members ((N,) bool).

    ``linking_length`` is in units of the mean interparticle spacing box / N^(1/3).
    """
    if not 0 < float(linking_length) < 1:
        raise BullseyeError(
            f"linking length must lie in (0, 1) mean spacings, got {linking_length}"
        )
    if int(min_group_size) < 1:
        raise BullseyeError(f"minimum group size must be >= 1 particle, got {min_group_size}")
    spacing = snapshot.box_size / snapshot.n_particles ** (1 / 3)
    labels = fof_labels(snapshot.position, snapshot.box_size, linking_length * spacing)
    sizes = np.bincount(labels)
    return sizes[labels] >= int(min_group_size)


#: The ``fof`` tracer kind (:mod:`bullseye.tracers.registry`).
KIND = TracerKind(
    "fof",
    fof_tracers,
    {"min_group_size": MIN_GROUP_SIZE, "linking_length": LINKING_LENGTH},
    units={"min_group_size": "particles", "linking_length": "mean interparticle spacings"},
    description="member particles of friends-of-friends groups (Davis et al. 1985)",
    calibrated=False,
)
