"""What every foreign-format reader shares: the header record, the header values a user
gives, unit helpers, checks."""

import math
import warnings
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

#: The header values a user may give, in the order of :attr:`GivenHeader.names`.
GIVEN_NAMES = ("box_size", "omega_m", "omega_lambda", "h", "redshift")

#: The command-line option that gives each header value.
OPTIONS = {
    "box_size": "--box-size",
    "omega_m": "--omega-m",
    "omega_lambda": "--omega-lambda",
    "h": "--h",
}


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


class HeaderNote(UserWarning):
    """A header value replaced by a different one the user gave (the CLI prints it as a note)."""


@dataclass(frozen=True)
class GivenHeader:
    """Header values the user gives (``--box-size`` ...); None keeps the file's own.

    IC generators leave BoxSize, the cosmology, NumFiles and sometimes Time at 0 (Gadget
    takes them from its parameter file); these values fill such headers, and replace
    a file's own values where both are set.

    Attributes
    ----------
    box_size : float, optional
        Box side in the file's own length unit (kpc/h for most Gadget runs).
    omega_m, omega_lambda : float, optional
        Matter and cosmological-constant densities today.
    h : float, optional
        H0 / (100 km/s/Mpc).
    redshift : float, optional
        Redshift of the snapshot: a = 1 / (1 + z).
    redshift_option : str
        The option messages name for the redshift (``--ic-redshift`` for the ICs).
    """

    box_size: float | None = None
    omega_m: float | None = None
    omega_lambda: float | None = None
    h: float | None = None
    redshift: float | None = None
    redshift_option: str = "--redshift"

    def __post_init__(self):
        rules = (
            ("box_size", "box size", "positive", lambda v: v > 0),
            ("omega_m", "Omega_m", "positive", lambda v: v > 0),
            ("omega_lambda", "Omega_Lambda", "finite", lambda v: True),
            ("h", "h", "positive", lambda v: v > 0),
            ("redshift", "redshift", "above -1", lambda v: v > -1),
        )
        for name, words, rule, holds in rules:
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and holds(value)):
                raise BullseyeError(f"the given {words} must be {rule}, got {value}")

    @property
    def scale_factor(self):
        """a = 1 / (1 + z) of the given redshift, or None."""
        return None if self.redshift is None else 1.0 / (1.0 + float(self.redshift))

    @property
    def names(self):
        """The values given, space separated (the ``import_header_given`` attribute)."""
        return " ".join(name for name in GIVEN_NAMES if getattr(self, name) is not None)


def resolve_header(path, header, names, given):
    """A file's box, a and cosmology with the user's given values applied.

    Parameters
    ----------
    path : str
        The file, named in messages.
    header : dict
        The file's own ``box_size`` (in its length unit), ``scale_factor``,
        ``omega_m``, ``omega_lambda`` and ``h``; None where the file has none. 0 is
        unset too (IC generators write 0), except Omega_Lambda = 0 beside a set
        Omega_m, which is an open model.
    names : dict
        The file's name for each value (``BoxSize``, ``Time``, ...), for messages.
    given : GivenHeader
        The user's values.

    Returns
    -------
    dict
        The five values as floats. A given value wins; where the header's is set
        and differs (relative 1e-6) a :class:`HeaderNote` warning says so. A value
        neither set nor given is an error naming it and its option.
    """
    ours = {
        "box_size": given.box_size,
        "scale_factor": given.scale_factor,
        "omega_m": given.omega_m,
        "omega_lambda": given.omega_lambda,
        "h": given.h,
    }
    options = {**OPTIONS, "scale_factor": given.redshift_option}
    unset = {key: value is None or value == 0 for key, value in header.items()}
    unset["omega_lambda"] = header["omega_lambda"] is None or (
        header["omega_lambda"] == 0 and unset["omega_m"]
    )
    values, missing = {}, []
    for key, mine in ours.items():
        theirs = header[key]
        if mine is None and unset[key]:
            missing.append(key)
        elif mine is None:
            values[key] = float(theirs)
        else:
            values[key] = float(mine)
            if not unset[key] and not math.isclose(values[key], theirs, rel_tol=1e-6):
                warnings.warn(_note(path, key, names[key], theirs, given), HeaderNote, 2)
    if missing:
        raise BullseyeError(
            f"{path}: the header leaves {', '.join(names[k] for k in missing)} unset (0 or "
            "absent, as in initial-conditions files); give "
            + ", ".join(options[k] for k in missing)
        )
    return values


def _note(path, key, name, theirs, given):
    """One line: the header's value and the given one that replaces it."""
    if key == "scale_factor":
        header = f"{theirs:g} (z = {1 / theirs - 1:g})"
        option, value = given.redshift_option, given.redshift
    else:
        header, option, value = f"{theirs:g}", OPTIONS[key], getattr(given, key)
    return f"{path}: header {name} is {header}; using the given {option} {value:g}"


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


#: numpy kinds of the particle data a reader accepts: floats for positions, velocities
#: and masses; integers for ids (:func:`check_dtype`).
NUMBER_KINDS = {"float": "f", "integer": "iu", "number": "iuf"}


def check_dtype(path, name, dtype, kind="float"):
    """One-line error naming the file unless ``dtype`` is a plain number of ``kind``.

    Object (variable-length), string, compound, complex and sub-array types, and any
    kind outside :data:`NUMBER_KINDS` ``[kind]``, are refused before anything is read:
    numpy cannot read raw bytes into an object array, and none of them is particle data.
    """
    dtype = np.dtype(dtype)
    plain = dtype.fields is None and dtype.subdtype is None
    if not plain or dtype.kind not in NUMBER_KINDS[kind]:
        raise BullseyeError(
            f"{path}: {name} has data type {dtype.str!r}, not a plain {kind} type bullseye can read"
        )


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
        if value is None or first is None:  # an attribute absent from some files only
            same = value is first
        elif rtol:
            same = np.allclose(value, first, rtol=rtol, atol=0)
        else:
            same = np.array_equal(value, first)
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
