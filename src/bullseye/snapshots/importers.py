"""Import snapshots made by other codes into bullseye's snapshot format.

Readers for Gadget-2 binary (formats 1 and 2, either byte order), Gadget-3/4
and AREPO HDF5, SWIFT HDF5 and FastPM (or MP-Gadget) bigfile directories turn
a snapshot, one file or a multi-file set, into bullseye's units: comoving
Mpc/h positions, peculiar (a dx/dt) km/s velocities, uint64 ids. Every
convention applied is recorded in the output's ``import_*`` attributes; see
``docs/import.md`` for what each format's reader assumes.

Particles stream from the input to the output a chunk at a time
(:data:`bullseye.snapshots._formats.common.CHUNK` particles), so importing needs memory
for one chunk, not for the snapshot; the output is written atomically, so a
failed import leaves no file.

With an initial-conditions snapshot of the same run the linear density field
on the Lagrangian grid is rebuilt as delta = -div psi (the Zel'dovich relation,
Zel'dovich 1970, A&A 5, 84), from the displacements psi = x - q of the IC
particles from their lattice sites q (given by their ids), and scaled to a = 1
by D(1) / D(a_ic). That is exact for Zel'dovich ICs and leaves out only the
second-order part (relative size ~ (3/7) D(a_ic) delta) of 2LPT ICs; unlike
painting the displaced lattice it needs no assignment window, is blind to the
lattice's offset within a cell, and adds no shot noise.
"""

import re
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np

from .. import _fft
from .._errors import BullseyeError
from .._io import HDF5_WRITE, atomic_path
from ..sim.snapshot import Snapshot, wrap_positions
from ._formats import common
from ._formats.bigfile import FastPMBigFile, is_bigfile
from ._formats.gadget_binary import GadgetBinary
from ._formats.gadget_binary import num_files as gadget2_num_files
from ._formats.gadget_binary import sniff as gadget2_sniff
from ._formats.hdf5 import GadgetHDF5, file_count, is_swift
from .format import create_layout, read_snapshot, write_linear_field

#: The warning a reader gives when a value the user gave replaces a different one in
#: the header (the CLI prints it as a one-line note).
HeaderNote = common.HeaderNote

#: The formats ``format=`` accepts (``"auto"`` detects one of the others).
FORMATS = ("auto", "gadget2", "gadget-hdf5", "swift", "fastpm")

_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
# snap_000.3 or snap_000.3.hdf5: the member number of a multi-file set.
_MEMBER = re.compile(r"^(?P<base>.*)\.(?P<number>\d+)(?P<ext>\.hdf5|\.h5)?$")

#: Positions may stray this fraction of the box outside [0, box) (particles
#: drifted since the code last wrapped them) and are wrapped; farther out the
#: units must be wrong, and the import stops.
POSITION_SLACK = 0.05


def detect_format(path):
    """The format of one snapshot file or bigfile directory.

    Raises :class:`BullseyeError` for a missing path or an unknown format.
    """
    path = Path(path)
    if is_bigfile(path):
        return "fastpm"
    if not path.is_file():
        raise BullseyeError(f"{path}: no such file")
    with open(path, "rb") as f:
        magic = f.read(8)
    if magic == _HDF5_MAGIC:
        return "swift" if is_swift(path) else "gadget-hdf5"
    if gadget2_sniff(path) is not None:
        return "gadget2"
    raise BullseyeError(
        f"{path}: unrecognised format (not Gadget-2 binary, HDF5, or a bigfile directory)"
    )


