"""Small writers of other codes' snapshot formats, for the importer tests.

Each follows the published description of its format, not a reader's code:
Gadget-2 binary from the Gadget-2 user guide (section 6.1-6.2: Fortran records
with 4-byte length markers; format 2's 8-byte label records "LABL" + size);
Gadget-3/4 and AREPO HDF5 from their user guides' snapshot tables (/Header,
/Parameters, /PartTypeN and the a_scaling/h_scaling/to_cgs dataset
attributes); SWIFT from its snapshot documentation (Code, /Cosmology, /Units,
"a-scale exponent" ...); bigfile from its layout (a directory per block with
``header``, ``attr-v2`` and hexadecimal-numbered data files). Initial
conditions are Zel'dovich displacements of a lattice from a known field
(``lattice_ic``, ``known_field``), written as IC generators write them.
"""

from pathlib import Path

import h5py
import numpy as np

from bullseye._fft import irfftn, rfftn, wavenumbers

KPC_CM = 3.085678e21  # Gadget's kpc


# --- sample particles and headers (the importer tests' known values) ---------

BOX_KPC = 100000.0  # 100 Mpc/h in Gadget's kpc/h


def particles(n, box=BOX_KPC, seed=0):
    """n uniform positions in [0, box), normal 300 km/s velocities, ids 1..n shuffled."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, box, (n, 3)).astype(np.float32)
    vel = rng.normal(0, 300, (n, 3)).astype(np.float32)
    ids = rng.permutation(n).astype(np.uint64) + 1
    return pos, vel, ids


def header(n, num_files=1, total=None, a=0.25, box=BOX_KPC, massarr=1.0, npart0=0):
    """A Gadget-2 header of n type-1 particles (Omega0 0.3, OmegaLambda 0.7, h 0.7)."""
    npart = [npart0, n, 0, 0, 0, 0]
    tot = [npart0, n if total is None else total, 0, 0, 0, 0]
    return gadget2_header(npart, tot, [0, massarr, 0, 0, 0, 0], a, box, 0.3, 0.7, 0.7, num_files)


FASTPM_HEADER = dict(
    BoxSize=np.array([100.0]),
    ScalingFactor=np.array([0.5]),
    OmegaM=np.array([0.3]),
    Omega0=np.array([0.25]),  # FastPM: CDM only, must not be used
    OmegaLambda=np.array([0.7]),
    HubbleParam=np.array([0.7]),
    UsePeculiarVelocity=np.array([1], np.int32),
    UnitLength_in_cm=np.array([3.085678e24]),
)


def gadget2_header(npart, npart_total, massarr, time, box, omega0, omega_lambda, h, num_files):
    """The 256 header bytes' fields as a dict (see write_gadget2)."""
    return dict(
        npart=npart,
        npart_total=npart_total,
        massarr=massarr,
        time=time,
        redshift=1 / time - 1,
        box=box,
        omega0=omega0,
        omega_lambda=omega_lambda,
        h=h,
        num_files=num_files,
    )


def _header_bytes(head, order):
    i4, u4, f8 = order + "i4", order + "u4", order + "f8"
    total = np.asarray(head["npart_total"], np.uint64)
    parts = [
        np.asarray(head["npart"], i4).tobytes(),
        np.asarray(head["massarr"], f8).tobytes(),
        np.asarray([head["time"], head["redshift"]], f8).tobytes(),
        np.zeros(2, i4).tobytes(),  # FlagSfr, FlagFeedback
        (total & np.uint64(0xFFFFFFFF)).astype(u4).tobytes(),
        np.zeros(1, i4).tobytes(),  # FlagCooling
        np.asarray([head["num_files"]], i4).tobytes(),
        np.asarray([head["box"], head["omega0"], head["omega_lambda"], head["h"]], f8).tobytes(),
        np.zeros(2, i4).tobytes(),  # FlagAge, FlagMetals
        (total >> np.uint64(32)).astype(u4).tobytes(),
        np.zeros(1, i4).tobytes(),  # flag_entropy_instead_u
    ]
    raw = b"".join(parts)
    assert len(raw) == 196
    return raw + b"\0" * 60


