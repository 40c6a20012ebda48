"""Gadget-2 binary snapshots, formats 1 and 2, either byte order.

Layout (Springel 2005, MNRAS 364, 1105; the Gadget-2 user guide, section 6):
each block is a Fortran unformatted record, a 4-byte length, the data, and the
same 4-byte length again. Format 1 has the blocks in a fixed order (HEAD, POS,
VEL, ID, MASS, ...); format 2 puts before each a 16-byte record holding a
4-character label and the size of the block that follows plus 8. The 256-byte
header holds Npart[6], Massarr[6], Time, Redshift, the flags, Nall[6],
NumFiles, BoxSize, Omega0, OmegaLambda, HubbleParam and Nall's high words.
Positions are comoving (kpc/h or Mpc/h: the file does not say), velocities are
u = v_peculiar / sqrt(a) in km/s.
"""

import os

import numpy as np

from ..._errors import BullseyeError
from .common import (
    ForeignHeader,
    GivenHeader,
    MassCheck,
    check_consistent,
    check_cosmology,
    check_finite,
    length_unit_from_box,
    resolve_header,
    to_ids,
)

HEADER_DTYPE = np.dtype(
    [
        ("npart", "i4", 6),
        ("massarr", "f8", 6),
        ("time", "f8"),
        ("redshift", "f8"),
        ("flag_sfr", "i4"),
        ("flag_feedback", "i4"),
        ("npart_total", "u4", 6),
        ("flag_cooling", "i4"),
        ("num_files", "i4"),
        ("box_size", "f8"),
        ("omega0", "f8"),
        ("omega_lambda", "f8"),
        ("hubble_param", "f8"),
        ("flag_stellarage", "i4"),
        ("flag_metals", "i4"),
        ("npart_total_high", "u4", 6),
        ("flag_entropy_ics", "i4"),
        ("fill", "V60"),
    ]
)
assert HEADER_DTYPE.itemsize == 256

#: The header's names of the values a user may give instead (messages name them).
HEADER_NAMES = {
    "box_size": "BoxSize",
    "scale_factor": "Time",
    "omega_m": "Omega0",
    "omega_lambda": "OmegaLambda",
    "h": "HubbleParam",
}

#: Block order of format 1 (which has no labels).
FORMAT1_ORDER = ("HEAD", "POS", "VEL", "ID", "MASS")


def sniff(path):
    """(format number, byte order) if ``path`` starts like a Gadget-2 file, else None.

    The first record marker is 256 (format 1: the header) or 8 (format 2: a label
    record); read in the wrong byte order it is 65536 or 134217728 instead.
    """
    with open(path, "rb") as f:
        first = f.read(4)
    if len(first) < 4:
        return None
    for order in "<>":
        marker = int(np.frombuffer(first, dtype=order + "u4")[0])
        if marker == 256:
            return 1, order
        if marker == 8:
            return 2, order
    return None


def scan_blocks(path, fmt, order):
    """Map block label -> (data offset, data bytes), checking every record marker."""
    size = os.path.getsize(path)
    u4 = np.dtype(order + "u4")
    blocks = {}
    with open(path, "rb") as f:

        def read_u4(what):
            raw = f.read(4)
            if len(raw) < 4:
                raise BullseyeError(f"{path}: truncated file: ends inside the {what}")
            return int(np.frombuffer(raw, dtype=u4)[0])

        index = 0
        while f.tell() < size:
            expected = None
            if fmt == 2:
                if read_u4("label record") != 8:
                    raise BullseyeError(
                        f"{path}: wrong block size: label record at byte {f.tell() - 4} "
                        "is not 8 bytes long"
                    )
                raw = f.read(8)
                if len(raw) < 8:
                    raise BullseyeError(f"{path}: truncated file: ends inside a label record")
                label = raw[:4].decode("ascii", "replace").strip()
                expected = int(np.frombuffer(raw[4:], dtype=u4)[0])
                if read_u4("label record") != 8:
                    raise BullseyeError(f"{path}: wrong block size: bad label record for {label}")
            else:
                label = FORMAT1_ORDER[index] if index < len(FORMAT1_ORDER) else f"block{index}"
            nbytes = read_u4(f"{label} block")
            start = f.tell()
            if start + nbytes + 4 > size:
                raise BullseyeError(
                    f"{path}: truncated file: block {label} needs {nbytes} bytes from byte "
                    f"{start} but the file has {size}"
                )
            f.seek(start + nbytes)
            closing = read_u4(f"{label} block")
            if closing != nbytes:
                raise BullseyeError(
                    f"{path}: wrong block size: block {label} starts with record length "
                    f"{nbytes} but ends with {closing}"
                )
            if expected is not None and expected != nbytes + 8:
                raise BullseyeError(
                    f"{path}: wrong block size: label says block {label} has "
                    f"{expected - 8} bytes, the record has {nbytes}"
                )
            blocks.setdefault(label, (start, nbytes))
            index += 1
    return blocks