def expand_inputs(inputs, format="auto"):
    """The files of a snapshot and its format.

    A single input may be a whole set's base name (``snap_000`` for
    ``snap_000.0``, ``snap_000.1``, ...) or any one member: the header's file
    count (NumFiles / NumFilesPerSnapshot) gives the rest. Several inputs are
    taken as the set, in the order given.

    Returns
    -------
    (list of str, str)
        The files and the format name.
    """
    if isinstance(inputs, (str, Path)):
        inputs = [inputs]
    inputs = [str(p) for p in inputs]
    if not inputs:
        raise BullseyeError("no input snapshot given")
    if format not in FORMATS:
        raise BullseyeError(f"format must be one of {', '.join(FORMATS)}, got {format!r}")
    first = inputs[0]
    if len(inputs) == 1 and not Path(first).exists():
        for ext in ("", ".hdf5", ".h5"):
            if Path(f"{first}.0{ext}").is_file():
                first = f"{first}.0{ext}"
                break
    kind = detect_format(first)
    if format != "auto" and format != kind:
        raise BullseyeError(f"{first}: looks like {kind}, not {format}")
    if len(inputs) > 1 or kind == "fastpm":
        return ([first] + inputs[1:] if len(inputs) > 1 else [first]), kind
    count = gadget2_num_files(first) if kind == "gadget2" else file_count(first)
    if count <= 1:
        return [first], kind
    member = _MEMBER.match(first)
    if member is None:
        raise BullseyeError(
            f"{first}: header says the snapshot has {count} files but the name has no "
            ".N member number; give all the files"
        )
    base, ext = member["base"], member["ext"] or ""
    files = [f"{base}.{i}{ext}" for i in range(count)]
    for path in files:
        if not Path(path).is_file():
            raise BullseyeError(f"{path}: no such file (member of a {count}-file snapshot)")
    return files, kind


def open_foreign(
    inputs,
    format="auto",
    species=1,
    length_unit=None,
    hubble=None,
    *,
    box_size=None,
    omega_m=None,
    omega_lambda=None,
    h=None,
    redshift=None,
):
    """A reader for a foreign snapshot: ``.header`` and ``.chunks(n)`` (private API).

    The arguments are :func:`read_foreign`'s.
    """
    given = _given_header(hubble, box_size, omega_m, omega_lambda, h, redshift)
    return _open(inputs, format, species, length_unit, given)


def _given_header(
    hubble=None, box_size=None, omega_m=None, omega_lambda=None, h=None, redshift=None
):
    """The user's header values as a :class:`~._formats.common.GivenHeader`.

    ``hubble`` is the older name of ``h`` (for FastPM files without HubbleParam).
    """
    if hubble is not None and h is not None and hubble != h:
        raise BullseyeError(f"hubble {hubble} and h {h} contradict each other; give one")
    h = h if hubble is None else hubble
    return common.GivenHeader(box_size, omega_m, omega_lambda, h, redshift)


def _open(inputs, format, species, length_unit, given):
    """The reader of ``inputs`` with the header values ``given`` (a GivenHeader)."""
    files, kind = expand_inputs(inputs, format)
    species = int(species)
    if not 0 <= species < 6:
        raise BullseyeError(f"species must be a particle type 0..5, got {species}")
    if length_unit is not None:
        common.length_unit_factor(length_unit)
    if kind == "gadget2":
        return GadgetBinary(files, species, length_unit, given)
    if kind in ("gadget-hdf5", "swift"):
        return GadgetHDF5(files, species, length_unit, swift=kind == "swift", given=given)
    return FastPMBigFile(files, species, length_unit, given)


def _checked_chunks(reader, chunk):
    """The reader's chunks, positions range-checked and wrapped into [0, box)."""
    box = reader.header.box_size
    for path, pos, vel, ids in reader.chunks(chunk):
        if len(pos) and (
            pos.min() < -POSITION_SLACK * box or pos.max() >= (1 + POSITION_SLACK) * box
        ):
            raise BullseyeError(
                f"{path}: positions {pos.min():.6g} to {pos.max():.6g} Mpc/h lie far outside "
                f"the box [0, {box:.6g}) Mpc/h; wrong length unit?"
            )
        yield path, wrap_positions(pos, box), vel, ids