def write_gadget2(path, head, blocks, fmt=1, order="<", record_overrides=None):
    """Write a Gadget-2 binary file.

    ``blocks`` is a list of (label, bytes-or-array) after the header, in file
    order (POS, VEL, ID[, MASS]). ``record_overrides`` maps a label to a wrong
    length to write in its trailing marker (for corrupt-file tests).
    """
    record_overrides = record_overrides or {}
    u4 = order + "u4"
    with open(path, "wb") as f:
        for label, data in [("HEAD", _header_bytes(head, order)), *blocks]:
            raw = data if isinstance(data, bytes) else np.ascontiguousarray(data).tobytes()
            if fmt == 2:
                f.write(np.asarray([8], u4).tobytes())
                f.write(label.ljust(4).encode())
                f.write(np.asarray([len(raw) + 8], u4).tobytes())
                f.write(np.asarray([8], u4).tobytes())
            f.write(np.asarray([len(raw)], u4).tobytes())
            f.write(raw)
            f.write(np.asarray([record_overrides.get(label, len(raw))], u4).tobytes())


def write_gadget2_ic(path, gas_pos, dm_pos, *, time=0.0, masses=(0.1, 0.5), u=100.0, order="<"):
    """A gas + dark-matter Gadget-2 IC file as IC generators write one (format 1).

    The header leaves NumFiles, BoxSize, Omega0, OmegaLambda and HubbleParam 0 (the
    code takes them from its parameter file), and Time as given (0: unset too). Gas
    (type 0) has ids 1..N_gas, the dark matter (type 1) N_gas + 1..N_gas + N_dm in the
    order of ``dm_pos``; velocities are zero, the masses are in Massarr (no MASS
    block), and the gas's internal energy ``u`` follows as the U block (user guide,
    section 6.1: blocks POS, VEL, ID, MASS for types without a Massarr entry, then
    U for the gas).
    """
    n_gas, n_dm = len(gas_pos), len(dm_pos)
    npart = [n_gas, n_dm, 0, 0, 0, 0]
    head = dict(
        npart=npart,
        npart_total=npart,
        massarr=[masses[0], masses[1], 0, 0, 0, 0],
        time=time,
        redshift=1 / time - 1 if time else 0.0,
        box=0.0,
        omega0=0.0,
        omega_lambda=0.0,
        h=0.0,
        num_files=0,
    )
    pos = np.concatenate([gas_pos, dm_pos])
    ids = np.arange(1, n_gas + n_dm + 1, dtype=np.uint32)
    blocks = gadget2_blocks(pos, np.zeros_like(pos), ids, order)
    blocks.append(("U", np.full(n_gas, u, order + "f4")))
    write_gadget2(path, head, blocks, order=order)


def gadget2_blocks(pos, vel, ids, order="<", id_dtype="u4", masses=None):
    """POS, VEL, ID (and MASS) blocks as the writer wants them."""
    blocks = [
        ("POS", np.asarray(pos, order + "f4")),
        ("VEL", np.asarray(vel, order + "f4")),
        ("ID", np.asarray(ids, order + id_dtype)),
    ]
    if masses is not None:
        blocks.append(("MASS", np.asarray(masses, order + "f4")))
    return blocks


