"""FastPM (and MP-Gadget) bigfile snapshots, read from the on-disk layout.

A bigfile is a directory; each block (``Header``, ``1/Position``, ...) is a
sub-directory holding a text file ``header`` (``DTYPE: <f4``, ``NMEMB: 3``,
``NFILE: n`` and one ``XXXXXX: items : checksum : checksum`` line per data
file), a text file ``attr-v2`` (one attribute a line: name, dtype, count, the
value's bytes in hexadecimal, then ``#HUMANE`` and a readable copy) and the
binary data files ``000000``, ``000001``, ... (hexadecimal numbers), whose
concatenation is the block's array. This module reads that layout itself, so
no ``bigfile`` package is needed (the tests check it against that package
when it is installed).

FastPM writes ``Header`` attributes BoxSize, ScalingFactor, OmegaM (all
matter; its ``Omega0`` is CDM only), OmegaLambda, HubbleParam, RSDFactor
(= 1 / (100 a E(a)), Mpc/h per km/s) and UsePeculiarVelocity = 1 (then
``Velocity`` is a dx/dt in km/s). Older FastPM files keep the header in the
root block, lack HubbleParam and UsePeculiarVelocity, and are read through
RSDFactor (v = Velocity * RSDFactor * 100 a E(a)). MP-Gadget bigfiles have
Time and Omega0 (all matter) instead and store Gadget's u = v / sqrt(a)
unless UsePeculiarVelocity is 1.
"""

import os
from pathlib import Path

import numpy as np

