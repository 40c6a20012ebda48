"""Point maps of one redshift-space slice: the particles Fig. 2 of the paper plots.

Thomas et al. (2003, Fig. 2) show the particles of one slice in redshift space,
a random subset at the number density of L* galaxies, so that the map looks as
a galaxy survey would. The slice here is the first mesh plane of constant z
(one cell thick), the line of sight x or y, in the plane.
"""

from dataclasses import dataclass

import numpy as np

from .._errors import BullseyeError
from .geometry import mesh_size
from .rsd import axis_index, redshift_space

#: Number density of L* galaxies (paper Fig. 2; docs/science.md sec. 7): mean separation
#: 3 Mpc/h (4.5 Mpc for h = 2/3), n = 0.037 h^3 / Mpc^3.
LSTAR_DENSITY = 0.037


@dataclass(frozen=True)
class PointMap:
    """The points of one slice.

    Attributes
    ----------
    position : (n, 2) float32
        Redshift-space (x, y) of the chosen particles, comoving Mpc/h, in [0, box_size).
    box_size : float
        Box side, comoving Mpc/h.
    cell_size : float
        Slice thickness (one mesh cell), comoving Mpc/h.
    line_of_sight : str
        ``"x"`` or ``"y"``.
    wanted : int
        Points the number density asks for; ``len(position)`` is less only when the
        slice holds fewer particles.
    """

    position: np.ndarray
    box_size: float
    cell_size: float
    line_of_sight: str
    wanted: int


def point_map(snapshot, tags=None, axis="x", cell_size=None, number_density=LSTAR_DENSITY, seed=0):
    """A random subset of the particles of one redshift-space slice (paper Fig. 2).

    Parameters
    ----------
    snapshot : Snapshot
        The particles (positions Mpc/h, peculiar velocities km/s).
    tags : (N,) bool or None
        Only these particles (a biased model); None for all.
    axis : {"x", "y"}
        Line of sight, in the plane of the slice.
    cell_size : float or None
        Mesh cell, Mpc/h (:func:`bullseye.fields.mesh.mesh_size`); None is the
        particle grid. The slice is the first plane, 0 <= z < cell_size.
    number_density : float
        Points per volume of the slice, h^3/Mpc^3 (default L* galaxies).
    seed : int
        Seed of the random subset.

    Returns
    -------
    PointMap
    """
    if axis_index(axis) == 2:
        raise BullseyeError("the point map is a plane of constant z: line of sight x or y")
    box = float(snapshot.box_size)
    cell = box / mesh_size(snapshot, cell_size)
    # Redshift space moves only the line-of-sight coordinate, so the slab's particles are
    # picked by their real z, and only those ~1/n of them are mapped.
    chosen = np.asarray(snapshot.position[:, 2], dtype=np.float64) < cell
    if tags is not None:
        chosen &= np.asarray(tags, dtype=bool)
    position = redshift_space(
        snapshot.position[chosen],
        snapshot.velocity[chosen],
        axis,
        snapshot.scale_factor,
        snapshot.cosmology(),
        snapshot.box_size,
    )
    slab = np.asarray(position, dtype=np.float64)[:, :2]
    wanted = int(round(number_density * box * box * cell))
    rng = np.random.default_rng(seed)
    if len(slab) > wanted:
        slab = slab[np.sort(rng.choice(len(slab), wanted, replace=False))]
    return PointMap(slab.astype(np.float32), box, cell, str(axis), wanted)