def read_foreign(
    inputs,
    format="auto",
    species=1,
    length_unit=None,
    hubble=None,
    chunk=common.CHUNK,
    *,
    box_size=None,
    omega_m=None,
    omega_lambda=None,
    h=None,
    redshift=None,
):
    """Read a foreign snapshot into memory as a :class:`~bullseye.Snapshot`.

    Parameters
    ----------
    inputs : str, path or list of them
        A file, a multi-file set (any member or the base name, or all files) or
        a bigfile directory.
    format : {"auto", "gadget2", "gadget-hdf5", "swift", "fastpm"}
        ``"auto"`` detects it from the file.
    species : int
        Particle type to read (Gadget's PartType, FastPM's block prefix); 1 is
        the dark matter of N-body runs.
    length_unit : {"kpc/h", "Mpc/h"}, optional
        Unit of positions and BoxSize for files that do not say (Gadget-2
        binary, plain Gadget-3 HDF5); guessed from BoxSize when unambiguous.
    hubble : float, optional
        The older name of ``h``.
    chunk : int
        Particles converted at a time.
    box_size : float, optional
        Box side in the file's own length unit (what its BoxSize would hold).
    omega_m, omega_lambda, h, redshift : float, optional
        Omega_m and Omega_Lambda today, H0 / (100 km/s/Mpc), the snapshot's
        redshift (a = 1 / (1 + z)). Each given value is used instead of the
        header's (a :class:`HeaderNote` warning says so where the header's is
        set and differs); a header that leaves one unset (0, as IC generators
        write them) needs it given.

    Returns
    -------
    Snapshot
        Positions comoving Mpc/h in [0, box_size), velocities peculiar km/s,
        the source's ids (uint64), ``source`` the format name, no
        ``delta_linear``.
    """
    given = _given_header(hubble, box_size, omega_m, omega_lambda, h, redshift)
    reader = _open(inputs, format, species, length_unit, given)
    head = reader.header
    n = head.n_particles
    position = np.empty((n, 3), np.float32)
    velocity = np.empty((n, 3), np.float32)
    ids = np.empty(n, np.uint64)
    start = 0
    for _path, pos, vel, idx in _checked_chunks(reader, chunk):
        stop = start + len(idx)
        position[start:stop], velocity[start:stop], ids[start:stop] = pos, vel, idx
        start = stop
    attrs = dict(head.attrs)
    offset = _lattice_offset(ids.min() if n else 0, ids.max() if n else 0, n)
    if offset is not None:
        attrs["lagrangian_id_offset"] = offset
    return Snapshot(
        box_size=head.box_size,
        scale_factor=head.scale_factor,
        omega_m=head.omega_m,
        omega_lambda=head.omega_lambda,
        h=head.h,
        position=position,
        velocity=velocity,
        id=ids,
        source=head.format,
        attrs=attrs,
    )


def _lattice_offset(id_min, id_max, n):
    """id_min if ids id_min..id_max can be a lattice index + id_min of n particles, else None.

    Gadget ICs count from 0 or 1, or, with gas, number the dark matter from N_gas + 1.
    """
    side = round(n ** (1 / 3)) if n else 0
    if n and side**3 == n and int(id_max) - int(id_min) + 1 == n:
        return int(id_min)
    return None


def import_snapshot(
    inputs,
    output,
    format="auto",
    species=1,
    initial_conditions=None,
    length_unit=None,
    hubble=None,
    id_offset=None,
    chunk=common.CHUNK,
    progress=None,
    load=True,
    *,
    box_size=None,
    omega_m=None,
    omega_lambda=None,
    h=None,
    redshift=None,
    ic_redshift=None,
):
    """Convert a foreign snapshot to a bullseye snapshot file, streaming.

    Parameters
    ----------
    inputs, format, species, length_unit, hubble, box_size, omega_m, omega_lambda, h, redshift
        As for :func:`read_foreign`; the box and cosmology apply to the initial
        conditions too.
    output : str or path
        The bullseye snapshot (HDF5) to write; written atomically.
    initial_conditions : str, path or list, optional
        The same run's initial-conditions snapshot (any format, detected on its
        own; any of the input forms). Its displacements from the Lagrangian
        lattice give ``ic/delta_linear`` at a = 1 (see the module docstring), so
        that Lagrangian bias tagging works on the imported run.
    ic_redshift : float, optional
        Redshift of the initial conditions, for IC headers without Time.
    id_offset : int, optional
        Lagrangian index = id - id_offset, the lattice index i n^2 + j n + k
        along x, y, z. Default: the smallest id of the IC snapshot (Gadget ICs
        count from 0 or 1, or from N_gas + 1 with gas). Recorded as the
        ``lagrangian_id_offset`` attribute.
    chunk : int
        Particles converted at a time (memory ~ 40 bytes per particle of chunk).
    progress : callable, optional
        A :class:`bullseye._progress.Progress`-like object with ``update(n)``
        called with the particles written.
    load : bool
        Read the written file back and return it; False returns None, for
        snapshots too large to hold in memory.

    Returns
    -------
    Snapshot or None
        The written snapshot (``source`` the format name).
    """
    given = _given_header(hubble, box_size, omega_m, omega_lambda, h, redshift)
    reader = _open(inputs, format, species, length_unit, given)
    head = reader.header
    if not head.n_particles:
        raise BullseyeError(f"{head.files[0]}: no particles of type {species}")
    delta, offset = None, None
    if initial_conditions is not None:
        ic_given = replace(given, redshift=ic_redshift, redshift_option="--ic-redshift")
        ic_reader = _open(initial_conditions, "auto", species, length_unit, ic_given)
        delta, offset = linear_field_from_ic(ic_reader, head, id_offset, chunk)
    elif id_offset is not None:
        offset = int(id_offset)
    _write_output(reader, output, delta, offset, chunk, progress)
    return read_snapshot(output) if load else None


