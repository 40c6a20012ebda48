"""Gadget-3/4, AREPO and SWIFT HDF5 snapshots.

Layout shared by all of them: a ``/Header`` group of attributes
(``NumPart_ThisFile``, ``NumPart_Total``, ``NumPart_Total_HighWord``,
``NumFilesPerSnapshot``, ``BoxSize``, ``Time`` or ``Scale-factor``, ...) and a
group ``/PartTypeN`` per species with datasets ``Coordinates``,
``Velocities``, ``ParticleIDs`` (and ``Masses`` where ``MassTable[N]`` is 0).

Units, in the order they are looked for, per dataset:

- Gadget-4 and AREPO: attributes ``a_scaling``, ``h_scaling`` and ``to_cgs``
  (physical cgs value = stored * a^a_scaling * h^h_scaling * to_cgs);
- EAGLE-style Gadget-3: ``aexp-scale-exponent``, ``h-scale-exponent``,
  ``CGSConversionFactor`` (same meaning);
- SWIFT: ``a-scale exponent``, ``h-scale exponent`` and ``Conversion factor to
  CGS (not including cosmological corrections)``; SWIFT's units are h-free;
- else ``UnitLength_in_cm`` / ``UnitVelocity_in_cm_per_s`` from ``/Parameters``,
  ``/Header`` or ``/Units``, with Gadget's conventions (lengths in unit/h,
  velocity exponent 1/2), and finally the user's length unit or the box size.

Gadget-4 keeps the cosmology in ``/Parameters`` (Omega0, OmegaLambda,
HubbleParam), Gadget-3 and AREPO in ``/Header``, SWIFT in ``/Cosmology``
(Omega_m, Omega_lambda, h).
"""

import h5py
import numpy as np

from ..._errors import BullseyeError
from .common import (
    KMS_CGS,
    MPC_CM,
    ForeignHeader,
    GivenHeader,
    MassCheck,
    check_consistent,
    check_cosmology,
    check_dtype,
    check_finite,
    check_length_unit,
    length_unit_from_box,
    resolve_header,
    scalar,
    snap_unit,
    to_ids,
)

#: (a exponent, h exponent, cgs factor) attribute names, per convention.
UNIT_ATTRIBUTES = (
    ("a_scaling", "h_scaling", "to_cgs"),
    ("aexp-scale-exponent", "h-scale-exponent", "CGSConversionFactor"),
    (
        "a-scale exponent",
        "h-scale exponent",
        "Conversion factor to CGS (not including cosmological corrections)",
    ),
)

#: Each format's names of the values a user may give instead (messages name them).
GADGET_NAMES = {
    "box_size": "BoxSize",
    "scale_factor": "Time",
    "omega_m": "Omega0",
    "omega_lambda": "OmegaLambda",
    "h": "HubbleParam",
}
SWIFT_NAMES = {
    "box_size": "BoxSize",
    "scale_factor": "Scale-factor",
    "omega_m": "Omega_m",
    "omega_lambda": "Omega_lambda",
    "h": "h",
}

_MISSING = object()


def is_swift(path):
    """True if the HDF5 file's ``/Header`` says ``Code`` is SWIFT."""
    with h5py.File(path, "r") as f:
        code = f["Header"].attrs.get("Code", b"") if "Header" in f else b""
    return str(scalar(code)).upper().startswith("SWIFT")


def file_count(path):
    """NumFilesPerSnapshot of one file (1 for SWIFT's virtual single-file view)."""
    with h5py.File(path, "r") as f:
        header = f["Header"].attrs if "Header" in f else {}
        if int(scalar(header.get("Virtual", 0))) == 1:
            return 1
        return int(scalar(header.get("NumFilesPerSnapshot", header.get("NumFiles", 1))))


def _find(f, name, groups=("Header", "Parameters", "Cosmology", "Units"), default=_MISSING):
    for group in groups:
        if group in f and name in f[group].attrs:
            return scalar(f[group].attrs[name])
    if default is _MISSING:
        raise BullseyeError(f"{f.filename}: missing header attribute {name}")
    return default


def _dataset_units(dset):
    """(a exponent, h exponent, cgs factor) from a dataset's attributes, or Nones."""
    for names in UNIT_ATTRIBUTES:
        if any(name in dset.attrs for name in names):
            return tuple(
                float(scalar(dset.attrs[name])) if name in dset.attrs else None for name in names
            )
    return None, None, None