class GadgetBinary:
    """A set of Gadget-2 binary files read as one snapshot of one species."""

    format = "gadget2"

    def __init__(self, paths, species=1, length_unit=None, given=None):
        given = GivenHeader() if given is None else given
        self.paths = [str(p) for p in paths]
        self.species = species
        self.files = [_open_file(path) for path in self.paths]
        headers = [h for *_, h in self.files]
        first = headers[0]
        total = self._check_set(headers)
        values = resolve_header(
            self.paths[0],
            {
                "box_size": float(first["box_size"]),
                "scale_factor": float(first["time"]),
                "omega_m": float(first["omega0"]),
                "omega_lambda": float(first["omega_lambda"]),
                "h": float(first["hubble_param"]),
            },
            HEADER_NAMES,
            given,
        )
        box, a = values["box_size"], values["scale_factor"]
        if not box > 0:
            raise BullseyeError(f"{self.paths[0]}: header BoxSize must be positive, got {box}")
        self.length = length_unit_from_box(self.paths[0], box, length_unit)
        check_cosmology(self.paths[0], values["omega_m"], values["omega_lambda"], values["h"], a)
        self.velocity = np.sqrt(a)
        attrs = {
            "import_redshift": float(
                first["redshift"] if given.redshift is None else given.redshift
            ),
            "import_gadget_format": int(self.files[0][1]),
            "import_byte_order": "little" if self.files[0][2] == "<" else "big",
            "import_length_unit_mpc_h": self.length,
            "import_velocity_convention": "v = u sqrt(a)",
        }
        if given.names:
            attrs["import_header_given"] = given.names
        self.header = ForeignHeader(
            format=self.format,
            files=self.paths,
            box_size=box * self.length,
            scale_factor=a,
            omega_m=values["omega_m"],
            omega_lambda=values["omega_lambda"],
            h=values["h"],
            n_particles=total,
            attrs=attrs,
        )

    def _check_set(self, headers):
        """The species' total, after checking the files' headers agree with each other."""
        first, species = headers[0], self.species
        num_files = int(first["num_files"])
        # IC generators leave NumFiles 0: the files given are then the set.
        if num_files not in (0, len(self.paths)):
            raise BullseyeError(
                f"{self.paths[0]}: header says the snapshot has {num_files} file(s), "
                f"{len(self.paths)} given"
            )
        for key in ("time", "box_size", "omega0", "omega_lambda", "hubble_param", "num_files"):
            check_consistent(self.paths, key, [float(h[key]) for h in headers])
        check_consistent(self.paths, "Nall", [_total(h) for h in headers], rtol=0)
        total = int(_total(first)[species])
        in_files = sum(int(h["npart"][species]) for h in headers)
        if in_files != total:
            raise BullseyeError(
                f"{self.paths[0]}: inconsistent headers: Nall[{species}] = {total} but the "
                f"files hold {in_files} particles of type {species}"
            )
        return total

    def chunks(self, chunk):
        """Yield (path, position Mpc/h, velocity km/s, id uint64) chunks in file order."""
        s = self.species
        for path, _fmt, order, blocks, header in self.files:
            npart = header["npart"].astype(np.int64)
            n_file = int(npart.sum())
            n = int(npart[s])
            if n == 0:
                continue
            first = int(npart[:s].sum())
            columns = {}
            for label in ("POS", "VEL", "ID"):
                if label not in blocks:
                    raise BullseyeError(f"{path}: missing {label} block")
                start, nbytes = blocks[label]
                width = {"POS": (4, 8), "VEL": (4, 8), "ID": (4, 8)}[label]
                per = 3 if label != "ID" else 1
                if nbytes not in (n_file * per * w for w in width):
                    raise BullseyeError(
                        f"{path}: wrong block size: {label} has {nbytes} bytes for {n_file} "
                        "particles"
                    )
                item = nbytes // (n_file * per)
                kind = "f" if label != "ID" else "u"
                columns[label] = (start, np.dtype(f"{order}{kind}{item}"), per)
            masses = None
            if header["massarr"][s] == 0:
                with_mass = (header["massarr"] == 0) & (npart > 0)
                if "MASS" not in blocks:
                    raise BullseyeError(f"{path}: missing MASS block (Massarr[{s}] is 0)")
                start, nbytes = blocks["MASS"]
                n_mass = int(npart[with_mass].sum())
                if nbytes not in (4 * n_mass, 8 * n_mass):
                    raise BullseyeError(
                        f"{path}: wrong block size: MASS has {nbytes} bytes for {n_mass} particles"
                    )
                item = nbytes // n_mass
                first_mass = int(npart[:s][with_mass[:s]].sum())
                masses = (start + first_mass * item, np.dtype(f"{order}f{item}"))
                mass_check = MassCheck()
            with open(path, "rb") as f:
                for lo in range(0, n, chunk):
                    count = min(chunk, n - lo)
                    out = []
                    for label in ("POS", "VEL", "ID"):
                        start, dtype, per = columns[label]
                        f.seek(start + (first + lo) * per * dtype.itemsize)
                        data = np.fromfile(f, dtype=dtype, count=count * per)
                        out.append(data.reshape(count, per) if per == 3 else data)
                    if masses is not None:
                        f.seek(masses[0] + lo * masses[1].itemsize)
                        mass_check.update(path, np.fromfile(f, dtype=masses[1], count=count))
                    pos, vel, ids = out
                    check_finite(path, "POS block", pos)
                    check_finite(path, "VEL block", vel)
                    yield (
                        path,
                        np.multiply(pos, self.length, dtype=np.float64).astype(np.float32),
                        np.multiply(vel, self.velocity, dtype=np.float64).astype(np.float32),
                        to_ids(path, ids),
                    )