def _write_output(reader, output, delta_linear, id_offset, chunk, progress):
    """Stream the reader's particles into the snapshot file ``output``, atomically.

    ``id_offset`` None records the offset the ids show (:func:`_lattice_offset`), if any.
    """
    head = reader.header
    with atomic_path(output) as tmp, h5py.File(tmp, "w", **HDF5_WRITE) as f:
        imported = (
            head.files[0] if len(head.files) == 1 else f"{head.files[0]} (+{len(head.files) - 1})"
        )
        datasets = create_layout(
            f,
            box_size=head.box_size,
            scale_factor=head.scale_factor,
            omega_m=head.omega_m,
            omega_lambda=head.omega_lambda,
            h=head.h,
            source=head.format,
            attrs={"import_files": imported, **head.attrs},
            n_particles=head.n_particles,
        )
        id_min, id_max = _stream_particles(reader, datasets, chunk, progress)
        if id_offset is None:
            id_offset = _lattice_offset(id_min, id_max, head.n_particles)
        if id_offset is not None:
            f.attrs["lagrangian_id_offset"] = int(id_offset)
        if delta_linear is not None:
            write_linear_field(f, delta_linear)


def _stream_particles(reader, datasets, chunk, progress=None):
    """Copy the reader's particles into the (position, velocity, id) datasets, chunk by chunk.

    Returns the smallest and largest id written (None, None for no particles).
    """
    head = reader.header
    n = head.n_particles
    dpos, dvel, did = datasets
    id_min, id_max = None, None
    start = 0
    for path, pos, vel, ids in _checked_chunks(reader, chunk):
        stop = start + len(ids)
        if stop > n:
            raise BullseyeError(f"{path}: more particles than the header's total {n}")
        dpos[start:stop], dvel[start:stop], did[start:stop] = pos, vel, ids
        if len(ids):
            lo, hi = int(ids.min()), int(ids.max())
            id_min = lo if id_min is None else min(id_min, lo)
            id_max = hi if id_max is None else max(id_max, hi)
        start = stop
        if progress is not None:
            progress.update(len(ids))
    if start != n:
        raise BullseyeError(f"{head.files[0]}: the files hold {start} particles, header {n}")
    return id_min, id_max


def linear_field_from_ic(ic_reader, head, id_offset=None, chunk=common.CHUNK):
    """The linear density contrast at a = 1 on the Lagrangian grid, from IC displacements.

    Parameters
    ----------
    ic_reader
        An :func:`open_foreign` reader of the initial-conditions snapshot.
    head : ForeignHeader
        The evolved snapshot's header: box, particle count and cosmology must match.
    id_offset : int, optional
        Lagrangian index = id - id_offset; default the smallest IC id.

    Returns
    -------
    (delta_linear, id_offset)
        (n, n, n) float32 linear contrast at a = 1 (n^3 = particles) and the offset used.
    """
    ic = ic_reader.header
    side = _check_ic_header(ic, head)
    offset = _smallest_id(ic_reader, chunk) if id_offset is None else int(id_offset)
    psi = _lattice_displacements(ic_reader, side, offset, chunk)
    delta = _minus_divergence(psi, ic.box_size)
    del psi
    from ..sim.cosmology import Cosmology

    cosmology = Cosmology(omega_m=ic.omega_m, omega_lambda=ic.omega_lambda, h=ic.h)
    delta /= float(cosmology.growth(ic.scale_factor))  # D(1) = 1
    return delta.astype(np.float32), offset


