"""Member particles of friends-of-friends groups: the ``fof`` tracer kind.

The particles of friends-of-friends groups (Davis et al. 1985, ApJ 292, 371) of at
least a minimum membership, the linking length in units of the mean interparticle
spacing; a bias model the calibration never saw (issue 14).

The groups are the project's one friends-of-friends (:func:`bullseye.tracers.halos.find_halos`,
exact: every pair within the linking length), here at a smaller minimum membership than the
halos of the galaxies.
"""

from .._errors import BullseyeError
from .halos import find_halos
from .kind import TracerKind

#: Linking length of the groups, in units of the mean interparticle spacing.
LINKING_LENGTH = 0.2
#: Default smallest group (particles) of the FoF tracers: b = 1.93 (sigma8 ratio), tracer
#: fraction 0.34, in a 128^3-particle 170.667 Mpc/h box at Omega_m 0.3, sigma8 0.93 (5
#: particles give b = 1.87, 20 give 2.00, 80 give 2.41: the particles are too heavy for
#: groups of b 1.5).
MIN_GROUP_SIZE = 10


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
    halos = find_halos(snapshot, float(linking_length), int(min_group_size), keep_members=True)
    return halos.particle_halo >= 0


#: The ``fof`` tracer kind (:mod:`bullseye.tracers.registry`).
KIND = TracerKind(
    "fof",
    fof_tracers,
    {"min_group_size": MIN_GROUP_SIZE, "linking_length": LINKING_LENGTH},
    units={"min_group_size": "particles", "linking_length": "mean interparticle spacings"},
    description="member particles of friends-of-friends groups (Davis et al. 1985)",
    calibrated=False,
)