def write_gadget_hdf5(
    path,
    pos,
    vel,
    ids,
    *,
    time,
    box,
    omega0,
    omega_lambda,
    h,
    flavour="gadget3",
    num_files=1,
    npart_total=None,
    species=1,
    mass=1.0,
    unit_length_cm=None,
):
    """Write one Gadget-3, Gadget-4 or AREPO HDF5 snapshot file.

    gadget3: cosmology in /Header, no unit attributes (units from
    ``unit_length_cm`` in /Header if given). gadget4: cosmology and units in
    /Parameters, datasets carry a_scaling, h_scaling, length_scaling,
    velocity_scaling and to_cgs. arepo: cosmology in /Header, units in
    /Header, dataset attributes as Gadget-4.
    """
    n = len(ids)
    this_file = np.zeros(6, np.int64)
    this_file[species] = n
    total = np.zeros(6, np.uint64)
    total[species] = n if npart_total is None else npart_total
    masses = np.zeros(6)
    masses[species] = mass
    with h5py.File(path, "w") as f:
        hd = f.create_group("Header").attrs
        hd["NumPart_ThisFile"] = this_file.astype(np.int32)
        hd["NumPart_Total"] = (total & np.uint64(0xFFFFFFFF)).astype(np.uint32)
        hd["NumPart_Total_HighWord"] = (total >> np.uint64(32)).astype(np.uint32)
        hd["MassTable"] = masses
        hd["Time"] = time
        hd["Redshift"] = 1 / time - 1
        hd["BoxSize"] = box
        hd["NumFilesPerSnapshot"] = num_files
        if flavour in ("gadget3", "arepo"):
            hd["Omega0"] = omega0
            hd["OmegaLambda"] = omega_lambda
            hd["HubbleParam"] = h
        if flavour == "gadget4":
            pa = f.create_group("Parameters").attrs
            pa["Omega0"] = omega0
            pa["OmegaLambda"] = omega_lambda
            pa["HubbleParam"] = h
            pa["UnitLength_in_cm"] = unit_length_cm or KPC_CM
            pa["UnitVelocity_in_cm_per_s"] = 1e5
            pa["ComovingIntegrationOn"] = 1
        if flavour == "arepo":
            hd["UnitLength_in_cm"] = unit_length_cm or KPC_CM
            hd["UnitVelocity_in_cm_per_s"] = 1e5
        if flavour == "gadget3" and unit_length_cm is not None:
            hd["UnitLength_in_cm"] = unit_length_cm
        g = f.create_group(f"PartType{species}")
        c = g.create_dataset("Coordinates", data=np.asarray(pos, np.float32))
        v = g.create_dataset("Velocities", data=np.asarray(vel, np.float32))
        g.create_dataset("ParticleIDs", data=np.asarray(ids, np.uint64))
        if flavour in ("gadget4", "arepo"):
            unit = unit_length_cm or KPC_CM
            for d, a_s, h_s, cgs, ls, vs in (
                (c, 1.0, -1.0, unit, 1.0, 0.0),
                (v, 0.5, 0.0, 1e5, 0.0, 1.0),
            ):
                d.attrs["a_scaling"] = a_s
                d.attrs["h_scaling"] = h_s
                d.attrs["length_scaling"] = ls
                d.attrs["mass_scaling"] = 0.0
                d.attrs["velocity_scaling"] = vs
                d.attrs["to_cgs"] = cgs


