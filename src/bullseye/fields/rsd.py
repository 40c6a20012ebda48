"""Redshift space: move particles by their peculiar velocity along the line of sight.

A particle at comoving position x with peculiar velocity v (km/s, v = a dx/dt)
appears at redshift-space position s = x + (v . e) e / (a H(a)), e the unit
vector to the observer, H(a) = 100 E(a) km/s per Mpc/h (Kaiser 1987; docs/science.md
section 1). The plane-parallel (distant observer) version takes e fixed along a
box axis; the radial version takes e from an observer in the box. Both wrap the
result periodically, so the mapping only moves particles and conserves mass.
"""

import numpy as np

from .._errors import BullseyeError
from ..sim.snapshot import wrap_positions

#: Line-of-sight axis names and their array columns.
AXES = {"x": 0, "y": 1, "z": 2}


def axis_index(axis):
    """Column 0, 1 or 2 of a line-of-sight axis given as ``"x"``, ``"y"``, ``"z"`` or 0-2."""
    if isinstance(axis, str) and axis.lower() in AXES:
        return AXES[axis.lower()]
    if isinstance(axis, int | np.integer) and 0 <= int(axis) <= 2:
        return int(axis)
    raise BullseyeError(f"line-of-sight axis must be x, y or z, got {axis!r}")


def velocity_to_distance(scale_factor, cosmology):
    """The factor 1 / (a H(a)) that turns a peculiar velocity into a redshift-space shift.

    Parameters
    ----------
    scale_factor : float
        a of the snapshot.
    cosmology : Cosmology
        Its background; ``cosmology.hubble(a)`` is H(a) in km/s per Mpc/h.

    Returns
    -------
    float
        Shift per unit velocity in (Mpc/h) / (km/s).
    """
    a = float(scale_factor)
    if not a > 0:
        raise BullseyeError(f"scale factor must be positive, got {scale_factor}")
    hubble = float(cosmology.hubble(a))
    if not hubble > 0:
        raise BullseyeError(f"H(a = {a}) must be positive, got {hubble} km/s per Mpc/h")
    return 1.0 / (a * hubble)


def redshift_space(position, velocity, axis, scale_factor, cosmology, box_size):
    """Plane-parallel redshift-space positions, distortion along one box axis.

    Parameters
    ----------
    position : (N, 3) array
        Comoving positions in Mpc/h, in [0, box_size).
    velocity : (N, 3) array
        Peculiar velocities a dx/dt in km/s.
    axis : {"x", "y", "z"} or int
        The line of sight.
    scale_factor : float
        a of the snapshot.
    cosmology : Cosmology
        Background, for H(a).
    box_size : float
        Periodic box side in Mpc/h.

    Returns
    -------
    (N, 3) float32 array
        New positions in Mpc/h, wrapped into [0, box_size); the two transverse
        coordinates are copied unchanged. The shift is computed in float64.
    """
    i = axis_index(axis)
    shift = velocity_to_distance(scale_factor, cosmology)
    out = np.array(position, dtype=np.float32, copy=True)
    moved = np.asarray(position[:, i], dtype=np.float64) + shift * np.asarray(
        velocity[:, i], dtype=np.float64
    )
    np.mod(moved, float(box_size), out=moved)
    # Only the line-of-sight column moved: wrap just it (the rest came in wrapped).
    column = moved.astype(np.float32)
    column[column >= np.float32(box_size)] = 0
    out[:, i] = column
    return out


def redshift_space_radial(position, velocity, observer, scale_factor, cosmology, box_size):
    """Redshift-space positions seen by an observer inside the periodic box.

    Each particle moves along the unit vector e from the observer to its
    nearest periodic image by (v . e) / (a H(a)). A particle exactly at the
    observer does not move.

    Parameters
    ----------
    position : (N, 3) array
        Comoving positions in Mpc/h, in [0, box_size).
    velocity : (N, 3) array
        Peculiar velocities in km/s.
    observer : (3,) array
        Observer position in Mpc/h.
    scale_factor : float
        a of the snapshot.
    cosmology : Cosmology
        Background, for H(a).
    box_size : float
        Periodic box side in Mpc/h.

    Returns
    -------
    (N, 3) float32 array
        New positions in Mpc/h, wrapped into [0, box_size).
    """
    observer = np.asarray(observer, dtype=np.float64)
    if observer.shape != (3,) or not np.all(np.isfinite(observer)):
        raise BullseyeError(f"observer must be three finite coordinates, got {observer}")
    box = float(box_size)
    shift = velocity_to_distance(scale_factor, cosmology)
    separation = np.asarray(position, dtype=np.float64) - observer
    separation -= box * np.rint(separation / box)
    distance = np.sqrt(np.einsum("ij,ij->i", separation, separation))
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = np.where(distance[:, None] > 0, separation / distance[:, None], 0.0)
    radial_velocity = np.einsum("ij,ij->i", np.asarray(velocity, dtype=np.float64), direction)
    moved = np.asarray(position, dtype=np.float64) + (shift * radial_velocity)[:, None] * direction
    return wrap_positions(np.mod(moved, box).astype(np.float32), box)