class GadgetHDF5:
    """A set of Gadget-3/4, AREPO or SWIFT HDF5 files read as one snapshot."""

    def __init__(self, paths, species=1, length_unit=None, swift=False, given=None):
        given = GivenHeader() if given is None else given
        self.paths = [str(p) for p in paths]
        self.species = species
        self.swift = swift
        self.format = "swift" if swift else "gadget-hdf5"
        self.group = f"PartType{species}"
        first = self.paths[0]
        headers = [self._read_header(path) for path in self.paths]
        head = headers[0]
        total = self._check_set(headers)
        values = resolve_header(
            first,
            {
                key: head[key]
                for key in ("box_size", "scale_factor", "omega_m", "omega_lambda", "h")
            },
            SWIFT_NAMES if swift else GADGET_NAMES,
            given,
        )
        a = values["scale_factor"]
        if not values["box_size"] > 0:
            raise BullseyeError(
                f"{first}: header BoxSize must be positive, got {values['box_size']}"
            )
        check_cosmology(first, values["omega_m"], values["omega_lambda"], values["h"], a)
        self.mass_table = head["mass_table"]
        self.length, self.velocity = self._units(length_unit, values)
        if given.redshift is not None:
            redshift = float(given.redshift)
        else:
            redshift = head["redshift"] if head["redshift"] is not None else 1 / a - 1
        attrs = {
            "import_code": head["code"],
            "import_redshift": redshift,
            "import_length_unit_mpc_h": self.length,
            "import_velocity_factor": self.velocity,
        }
        if given.names:
            attrs["import_header_given"] = given.names
        self.header = ForeignHeader(
            format=self.format,
            files=self.paths,
            box_size=values["box_size"] * self.length,
            scale_factor=a,
            omega_m=values["omega_m"],
            omega_lambda=values["omega_lambda"],
            h=values["h"],
            n_particles=total,
            attrs=attrs,
        )

    def _check_set(self, headers):
        """The species' total, after checking the files' headers agree with each other."""
        first, head, species = self.paths[0], headers[0], self.species
        # IC generators leave the file count 0: the files given are then the set.
        if head["num_files"] not in (0, len(self.paths)):
            raise BullseyeError(
                f"{first}: header says the snapshot has {head['num_files']} file(s), "
                f"{len(self.paths)} given"
            )
        for key in ("scale_factor", "box_size", "omega_m", "omega_lambda", "h", "num_files"):
            check_consistent(self.paths, key, [h[key] for h in headers])
        check_consistent(self.paths, "NumPart_Total", [h["total"] for h in headers], rtol=0)
        self.counts = [h["this_file"] for h in headers]
        total = head["total"]
        if sum(self.counts) != total:
            raise BullseyeError(
                f"{first}: inconsistent headers: NumPart_Total[{species}] = {total} but the "
                f"files hold {sum(self.counts)} particles of type {species}"
            )
        return total

    def _read_header(self, path):
        """One file's header values; None for a box, a or cosmology the file lacks."""
        try:
            with h5py.File(path, "r") as f:
                if "Header" not in f:
                    raise BullseyeError(f"{path}: missing group /Header")
                return self._header_values(f)
        except OSError as exc:
            raise BullseyeError(f"{path}: not a readable HDF5 file ({exc})") from None

    def _header_values(self, f):
        s = self.species
        attrs = f["Header"].attrs
        for name in ("NumPart_ThisFile", "NumPart_Total"):
            if name not in attrs:
                raise BullseyeError(f"{f.filename}: missing header attribute {name}")
        this_file = np.atleast_1d(attrs["NumPart_ThisFile"]).astype(np.int64)
        total = np.atleast_1d(attrs["NumPart_Total"]).astype(np.uint64)
        high = np.atleast_1d(attrs.get("NumPart_Total_HighWord", np.zeros_like(total)))
        total = total + (high.astype(np.uint64) << np.uint64(32))
        if s >= len(this_file):
            raise BullseyeError(f"{f.filename}: no particle type {s} in this file")
        box = np.atleast_1d(attrs.get("BoxSize", [0.0])).astype(np.float64)
        if not np.all(box == box[0]):
            raise BullseyeError(f"{f.filename}: the box is not a cube (BoxSize {box})")
        if self.swift:
            if "Cosmology" not in f:
                raise BullseyeError(f"{f.filename}: not a cosmological SWIFT run (no /Cosmology)")
            where, cosmology = ("Header", "Cosmology"), ("Cosmology", "Header")
            mass_table = np.zeros(len(this_file))
        else:
            where, cosmology = ("Header",), ("Header", "Parameters")
            mass_table = np.atleast_1d(attrs.get("MassTable", np.zeros(len(this_file))))
        names = SWIFT_NAMES if self.swift else GADGET_NAMES
        values = {
            key: _find(f, names[key], where if key == "scale_factor" else cosmology, None)
            for key in ("scale_factor", "omega_m", "omega_lambda", "h")
        }
        redshift = attrs.get("Redshift")
        return {
            "this_file": int(this_file[s]),
            "total": int(total[s]),
            "num_files": int(
                scalar(attrs.get("NumFilesPerSnapshot", attrs.get("NumFiles", 1)))
                if int(scalar(attrs.get("Virtual", 0))) != 1
                else 1
            ),
            "box_size": float(box[0]),
            **{key: None if v is None else float(v) for key, v in values.items()},
            "redshift": None if redshift is None else float(scalar(redshift)),
            "mass_table": np.asarray(mass_table, dtype=np.float64),
            "code": str(scalar(attrs.get("Code", "SWIFT" if self.swift else "Gadget"))),
        }

    def _first_with_particles(self):
        for path, count in zip(self.paths, self.counts, strict=True):
            if count:
                return path
        return self.paths[0]

    def _units(self, length_unit, head):
        """(Mpc/h per stored length, km/s per stored velocity); ``head`` the resolved header."""
        path = self._first_with_particles()
        a, h = head["scale_factor"], head["h"]
        with h5py.File(path, "r") as f:
            group = f[self.group] if self.group in f else None
            coords = group["Coordinates"] if group is not None and "Coordinates" in group else None
            vels = group["Velocities"] if group is not None and "Velocities" in group else None
            a_exp, h_exp, cgs = _dataset_units(coords) if coords is not None else (None,) * 3
            if a_exp is not None and a_exp != 1:
                raise BullseyeError(
                    f"{path}: Coordinates are not comoving (a-scale exponent {a_exp:g})"
                )
            default_h_exp = 0.0 if self.swift else -1.0
            if cgs is None:
                cgs = _find(f, "UnitLength_in_cm", default=None)
            if cgs is None and self.swift:
                cgs = _find(f, "Unit length in cgs (U_L)", ("Units",), default=None)
            if cgs is not None:
                h_exp = default_h_exp if h_exp is None else h_exp
                # comoving cm = stored * cgs * h^h_exp; Mpc/h = cm / MPC_CM * h.
                length = snap_unit(float(cgs) / MPC_CM) * h ** (h_exp + 1)
                check_length_unit(path, length, length_unit)
            elif self.swift:
                raise BullseyeError(f"{path}: missing length units (no /Units group)")
            else:
                length = length_unit_from_box(path, head["box_size"], length_unit)

            va, vh, vcgs = _dataset_units(vels) if vels is not None else (None,) * 3
            if va is None:
                if self.swift:
                    if vels is not None:
                        raise BullseyeError(
                            f"{path}: Velocities lack their 'a-scale exponent' attribute"
                        )
                    va = 0.0
                else:
                    va = 0.5  # Gadget's convention: stored u = v / sqrt(a)
            vh = 0.0 if vh is None else vh
            if vcgs is None:
                vcgs = _find(f, "UnitVelocity_in_cm_per_s", default=None)
            if vcgs is None and self.swift:
                u_l = _find(f, "Unit length in cgs (U_L)", ("Units",))
                u_t = _find(f, "Unit time in cgs (U_t)", ("Units",))
                vcgs = float(u_l) / float(u_t)
            vcgs = KMS_CGS if vcgs is None else float(vcgs)
            velocity = a**va * h**vh * snap_unit(vcgs / KMS_CGS)
        return length, velocity

    def chunks(self, chunk):
        """Yield (path, position Mpc/h, velocity km/s, id uint64) chunks in file order."""
        needs_mass = self.mass_table[self.species] == 0 if len(self.mass_table) else True
        mass_check = MassCheck()
        for path, count in zip(self.paths, self.counts, strict=True):
            if count == 0:
                continue
            with h5py.File(path, "r") as f:
                if self.group not in f:
                    raise BullseyeError(f"{path}: missing group /{self.group}")
                group = f[self.group]
                dsets = {}
                for name in ("Coordinates", "Velocities", "ParticleIDs"):
                    if name not in group:
                        raise BullseyeError(f"{path}: missing dataset /{self.group}/{name}")
                    dsets[name] = group[name]
                    kind = "integer" if name == "ParticleIDs" else "float"
                    check_dtype(path, f"/{self.group}/{name}", dsets[name].dtype, kind)
                    want = (count, 3) if name != "ParticleIDs" else (count,)
                    if dsets[name].shape != want:
                        raise BullseyeError(
                            f"{path}: /{self.group}/{name} has shape {dsets[name].shape}, "
                            f"header says {want}"
                        )
                mass = group["Masses"] if needs_mass and "Masses" in group else None
                if mass is not None:
                    check_dtype(path, f"/{self.group}/Masses", mass.dtype)
                for lo in range(0, count, chunk):
                    hi = min(count, lo + chunk)
                    pos = dsets["Coordinates"][lo:hi]
                    vel = dsets["Velocities"][lo:hi]
                    check_finite(path, f"/{self.group}/Coordinates", pos)
                    check_finite(path, f"/{self.group}/Velocities", vel)
                    if mass is not None:
                        mass_check.update(path, mass[lo:hi])
                    yield (
                        path,
                        np.multiply(pos, self.length, dtype=np.float64).astype(np.float32),
                        np.multiply(vel, self.velocity, dtype=np.float64).astype(np.float32),
                        to_ids(path, dsets["ParticleIDs"][lo:hi]),
                    )