def write_swift(
    path,
    pos,
    vel,
    ids,
    *,
    scale_factor,
    box,
    omega_m,
    omega_lambda,
    h,
    unit_length_cm=3.08567758149e24,
    velocity_a_exponent=0.0,
    num_files=1,
    npart_total=None,
    with_exponents=True,
):
    """Write one SWIFT snapshot file (h-free internal units, default Mpc and km/s)."""
    n = len(ids)
    this_file = np.zeros(7, np.int64)
    this_file[1] = n
    total = np.zeros(7, np.uint64)
    total[1] = n if npart_total is None else npart_total
    unit_time = unit_length_cm / 1e5  # so that velocities are in km/s
    with h5py.File(path, "w") as f:
        hd = f.create_group("Header").attrs
        hd["Code"] = np.bytes_("SWIFT")
        hd["BoxSize"] = np.full(3, box)
        hd["NumPart_ThisFile"] = this_file
        hd["NumPart_Total"] = (total & np.uint64(0xFFFFFFFF)).astype(np.uint32)
        hd["NumPart_Total_HighWord"] = (total >> np.uint64(32)).astype(np.uint32)
        hd["NumFilesPerSnapshot"] = np.array([num_files])
        hd["Scale-factor"] = np.array([scale_factor])
        hd["Redshift"] = np.array([1 / scale_factor - 1])
        co = f.create_group("Cosmology").attrs
        co["Cosmological run"] = np.array([1])
        co["Omega_m"] = np.array([omega_m])
        co["Omega_lambda"] = np.array([omega_lambda])
        co["h"] = np.array([h])
        co["Scale-factor"] = np.array([scale_factor])
        un = f.create_group("Units").attrs
        un["Unit length in cgs (U_L)"] = np.array([unit_length_cm])
        un["Unit time in cgs (U_t)"] = np.array([unit_time])
        un["Unit mass in cgs (U_M)"] = np.array([1.98841e43])
        g = f.create_group("PartType1")
        c = g.create_dataset("Coordinates", data=np.asarray(pos, np.float64))
        v = g.create_dataset("Velocities", data=np.asarray(vel, np.float32))
        g.create_dataset("ParticleIDs", data=np.asarray(ids, np.uint64))
        g.create_dataset("Masses", data=np.ones(n, np.float32))
        if with_exponents:
            for d, a_exp, u_l, u_t, cgs in (
                (c, 1.0, 1.0, 0.0, unit_length_cm),
                (v, velocity_a_exponent, 1.0, -1.0, unit_length_cm / unit_time),
            ):
                d.attrs["a-scale exponent"] = np.array([a_exp], np.float32)
                d.attrs["h-scale exponent"] = np.array([0.0], np.float32)
                d.attrs["U_L exponent"] = np.array([u_l], np.float32)
                d.attrs["U_t exponent"] = np.array([u_t], np.float32)
                d.attrs["Conversion factor to CGS (not including cosmological corrections)"] = (
                    np.array([cgs])
                )


def _attr_line(name, value):
    value = np.asarray(value)
    if value.dtype.kind in "SU":
        raw = str(value).encode()
        return f"{name} <a1 {len(raw)} {raw.hex().upper()} #HUMANE [ {value} ]"
    value = np.atleast_1d(value)
    dtype = value.dtype.newbyteorder("<")
    data = value.astype(dtype).tobytes().hex().upper()
    return f"{name} {dtype.str} {value.size} {data} #HUMANE [ {' '.join(map(str, value))} ]"


def write_bigfile_block(root, name, array=None, attrs=None, nfile=1):
    """One bigfile block: ``header``, ``attr-v2`` and ``nfile`` data files."""
    block = Path(root) / name
    block.mkdir(parents=True, exist_ok=True)
    if array is None:
        dtype, nmemb, pieces = np.dtype("<i8"), 0, []
    else:
        array = np.asarray(array)
        dtype = array.dtype.newbyteorder("<")
        nmemb = 1 if array.ndim == 1 else array.shape[1]
        pieces = np.array_split(array.astype(dtype), nfile)
    lines = [f"DTYPE: {dtype.str}", f"NMEMB: {nmemb}", f"NFILE: {len(pieces)}"]
    for number, piece in enumerate(pieces):
        (block / f"{number:06X}").write_bytes(np.ascontiguousarray(piece).tobytes())
        checksum = int(np.frombuffer(piece.tobytes(), np.uint8).sum()) if piece.size else 0
        lines.append(f"{number:06X}: {len(piece)} : {checksum} : {checksum}")
    (block / "header").write_text("\n".join(lines) + "\n")
    (block / "attr-v2").write_text(
        "".join(_attr_line(k, v) + "\n" for k, v in (attrs or {}).items())
    )