def _open_file(path):
    """(path, format, byte order, blocks, header record) of one Gadget-2 file."""
    kind = sniff(path)
    if kind is None:
        raise BullseyeError(f"{path}: not a Gadget-2 binary file (bad first record)")
    fmt, order = kind
    blocks = scan_blocks(path, fmt, order)
    if "HEAD" not in blocks:
        raise BullseyeError(f"{path}: missing header block")
    start, nbytes = blocks["HEAD"]
    if nbytes != 256:
        raise BullseyeError(f"{path}: wrong block size: header has {nbytes} bytes, not 256")
    header = np.fromfile(path, dtype=HEADER_DTYPE.newbyteorder(order), count=1, offset=start)
    return path, fmt, order, blocks, header[0]


def _total(header):
    """Nall as 64-bit totals (low word + high word * 2^32)."""
    return header["npart_total"].astype(np.uint64) + (
        header["npart_total_high"].astype(np.uint64) << np.uint64(32)
    )


def num_files(path):
    """NumFiles from the header of one Gadget-2 file."""
    fmt, order = sniff(path)
    blocks = scan_header_only(path, fmt, order)
    return int(np.frombuffer(blocks, dtype=HEADER_DTYPE.newbyteorder(order))[0]["num_files"])


def scan_header_only(path, fmt, order):
    """The 256 header bytes of one file (without scanning the other blocks)."""
    with open(path, "rb") as f:
        f.seek(16 if fmt == 2 else 0)
        f.read(4)
        raw = f.read(256)
    if len(raw) < 256:
        raise BullseyeError(f"{path}: truncated file: ends inside the header")
    return raw
