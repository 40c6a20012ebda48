"""What every foreign-format reader shares: the header record, unit helpers, checks."""

import math
from dataclasses import dataclass, field

import numpy as np

from ..._errors import BullseyeError

#: One megaparsec in cm (IAU 2012 astronomical unit and parsec definition).
MPC_CM = 3.085677581491367e24
#: One km/s in cm/s.
KMS_CGS = 1e5

#: Length units a user may name for files that do not carry their own.
LENGTH_UNITS = {"kpc/h": 1e-3, "Mpc/h": 1.0}

#: Default number of particles read and converted at a time (~32 MB of data).
CHUNK = 1 << 20


@dataclass
class ForeignHeader:
    """The metadata of a foreign snapshot, already in bullseye's units.

    Attributes
    ----------
    format : str
        ``"gadget2"``, ``"gadget-hdf5"``, ``"swift"`` or ``"fastpm"``.
    files : list of str
        The files (or bigfile directory) read, in order.
    box_size : float
        Comoving box side, Mpc/h.
    scale_factor : float
        a of the snapshot.
    omega_m, omega_lambda, h : float
        Background cosmology.
    n_particles : int
        Particles of the selected species in all files together.
    attrs : dict
        Extra provenance (code name, redshift, conventions applied).
    """

    format: str
    files: list
    box_size: float
    scale_factor: float
    omega_m: float
    omega_lambda: float
    h: float
    n_particles: int
    attrs: dict = field(default_factory=dict)


def scalar(value):
    """A 1-element array or numpy scalar as a Python number; strings decoded."""
    if isinstance(value, bytes):
        return value.decode()
    arr = np.asarray(value)
    if arr.dtype.kind in "SU":
        return str(arr.reshape(-1)[0] if arr.ndim else arr.item())
    if arr.size == 1:
        return arr.reshape(-1)[0].item()
    return arr


def snap_unit(factor):
    """Round a unit factor to the power of ten it is within 1e-5 of, if any.

    Codes define the parsec differently (Gadget 3.085678e21 cm per kpc, SWIFT
    the IAU value), a 1.3e-7 relative difference; rounding keeps kpc/h -> Mpc/h
    an exact 1e-3 instead of adding a spurious float32-level scaling.
    """
    if not factor > 0:
        raise ValueError(f"unit factor must be positive, got {factor}")
    decade = 10.0 ** round(math.log10(factor))
    return decade if abs(factor / decade - 1) < 1e-5 else float(factor)


def length_unit_from_box(path, box, length_unit):
    """Mpc/h per stored length unit, from the user's choice or the box size.

    Without ``length_unit`` the unit is guessed only where it is unambiguous:
    a BoxSize above 20000 is kpc/h (no simulation box is 20 Gpc/h), one below
    1000 is Mpc/h (a box under 1 Mpc/h is not a large-scale-structure run).
    """
    if length_unit is not None:
        return length_unit_factor(length_unit)
    if box > 20000:
        return 1e-3
    if box < 1000:
        return 1.0
    raise BullseyeError(
        f"{path}: BoxSize {box:g} is ambiguous between kpc/h and Mpc/h; "
        "give the length unit (--length-unit kpc/h or Mpc/h)"
    )


def length_unit_factor(length_unit):
    """Mpc/h per unit for a user-named length unit (``"kpc/h"`` or ``"Mpc/h"``)."""
    try:
        return LENGTH_UNITS[length_unit]
    except KeyError:
        raise BullseyeError(
            f"length unit must be one of {', '.join(LENGTH_UNITS)}, got {length_unit!r}"
        ) from None


def check_length_unit(path, factor, length_unit):
    """Refuse a user-given length unit that contradicts the file's own metadata."""
    if length_unit is not None and abs(length_unit_factor(length_unit) / factor - 1) > 1e-5:
        raise BullseyeError(
            f"{path}: the file says its lengths are {factor:g} Mpc/h per unit, "
            f"which contradicts --length-unit {length_unit}"
        )


def check_finite(path, name, values):
    """One-line error naming the file if ``values`` has a NaN or infinity."""
    if not np.all(np.isfinite(values)):
        raise BullseyeError(f"{path}: {name} contains NaN or infinite values")


def check_cosmology(path, omega_m, omega_lambda, h, scale_factor):
    """Refuse headers whose background makes no sense (zero or negative values)."""
    for name, value in (("Omega_m", omega_m), ("h", h), ("scale factor", scale_factor)):
        if not (math.isfinite(value) and value > 0):
            raise BullseyeError(f"{path}: header {name} must be positive, got {value}")
    if not math.isfinite(omega_lambda):
        raise BullseyeError(f"{path}: header Omega_Lambda is not finite")


def check_consistent(paths, name, values, rtol=1e-6):
    """All files of a set must agree on ``name``; name the first that does not."""
    first = values[0]
    for path, value in zip(paths[1:], values[1:], strict=True):
        same = (
            np.allclose(value, first, rtol=rtol, atol=0) if rtol else np.array_equal(value, first)
        )
        if not same:
            raise BullseyeError(
                f"{path}: inconsistent headers: {name} is {value} here but {first} in {paths[0]}"
            )


def to_ids(path, ids):
    """Particle ids as uint64; negative signed ids are an error."""
    ids = np.asarray(ids)
    if ids.dtype.kind == "i" and ids.size and ids.min() < 0:
        raise BullseyeError(f"{path}: negative particle ids")
    if ids.dtype.kind not in "iu":
        raise BullseyeError(f"{path}: particle ids have type {ids.dtype}, not an integer")
    return ids.astype(np.uint64, copy=False)


class MassCheck:
    """Check, chunk by chunk, that all particles of the species have one mass.

    bullseye paints every particle with unit weight, so a snapshot whose
    particles of the chosen type carry different masses would be misread.
    """

    def __init__(self):
        self.value = None

    def update(self, path, masses):
        masses = np.asarray(masses, dtype=np.float64)
        if masses.size == 0:
            return
        check_finite(path, "particle masses", masses)
        lo, hi = float(masses.min()), float(masses.max())
        if self.value is None:
            self.value = lo
        # float32 storage: equal masses agree to 1e-6.
        if abs(lo - self.value) > 1e-6 * abs(self.value) or abs(hi - self.value) > 1e-6 * abs(
            self.value
        ):
            raise BullseyeError(
                f"{path}: particles of the chosen type have unequal masses "
                f"({min(lo, self.value):g} to {max(hi, self.value):g}); bullseye assumes "
                "equal-mass particles"
            )