def _check_ic_header(ic, head):
    """Particles per side of the IC lattice, after checking the IC header against the run's."""
    where = ic.files[0]
    n_total = ic.n_particles
    side = round(n_total ** (1 / 3))
    if side**3 != n_total:
        raise BullseyeError(f"{where}: {n_total} IC particles are not a cubic lattice")
    if n_total != head.n_particles:
        raise BullseyeError(
            f"{where}: the IC snapshot has {n_total} particles, the snapshot {head.n_particles}"
        )
    for name in ("box_size", "omega_m", "omega_lambda", "h"):
        ours, theirs = getattr(ic, name), getattr(head, name)
        if abs(ours - theirs) > 1e-6 * abs(theirs):
            raise BullseyeError(
                f"{where}: inconsistent headers: IC {name} is {ours}, the snapshot's {theirs}"
            )
    if not ic.scale_factor < head.scale_factor:
        raise BullseyeError(
            f"{where}: the IC scale factor {ic.scale_factor} is not before the snapshot's "
            f"{head.scale_factor}"
        )
    return side


def _smallest_id(ic_reader, chunk):
    """The smallest IC id, the default Lagrangian id offset (a pass over the ids only)."""
    id_min = None
    for _path, _pos, _vel, ids in ic_reader.chunks(chunk):
        if len(ids):
            id_min = int(ids.min()) if id_min is None else min(id_min, int(ids.min()))
    return id_min


def _lattice_displacements(ic_reader, side, offset, chunk):
    """psi = x - q, (3, n, n, n) float32 Mpc/h, q the lattice site of index id - offset.

    Each displacement is taken to the nearest periodic image of its site; ids must
    cover the lattice once each, and psi must be small against a cell (a lattice,
    not a glass).
    """
    ic = ic_reader.header
    where = ic.files[0]
    n_total = side**3
    box = ic.box_size
    cell = box / side
    psi = np.zeros((3, side, side, side), np.float32)
    seen = np.zeros(n_total, np.uint8)
    for path, pos, _vel, ids in ic_reader.chunks(chunk):
        index = ids.astype(np.int64) - offset
        if len(index) and (index.min() < 0 or index.max() >= n_total):
            raise BullseyeError(
                f"{path}: IC ids outside 0..{n_total - 1} + {offset}: not a lattice index"
            )
        if np.any(seen[index]) or len(np.unique(index)) != len(index):
            raise BullseyeError(f"{path}: repeated IC ids: not a lattice index")
        seen[index] = 1
        i, rest = np.divmod(index, side * side)
        j, k = np.divmod(rest, side)
        for axis, lattice in enumerate((i, j, k)):
            d = pos[:, axis].astype(np.float64) - lattice * cell
            d -= box * np.round(d / box)  # nearest periodic image
            psi[axis].reshape(-1)[index] = d
    if not np.all(seen):
        raise BullseyeError(f"{where}: IC ids leave {int(np.sum(seen == 0))} lattice sites empty")
    rms = float(np.sqrt(np.mean(psi.astype(np.float64) ** 2)))
    if rms > 1.5 * cell:
        raise BullseyeError(
            f"{where}: IC particles lie {rms / cell:.2g} cells (rms) from the lattice sites "
            "their ids give: not a Lagrangian lattice (glass ICs, or ids not i*n^2+j*n+k)"
        )
    return psi


def _minus_divergence(psi, box):
    """-div psi by spectral derivatives: the Zel'dovich delta, (n, n, n) in psi's precision."""
    side = psi.shape[1]
    delta_k = None
    for axis in range(3):
        k = _fft.wavenumbers(side, box, real=axis == 2)
        if side % 2 == 0:
            k[side // 2] = 0  # the Nyquist mode of a real field has no derivative
        shape = [1, 1, 1]
        shape[axis] = len(k)
        term = _fft.rfftn(psi[axis])
        term *= -1j * k.reshape(shape)
        if delta_k is None:
            delta_k = term
        else:
            delta_k += term
        del term
    return _fft.irfftn(delta_k, (side, side, side))