from ..._errors import BullseyeError
from .common import (
    KMS_CGS,
    MPC_CM,
    ForeignHeader,
    GivenHeader,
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


class BigBlock:
    """One block of a bigfile: its dtype, item count per data file, attributes."""

    def __init__(self, path):
        self.path = Path(path)
        header = self.path / "header"
        if not header.is_file():
            raise BullseyeError(f"{self.path}: missing bigfile block (no header file)")
        fields = {}
        self.file_sizes = []
        for line in header.read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key in ("DTYPE", "NMEMB", "NFILE"):
                fields[key] = value.strip()
            elif key:
                try:
                    self.file_sizes.append((int(key, 16), int(value.split(":")[0])))
                except ValueError:
                    raise BullseyeError(f"{header}: malformed line {line!r}") from None
        try:
            self.dtype = np.dtype(fields["DTYPE"])
            self.nmemb = int(fields["NMEMB"])
            nfile = int(fields["NFILE"])
        except (KeyError, TypeError, ValueError):
            raise BullseyeError(f"{header}: malformed bigfile block header") from None
        check_dtype(header, "DTYPE", self.dtype, kind="number")
        if len(self.file_sizes) != nfile:
            raise BullseyeError(f"{header}: NFILE is {nfile} but {len(self.file_sizes)} listed")
        self.size = sum(n for _, n in self.file_sizes)
        self.attrs = read_attrs(self.path)

    def read(self, start, stop):
        """Items [start, stop) as an array of shape (n,) or (n, nmemb)."""
        parts = []
        offset = 0
        for number, count in self.file_sizes:
            lo, hi = max(start, offset), min(stop, offset + count)
            if lo < hi:
                data = self.path / f"{number:06X}"
                item = self.dtype.itemsize * self.nmemb
                if not data.is_file():
                    raise BullseyeError(f"{data}: missing bigfile data file")
                if os.path.getsize(data) != count * item:
                    raise BullseyeError(
                        f"{data}: truncated file: {os.path.getsize(data)} bytes, the block "
                        f"header says {count} items of {item} bytes"
                    )
                parts.append(
                    np.fromfile(
                        data,
                        dtype=self.dtype,
                        count=(hi - lo) * self.nmemb,
                        offset=(lo - offset) * item,
                    )
                )
            offset += count
        out = np.concatenate(parts) if parts else np.empty(0, self.dtype)
        return out.reshape(-1, self.nmemb) if self.nmemb > 1 else out


def read_attrs(block):
    """The attributes of a block directory from its ``attr-v2`` file."""
    path = Path(block) / "attr-v2"
    attrs = {}
    if not path.is_file():
        if (Path(block) / "attr").is_file():
            raise BullseyeError(f"{block}: old binary 'attr' attribute files are not supported")
        return attrs
    for line in path.read_text().splitlines():
        words = line.split()
        if len(words) < 4:
            continue
        name, dtype, nmemb, hexdata = words[:4]
        try:
            # "a1" is bigfile's name for a byte string (numpy calls it "S1").
            dtype = np.dtype(dtype.replace("a", "S"))
            value = np.frombuffer(bytes.fromhex(hexdata), dtype=dtype)
        except (TypeError, ValueError):
            raise BullseyeError(f"{path}: malformed attribute line for {name}") from None
        if len(value) != int(nmemb):
            raise BullseyeError(f"{path}: attribute {name} has {len(value)} values, not {nmemb}")
        if value.dtype.kind in "SaU":
            value = b"".join(value.tolist()).decode("ascii", "replace").rstrip("\0")
        attrs[name] = value
    return attrs


def is_bigfile(path):
    """True for a directory laid out as a bigfile (a Header block or a root header)."""
    path = Path(path)
    return path.is_dir() and ((path / "Header" / "header").is_file() or (path / "header").is_file())


class FastPMBigFile:
    """A FastPM (or MP-Gadget) bigfile directory read as one snapshot."""

    format = "fastpm"

    def __init__(self, paths, species=1, length_unit=None, given=None):
        given = GivenHeader() if given is None else given
        if len(paths) != 1:
            raise BullseyeError("a bigfile snapshot is one directory; give exactly one")
        root = Path(paths[0])
        self.paths = [str(root)]
        if not is_bigfile(root):
            raise BullseyeError(f"{root}: not a bigfile directory (no Header block)")
        header_dir = root / "Header" if (root / "Header").is_dir() else root
        attrs = read_attrs(header_dir)
        where = f"{header_dir}"
        # FastPM writes ScalingFactor; MP-Gadget writes Time instead.
        fastpm = "ScalingFactor" in attrs
        values, lambda_note = _header_values(where, attrs, fastpm, given)
        a, omega_m, omega_lambda, h = (
            values[k] for k in ("scale_factor", "omega_m", "omega_lambda", "h")
        )
        self.length = _length_unit(where, attrs, fastpm, values["box_size"], length_unit)
        self.blocks = _particle_blocks(root, species)
        self.velocity, convention = _velocity_factor(
            where, attrs, fastpm, a, omega_m, omega_lambda, h
        )
        provenance = {
            "import_code": "FastPM" if fastpm else "MP-Gadget",
            "import_length_unit_mpc_h": self.length,
            "import_velocity_convention": convention,
            "import_omega_lambda": lambda_note,
        }
        if given.redshift is not None:
            provenance["import_redshift"] = float(given.redshift)
        if given.names:
            provenance["import_header_given"] = given.names
        self.header = ForeignHeader(
            format=self.format,
            files=self.paths,
            box_size=values["box_size"] * self.length,
            scale_factor=a,
            omega_m=omega_m,
            omega_lambda=omega_lambda,
            h=h,
            n_particles=int(self.blocks["Position"].size),
            attrs=provenance,
        )

    def chunks(self, chunk):
        """Yield (path, position Mpc/h, velocity km/s, id uint64) chunks."""
        n = self.header.n_particles
        for lo in range(0, n, chunk):
            hi = min(n, lo + chunk)
            pos = self.blocks["Position"].read(lo, hi)
            vel = self.blocks["Velocity"].read(lo, hi)
            check_finite(self.blocks["Position"].path, "Position", pos)
            check_finite(self.blocks["Velocity"].path, "Velocity", vel)
            yield (
                self.paths[0],
                np.multiply(pos, self.length, dtype=np.float64).astype(np.float32),
                np.multiply(vel, self.velocity, dtype=np.float64).astype(np.float32),
                to_ids(self.blocks["ID"].path, self.blocks["ID"].read(lo, hi)),
            )


def _get(attrs, name, default=None):
    """A header attribute as a Python number or string, or ``default`` when absent."""
    return scalar(attrs[name]) if name in attrs else default


def _header_values(where, attrs, fastpm, given):
    """The box (stored unit), a and cosmology with the given values; the Omega_Lambda note."""
    a = _get(attrs, "ScalingFactor", _get(attrs, "Time"))
    # FastPM's Omega0 is CDM only; MP-Gadget's is all matter.
    omega_m = _get(attrs, "OmegaM", None if fastpm else _get(attrs, "Omega0"))
    omega_lambda = _get(attrs, "OmegaLambda")
    lambda_note = "from header" if given.omega_lambda is None else "given"
    flat_from = omega_m if given.omega_m is None else given.omega_m
    if omega_lambda is None and given.omega_lambda is None and flat_from is not None:
        omega_lambda = 1.0 - float(flat_from)  # old FastPM: flat by construction
        lambda_note = "1 - OmegaM (flat; not in header)"
    box = np.atleast_1d(attrs.get("BoxSize", [0.0])).astype(np.float64)
    if not np.all(box == box[0]):
        raise BullseyeError(f"{where}: BoxSize must be one number, got {box}")
    header = {
        "box_size": float(box[0]),
        "scale_factor": a,
        "omega_m": omega_m,
        "omega_lambda": omega_lambda,
        "h": _get(attrs, "HubbleParam"),
    }
    header = {key: None if value is None else float(value) for key, value in header.items()}
    names = {
        "box_size": "BoxSize",
        "scale_factor": "ScalingFactor" if fastpm or "Time" not in attrs else "Time",
        "omega_m": "OmegaM" if fastpm else "Omega0",
        "omega_lambda": "OmegaLambda",
        "h": "HubbleParam",
    }
    values = resolve_header(where, header, names, given)
    if not values["box_size"] > 0:
        raise BullseyeError(f"{where}: BoxSize must be positive, got {values['box_size']}")
    check_cosmology(
        where, values["omega_m"], values["omega_lambda"], values["h"], values["scale_factor"]
    )
    return values, lambda_note


def _length_unit(where, attrs, fastpm, box, length_unit):
    """Mpc/h per stored length: UnitLength_in_cm, else Mpc/h for FastPM, else from the box."""
    unit = _get(attrs, "UnitLength_in_cm")
    if unit is not None:
        length = snap_unit(float(unit) / MPC_CM)
    elif fastpm:
        length = 1.0  # FastPM works in Mpc/h throughout
    else:
        return length_unit_from_box(where, box, length_unit)
    check_length_unit(where, length, length_unit)
    return length


def _particle_blocks(root, species):
    """The species' Position, Velocity and ID blocks, checked to hold one row per particle."""
    blocks = {}
    for name in ("Position", "Velocity", "ID"):
        block = root / str(species) / name
        if not (block / "header").is_file():
            raise BullseyeError(f"{root}: missing block {species}/{name}")
        blocks[name] = BigBlock(block)
    n = blocks["Position"].size
    for name, block in blocks.items():
        want = 1 if name == "ID" else 3
        if block.size != n or block.nmemb != want:
            raise BullseyeError(
                f"{block.path}: block has {block.size} x {block.nmemb} items, expected {n} x {want}"
            )
    return blocks


def _velocity_factor(where, attrs, fastpm, a, omega_m, omega_lambda, h):
    """(km/s peculiar per stored Velocity unit, the convention in words)."""
    v_unit = snap_unit(float(_get(attrs, "UnitVelocity_in_cm_per_s", KMS_CGS)) / KMS_CGS)
    if int(_get(attrs, "UsePeculiarVelocity", 0)) == 1:
        return v_unit, "peculiar (UsePeculiarVelocity = 1)"
    if "RSDFactor" in attrs:
        from ...sim.cosmology import Cosmology

        efunc = float(Cosmology(omega_m=omega_m, omega_lambda=omega_lambda, h=h).efunc(a))
        # RSDFactor * Velocity is the redshift-space displacement in Mpc/h,
        # which is v_peculiar / (a H(a)) with H = 100 E(a) km/s per Mpc/h.
        factor = float(_get(attrs, "RSDFactor")) * 100.0 * a * efunc
        return factor, "v = Velocity * RSDFactor * 100 a E(a)"
    if not fastpm:
        return np.sqrt(a) * v_unit, "v = u sqrt(a) (MP-Gadget)"
    raise BullseyeError(
        f"{where}: cannot tell what Velocity holds (no UsePeculiarVelocity, no RSDFactor)"
    )