def write_fastpm(root, pos, vel, ids, header, species=1, nfile=1, header_block="Header"):
    """A FastPM snapshot directory: the header block and 1/Position, 1/Velocity, 1/ID."""
    Path(root).mkdir(parents=True, exist_ok=True)
    write_bigfile_block(root, header_block, attrs=header)
    write_bigfile_block(root, f"{species}/Position", np.asarray(pos, np.float32), nfile=nfile)
    write_bigfile_block(root, f"{species}/Velocity", np.asarray(vel, np.float32), nfile=nfile)
    write_bigfile_block(root, f"{species}/ID", np.asarray(ids, np.int64), nfile=nfile)


# --- initial conditions on a lattice -----------------------------------------


def lattice_ic(delta, box, a_ic, cosmology, offset_cells=0.0):
    """Zel'dovich IC positions: x = q + D(a_ic) psi with psi_k = i k delta_k / k^2."""
    n = delta.shape[0]
    delta_k = rfftn(delta)
    k = [wavenumbers(n, box), wavenumbers(n, box), wavenumbers(n, box, real=True)]
    kx, ky, kz = np.meshgrid(*k, indexing="ij")
    k2 = kx**2 + ky**2 + kz**2
    k2[0, 0, 0] = 1
    growth = cosmology.growth(a_ic)
    q = (np.indices((n, n, n)).reshape(3, -1).T + offset_cells) * (box / n)
    psi = np.stack([irfftn(1j * kd / k2 * delta_k, delta.shape).ravel() for kd in (kx, ky, kz)], 1)
    return ((q + growth * psi) % box).astype(np.float32)


def known_field(n, seed=3):
    """A random field with its Nyquist planes removed (they have no gradient)."""
    rng = np.random.default_rng(seed)
    delta_k = rfftn(rng.normal(0, 1, (n, n, n)))
    delta_k[n // 2], delta_k[:, n // 2], delta_k[:, :, n // 2] = 0, 0, 0
    delta_k[0, 0, 0] = 0
    return irfftn(delta_k, (n, n, n))


def gas_and_dark_matter_ic(path, n=8, box=64.0, a_ic=0.02, time=None, cosmology=None):
    """Write a gas + DM Gadget-2 IC file at ``path`` (write_gadget2_ic); return its field.

    The dark matter is a Zel'dovich lattice at ``a_ic`` of ``known_field(n)`` in a box of
    ``box`` Mpc/h, written in kpc/h, with ids N_gas + 1 + lattice index (N_gas = n^3);
    the gas sits on the lattice shifted by half a cell. The header's Time is ``a_ic``
    unless ``time`` is given (0: unset). Returns the (n, n, n) field at a = 1.
    """
    from bullseye.sim.cosmology import Cosmology

    cosmology = cosmology or Cosmology(omega_m=0.3, omega_lambda=0.7, h=0.7)
    delta = known_field(n)
    dm = lattice_ic(delta, box, a_ic, cosmology) * 1000
    gas = ((np.indices((n, n, n)).reshape(3, -1).T + 0.5) * (box / n) * 1000).astype(np.float32)
    write_gadget2_ic(path, gas, dm, time=a_ic if time is None else time)
    return delta


def write_gadget4_dark_matter(path, n, box_kpc, first_id, seed=9):
    """An evolved Gadget-4 HDF5 snapshot (a = 1, Omega0 0.3, OmegaLambda 0.7, h 0.7) of
    n^3 dark-matter particles at random, ids first_id..first_id + n^3 - 1 shuffled."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, box_kpc, (n**3, 3)).astype(np.float32)
    vel = rng.normal(0, 300, (n**3, 3)).astype(np.float32)
    ids = rng.permutation(n**3).astype(np.uint64) + first_id
    write_gadget_hdf5(
        path,
        pos,
        vel,
        ids,
        time=1.0,
        box=box_kpc,
        omega0=0.3,
        omega_lambda=0.7,
        h=0.7,
        flavour="gadget4",
    )
