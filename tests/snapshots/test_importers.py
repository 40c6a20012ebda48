"""Tests of bullseye.snapshots.importers: every format written by tests/_writers.py from
its published description and read back against known values.

Tolerances: positions and velocities are float32 in every format, so a value
converted in float64 and rounded once agrees with the expected value to one
float32 rounding (relative 6e-8; 1e-7 used); where no conversion applies the
values must be identical.
"""

import importlib.util
import math

import h5py
import numpy as np
import pytest

from _writers import (
    BOX_KPC,
    FASTPM_HEADER,
    gadget2_blocks,
    gadget2_header,
    gas_and_dark_matter_ic,
    header,
    known_field,
    lattice_ic,
    particles,
    write_bigfile_block,
    write_fastpm,
    write_gadget2,
    write_gadget4_dark_matter,
    write_gadget_hdf5,
    write_swift,
)
from bullseye import BullseyeError, Snapshot, read_snapshot, write_snapshot
from bullseye.cli import main
from bullseye.sim.cosmology import Cosmology
from bullseye.snapshots.importers import expand_inputs, import_snapshot, read_foreign

F32 = 1e-7  # one float32 rounding


def expected(values, factor):
    return (values.astype(np.float64) * factor).astype(np.float32)


# --- Gadget-2 binary -------------------------------------------------------


@pytest.mark.parametrize("fmt", [1, 2])
@pytest.mark.parametrize("order", ["<", ">"])
@pytest.mark.parametrize("id_dtype", ["u4", "u8"])
def test_gadget2_round_trip(tmp_path, fmt, order, id_dtype):
    pos, vel, ids = particles(200)
    path = tmp_path / "snap_005"
    blocks = gadget2_blocks(pos, vel, ids, order, id_dtype)
    write_gadget2(path, header(200), blocks, fmt=fmt, order=order)
    snap = read_foreign(path)
    assert snap.source == "gadget2"
    assert snap.box_size == 100.0  # kpc/h detected from BoxSize = 1e5
    assert (snap.scale_factor, snap.omega_m, snap.omega_lambda, snap.h) == (0.25, 0.3, 0.7, 0.7)
    np.testing.assert_array_equal(snap.position, expected(pos, 1e-3))
    # u = v / sqrt(a), a = 1/4: v = u / 2 exactly.
    np.testing.assert_array_equal(snap.velocity, vel / 2)
    np.testing.assert_array_equal(snap.id, ids)
    assert snap.attrs["import_byte_order"] == ("little" if order == "<" else "big")
    assert snap.attrs["import_gadget_format"] == fmt


def test_gadget2_species_with_gas_and_mass_block(tmp_path):
    """Type-1 particles come after the gas in each block; MASS holds only types with Massarr 0."""
    pos, vel, ids = particles(50)
    gas_pos, gas_vel, gas_ids = particles(30, seed=1)
    allpos, allvel = np.concatenate([gas_pos, pos]), np.concatenate([gas_vel, vel])
    allids = np.concatenate([gas_ids + 1000, ids])
    head = gadget2_header(
        [30, 50, 0, 0, 0, 0],
        [30, 50, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, 0],
        0.5,
        BOX_KPC,
        0.3,
        0.7,
        0.7,
        1,
    )
    masses = np.concatenate([np.linspace(0.1, 0.2, 30), np.full(50, 0.7)])
    write_gadget2(tmp_path / "s", head, gadget2_blocks(allpos, allvel, allids, masses=masses))
    snap = read_foreign(tmp_path / "s")
    np.testing.assert_array_equal(snap.id, ids)
    np.testing.assert_array_equal(snap.position, expected(pos, 1e-3))
    np.testing.assert_array_equal(snap.velocity, expected(vel, math.sqrt(0.5)))
    # Unequal masses of the chosen type are refused: bullseye paints unit weights.
    with pytest.raises(BullseyeError, match="unequal masses"):
        read_foreign(tmp_path / "s", species=0)
    masses[35] = 0.8
    write_gadget2(tmp_path / "u", head, gadget2_blocks(allpos, allvel, allids, masses=masses))
    with pytest.raises(BullseyeError, match="unequal masses"):
        read_foreign(tmp_path / "u")


def write_set(tmp_path, pos, vel, ids, files=3, fmt=1, name="snap_010"):
    n = len(ids)
    paths = []
    for i, part in enumerate(np.array_split(np.arange(n), files)):
        path = tmp_path / f"{name}.{i}"
        write_gadget2(
            path,
            header(len(part), files, total=n),
            gadget2_blocks(pos[part], vel[part], ids[part]),
            fmt=fmt,
        )
        paths.append(path)
    return paths


def test_gadget2_multi_file_any_member_or_base(tmp_path):
    pos, vel, ids = particles(301)
    paths = write_set(tmp_path, pos, vel, ids)
    for given in (tmp_path / "snap_010", paths[0], paths[2], paths):
        files, kind = expand_inputs(given)
        assert kind == "gadget2" and files == [str(p) for p in paths]
    snap = read_foreign(tmp_path / "snap_010", chunk=17)  # chunks smaller than a file
    np.testing.assert_array_equal(snap.id, ids)
    np.testing.assert_array_equal(snap.position, expected(pos, 1e-3))


def test_length_unit_detection_and_option(tmp_path):
    pos, vel, ids = particles(8, box=5000.0)
    write_gadget2(tmp_path / "amb", header(8, box=5000.0), gadget2_blocks(pos, vel, ids))
    with pytest.raises(BullseyeError, match="ambiguous"):
        read_foreign(tmp_path / "amb")
    kpc = read_foreign(tmp_path / "amb", length_unit="kpc/h")
    mpc = read_foreign(tmp_path / "amb", length_unit="Mpc/h")
    assert (kpc.box_size, mpc.box_size) == (5.0, 5000.0)
    np.testing.assert_array_equal(mpc.position, pos)
    pos, vel, ids = particles(8, box=500.0)
    write_gadget2(tmp_path / "mpc", header(8, box=500.0), gadget2_blocks(pos, vel, ids))
    assert read_foreign(tmp_path / "mpc").box_size == 500.0


# --- HDF5: Gadget-3/4, AREPO, SWIFT ------------------------------------------


@pytest.mark.parametrize("flavour", ["gadget3", "gadget4", "arepo"])
def test_gadget_hdf5_round_trip(tmp_path, flavour):
    pos, vel, ids = particles(100)
    path = tmp_path / "snap_003.hdf5"
    write_gadget_hdf5(
        path,
        pos,
        vel,
        ids,
        time=0.25,
        box=BOX_KPC,
        omega0=0.3,
        omega_lambda=0.7,
        h=0.7,
        flavour=flavour,
    )
    snap = read_foreign(path)
    assert snap.source == "gadget-hdf5" and snap.box_size == 100.0
    assert (snap.omega_m, snap.omega_lambda, snap.h) == (0.3, 0.7, 0.7)
    np.testing.assert_array_equal(snap.position, expected(pos, 1e-3))
    np.testing.assert_array_equal(snap.velocity, vel / 2)
    np.testing.assert_array_equal(snap.id, ids)


def test_gadget4_units_from_attributes(tmp_path):
    """to_cgs of a Mpc with h_scaling -1 means Mpc/h: no rescaling, even for a box of 5000."""
    pos, vel, ids = particles(20, box=5000.0)
    path = tmp_path / "g4.hdf5"
    write_gadget_hdf5(
        path,
        pos,
        vel,
        ids,
        time=0.5,
        box=5000.0,
        omega0=0.3,
        omega_lambda=0.7,
        h=0.7,
        flavour="gadget4",
        unit_length_cm=3.085678e24,
    )
    snap = read_foreign(path)
    assert snap.box_size == 5000.0
    np.testing.assert_array_equal(snap.position, pos)
    np.testing.assert_array_equal(snap.velocity, expected(vel, math.sqrt(0.5)))
    with pytest.raises(BullseyeError, match="contradicts"):
        read_foreign(path, length_unit="kpc/h")
    with h5py.File(path, "a") as f:
        f["PartType1/Velocities"].attrs["a_scaling"] = 1.0  # the exponent is read, not assumed
    np.testing.assert_allclose(read_foreign(path).velocity, vel * 0.5, rtol=F32)


def test_gadget_hdf5_multi_file(tmp_path):
    pos, vel, ids = particles(90)
    for i, part in enumerate(np.array_split(np.arange(90), 2)):
        write_gadget_hdf5(
            tmp_path / f"snap.{i}.hdf5",
            pos[part],
            vel[part],
            ids[part],
            time=0.25,
            box=BOX_KPC,
            omega0=0.3,
            omega_lambda=0.7,
            h=0.7,
            flavour="gadget4",
            num_files=2,
            npart_total=90,
        )
    snap = read_foreign(tmp_path / "snap")
    np.testing.assert_array_equal(snap.id, ids)
    np.testing.assert_array_equal(snap.position, expected(pos, 1e-3))


def test_swift_h_free_units_and_exponents(tmp_path):
    """SWIFT lengths are h-free (Mpc): x [Mpc/h] = x [Mpc] * h; velocities a dx/dt km/s."""
    h = 0.7
    pos, vel, ids = particles(60, box=100.0)
    path = tmp_path / "swift_0001.hdf5"
    write_swift(
        path, pos, vel, ids, scale_factor=0.5, box=100.0, omega_m=0.3, omega_lambda=0.7, h=h
    )
    snap = read_foreign(path)
    assert snap.source == "swift"
    assert snap.box_size == pytest.approx(70.0, rel=1e-15)
    np.testing.assert_array_equal(snap.position, expected(pos, h))
    np.testing.assert_array_equal(snap.velocity, vel)  # a-scale exponent 0
    write_swift(
        path,
        pos,
        vel,
        ids,
        scale_factor=0.5,
        box=100.0,
        omega_m=0.3,
        omega_lambda=0.7,
        h=h,
        velocity_a_exponent=1.0,
    )
    np.testing.assert_allclose(read_foreign(path).velocity, vel * 0.5, rtol=F32)
    write_swift(
        path,
        pos,
        vel,
        ids,
        scale_factor=0.5,
        box=100.0,
        omega_m=0.3,
        omega_lambda=0.7,
        h=h,
        with_exponents=False,
    )
    with pytest.raises(BullseyeError, match="a-scale exponent"):
        read_foreign(path)


# --- FastPM bigfile -------------------------------------------------------------


def test_fastpm_round_trip(tmp_path):
    pos, vel, ids = particles(70, box=100.0)
    write_fastpm(tmp_path / "fastpm_0.5000", pos, vel, ids, FASTPM_HEADER, nfile=3)
    snap = read_foreign(tmp_path / "fastpm_0.5000")
    assert snap.source == "fastpm" and snap.box_size == 100.0
    assert (snap.scale_factor, snap.omega_m, snap.h) == (0.5, 0.3, 0.7)
    np.testing.assert_array_equal(snap.position, pos)
    np.testing.assert_array_equal(snap.velocity, vel)
    np.testing.assert_array_equal(snap.id, ids)


def test_fastpm_old_root_header_uses_rsd_factor(tmp_path):
    """Old files: header in the root block, no HubbleParam; v = Velocity * RSDFactor * 100 a E."""
    a = 0.25
    efunc = Cosmology(omega_m=1.0, omega_lambda=0.0).efunc(a)
    assert efunc == pytest.approx(a**-1.5, rel=1e-12)  # Einstein-de Sitter
    rsd = 1 / (100 * a * efunc)
    head = dict(
        BoxSize=np.array([64.0]),
        ScalingFactor=np.array([a]),
        OmegaM=np.array([1.0]),
        RSDFactor=np.array([rsd]),
    )
    pos, vel, ids = particles(40, box=64.0)
    write_fastpm(tmp_path / "old", pos, vel, ids, head, header_block=".")
    with pytest.raises(BullseyeError, match="HubbleParam"):
        read_foreign(tmp_path / "old")
    snap = read_foreign(tmp_path / "old", hubble=0.5)
    assert (snap.omega_lambda, snap.h) == (0.0, 0.5)
    np.testing.assert_allclose(snap.velocity, vel, rtol=F32)  # RSDFactor * 100 a E = 1


@pytest.mark.skipif(importlib.util.find_spec("bigfile") is None, reason="bigfile not installed")
def test_fastpm_against_bigfile_package(tmp_path):
    """A file written by the maintained bigfile library reads back exactly."""
    import bigfile

    pos, vel, ids = particles(1000, box=100.0)
    with bigfile.File(str(tmp_path / "bf"), create=True) as f:
        with f.create("Header", dtype=None, size=0) as block:
            for key, value in FASTPM_HEADER.items():
                block.attrs[key] = value
        f.create_from_array("1/Position", pos, Nfile=3)
        f.create_from_array("1/Velocity", vel, Nfile=2)
        f.create_from_array("1/ID", ids.astype(np.int64), Nfile=1)
    snap = read_foreign(tmp_path / "bf", chunk=333)
    np.testing.assert_array_equal(snap.position, pos)
    np.testing.assert_array_equal(snap.velocity, vel)
    np.testing.assert_array_equal(snap.id, ids)
    # and our writer's layout is one the library reads
    write_fastpm(tmp_path / "ours", pos, vel, ids, FASTPM_HEADER, nfile=2)
    with bigfile.File(str(tmp_path / "ours")) as f:
        np.testing.assert_array_equal(f["1/Position"][:], pos)
        assert f["Header"].attrs["OmegaM"][0] == 0.3


@pytest.mark.skipif(importlib.util.find_spec("pynbody") is None, reason="pynbody not installed")
def test_gadget2_against_pynbody(tmp_path):
    """pynbody (a maintained reader) sees the same raw Gadget-2 values."""
    import pynbody

    pos, vel, ids = particles(512)
    write_gadget2(tmp_path / "pb", header(512), gadget2_blocks(pos, vel, ids))
    theirs = pynbody.load(str(tmp_path / "pb"))
    ours = read_foreign(tmp_path / "pb")
    order = np.argsort(np.asarray(theirs["iord"]))
    mine = np.argsort(ours.id)
    np.testing.assert_array_equal(np.asarray(theirs["iord"])[order], ours.id[mine])
    # pynbody keeps Gadget's raw kpc/h and u; the scaling by 1e-3 and sqrt(a) = 1/2
    # is ours, done in float64 from the same float32 numbers.
    raw_pos = np.asarray(theirs["pos"], np.float64)[order]
    np.testing.assert_array_equal(expected(raw_pos, 1e-3), ours.position[mine])
    np.testing.assert_array_equal(np.asarray(theirs["vel"])[order] / 2, ours.velocity[mine])


# --- import_snapshot: output file, initial conditions ---------------------------


def test_import_writes_the_snapshot_layout(tmp_path):
    """The streamed file has exactly write_snapshot's datasets, units and attributes."""
    pos, vel, ids = particles(64)
    write_gadget2(tmp_path / "g", header(64), gadget2_blocks(pos, vel, ids))
    snap = import_snapshot(tmp_path / "g", tmp_path / "out.h5", chunk=10)
    assert snap.attrs["lagrangian_id_offset"] == 1  # ids 1..64, a 4^3 lattice
    write_snapshot(tmp_path / "ref.h5", snap)
    with h5py.File(tmp_path / "out.h5") as a, h5py.File(tmp_path / "ref.h5") as b:
        names = []
        a.visit(names.append)
        ref = []
        b.visit(ref.append)
        assert names == ref
        assert set(a.attrs) == set(b.attrs)
        for name in names:
            assert dict(a[name].attrs) == dict(b[name].attrs)
            if isinstance(a[name], h5py.Dataset):
                assert a[name].dtype == b[name].dtype
                np.testing.assert_array_equal(a[name][...], b[name][...])
    again = read_snapshot(tmp_path / "out.h5")
    np.testing.assert_array_equal(again.position, snap.position)


@pytest.mark.parametrize("offset_cells", [0.0, 0.5])
def test_initial_conditions_give_the_field_back(tmp_path, offset_cells):
    """-div psi of an IC made from a known field, scaled by 1/D(a_ic), is that field."""
    n, box, a_ic = 16, 64.0, 0.02
    cosmology = Cosmology(omega_m=0.3, omega_lambda=0.7, h=0.7)
    delta = known_field(n)
    ic_pos = lattice_ic(delta, box, a_ic, cosmology, offset_cells) * 1000  # kpc/h
    order = np.random.default_rng(4).permutation(n**3)  # files not in id order
    ids = (np.arange(n**3) + 1)[order].astype(np.uint64)
    ic_pos = ic_pos[order]
    vel = np.zeros_like(ic_pos)
    for i, part in enumerate(np.array_split(np.arange(n**3), 2)):
        head = header(len(part), 2, total=n**3, a=a_ic, box=box * 1000)
        write_gadget2(
            tmp_path / f"ics.{i}", head, gadget2_blocks(ic_pos[part], vel[part], ids[part])
        )
    final, fvel, fids = particles(n**3, box=box * 1000, seed=9)
    write_gadget2(
        tmp_path / "snap", header(n**3, a=1.0, box=box * 1000), gadget2_blocks(final, fvel, fids)
    )
    snap = import_snapshot(
        tmp_path / "snap", tmp_path / "out.h5", initial_conditions=tmp_path / "ics", chunk=1000
    )
    assert snap.attrs["lagrangian_id_offset"] == 1
    # Float32 positions of ~64 Mpc/h carry 4e-6 Mpc/h rounding against displacements
    # D psi ~ 0.03 Mpc/h: a relative error of order 1e-4 in delta.
    err = np.abs(snap.delta_linear - delta).max() / delta.std()
    assert err < 1e-3, err


def test_initial_conditions_wrong_ids_refused(tmp_path):
    n, box = 8, 64.0
    delta = known_field(n)
    pos = lattice_ic(delta, box, 0.02, Cosmology(omega_m=1.0)) * 1000
    ids = np.random.default_rng(0).permutation(n**3).astype(np.uint64)  # not the lattice index
    write_gadget2(
        tmp_path / "ics",
        header(n**3, a=0.02, box=box * 1000),
        gadget2_blocks(pos, np.zeros_like(pos), ids),
    )
    write_gadget2(
        tmp_path / "snap",
        header(n**3, a=1.0, box=box * 1000),
        gadget2_blocks(pos, np.zeros_like(pos), ids),
    )
    with pytest.raises(BullseyeError, match="not a Lagrangian lattice"):
        import_snapshot(tmp_path / "snap", tmp_path / "o.h5", initial_conditions=tmp_path / "ics")
    assert not (tmp_path / "o.h5").exists()


# --- initial conditions as IC generators write them ------------------------------

COSMOLOGY = dict(omega_m=0.3, omega_lambda=0.7, h=0.7)


def test_ids_counted_from_n_gas_plus_one(tmp_path):
    """Gadget gas + DM ICs number the DM from N_gas + 1: the offset is any smallest id."""
    n, box = 8, 64.0
    ics = tmp_path / "ics"
    delta = gas_and_dark_matter_ic(ics, n, box)
    write_gadget4_dark_matter(tmp_path / "snap.hdf5", n, box * 1000, first_id=n**3 + 1)
    given = dict(box_size=box * 1000, **COSMOLOGY)
    # The evolved snapshot is Gadget-4 HDF5, its ICs Gadget-2 binary: each format is
    # detected on its own, also when the snapshot's is named.
    snap = import_snapshot(
        tmp_path / "snap.hdf5",
        tmp_path / "out.h5",
        format="gadget-hdf5",
        initial_conditions=ics,
        **given,
    )
    assert snap.attrs["lagrangian_id_offset"] == n**3 + 1
    err = np.abs(snap.delta_linear - delta).max() / delta.std()
    assert err < 1e-3, err  # float32 positions, as in test_initial_conditions_give_the_field_back
    again = import_snapshot(
        tmp_path / "snap.hdf5",
        tmp_path / "again.h5",
        initial_conditions=ics,
        id_offset=n**3 + 1,
        **given,
    )
    np.testing.assert_array_equal(again.delta_linear, snap.delta_linear)
    with pytest.raises(BullseyeError, match="not a lattice index"):
        import_snapshot(
            tmp_path / "snap.hdf5",
            tmp_path / "bad.h5",
            initial_conditions=ics,
            id_offset=1,
            **given,
        )
    assert not (tmp_path / "bad.h5").exists()


def test_id_offset_is_any_integer(tmp_path):
    """A full header, DM ids from N_gas + 1 = 513: the default offset is that smallest id."""
    n, box, a_ic = 8, 64.0, 0.02
    delta = known_field(n)
    pos = lattice_ic(delta, box, a_ic, Cosmology(omega_m=0.3, omega_lambda=0.7, h=0.7)) * 1000
    ids = np.arange(n**3, dtype=np.uint64) + n**3 + 1
    write_gadget2(
        tmp_path / "ics",
        header(n**3, a=a_ic, box=box * 1000),
        gadget2_blocks(pos, np.zeros_like(pos), ids),
    )
    final, fvel, _ = particles(n**3, box=box * 1000, seed=9)
    write_gadget2(
        tmp_path / "snap", header(n**3, a=1.0, box=box * 1000), gadget2_blocks(final, fvel, ids)
    )
    for offset in (None, n**3 + 1):
        snap = import_snapshot(
            tmp_path / "snap",
            tmp_path / "o.h5",
            initial_conditions=tmp_path / "ics",
            id_offset=offset,
        )
        assert snap.attrs["lagrangian_id_offset"] == n**3 + 1
        err = np.abs(snap.delta_linear - delta).max() / delta.std()
        assert err < 1e-3, err


def test_ic_redshift_for_ics_without_time(tmp_path):
    """--redshift belongs to the snapshot; an IC header without Time takes --ic-redshift."""
    n, box = 8, 64.0
    ics = tmp_path / "ics"
    delta = gas_and_dark_matter_ic(ics, n, box, time=0.0)
    write_gadget4_dark_matter(tmp_path / "snap.hdf5", n, box * 1000, first_id=n**3 + 1)
    given = dict(box_size=box * 1000, **COSMOLOGY)
    with pytest.raises(BullseyeError, match=r"ics: .*Time.*--ic-redshift"):
        import_snapshot(tmp_path / "snap.hdf5", tmp_path / "o.h5", initial_conditions=ics, **given)
    snap = import_snapshot(
        tmp_path / "snap.hdf5", tmp_path / "o.h5", initial_conditions=ics, ic_redshift=49.0, **given
    )
    assert snap.scale_factor == 1.0
    err = np.abs(snap.delta_linear - delta).max() / delta.std()
    assert err < 1e-3, err


# --- errors: one line naming the file, exit status 2, no output -----------------


def bad_inputs(tmp_path):
    """(name, input path(s), expected message fragment) for each broken file."""
    pos, vel, ids = particles(50)
    cases = []
    good = tmp_path / "good"
    write_gadget2(good, header(50), gadget2_blocks(pos, vel, ids))
    raw = good.read_bytes()
    (tmp_path / "truncated").write_bytes(raw[: len(raw) - 300])
    cases.append(("truncated", tmp_path / "truncated", "truncated file"))
    write_gadget2(
        tmp_path / "marker", header(50), gadget2_blocks(pos, vel, ids), record_overrides={"VEL": 12}
    )
    cases.append(("marker", tmp_path / "marker", "wrong block size"))
    write_gadget2(tmp_path / "short", header(50), gadget2_blocks(pos[:40], vel, ids))
    cases.append(("block size", tmp_path / "short", "wrong block size"))
    write_set(tmp_path, pos, vel, ids, files=2, name="mixed")
    write_gadget2(
        tmp_path / "mixed.1",
        header(25, 2, total=50, box=2 * BOX_KPC),
        gadget2_blocks(pos[25:], vel[25:], ids[25:]),
    )
    cases.append(("inconsistent", tmp_path / "mixed", "inconsistent headers"))
    write_gadget2(tmp_path / "count", header(50, total=60), gadget2_blocks(pos, vel, ids))
    cases.append(("count", tmp_path / "count", "inconsistent headers"))
    nan = pos.copy()
    nan[7, 1] = np.nan
    write_gadget2(tmp_path / "nan", header(50), gadget2_blocks(nan, vel, ids))
    cases.append(("nan", tmp_path / "nan", "NaN"))
    h5 = tmp_path / "novel.hdf5"
    write_gadget_hdf5(h5, pos, vel, ids, time=0.5, box=BOX_KPC, omega0=0.3, omega_lambda=0.7, h=0.7)
    with h5py.File(h5, "a") as f:
        del f["PartType1/Velocities"]
    cases.append(("missing dataset", h5, "missing dataset"))
    write_fastpm(tmp_path / "fp", pos / 1000, vel, ids, FASTPM_HEADER, nfile=2)
    data = tmp_path / "fp" / "1" / "Velocity" / "000001"
    data.write_bytes(data.read_bytes()[:-12])
    cases.append(("bigfile truncated", tmp_path / "fp", "truncated file"))
    # Issue 23: an object DTYPE gave numpy's traceback ("Cannot read into object array").
    for name, dtype in (("object", "|O"), ("complex", "<c8"), ("text", "|S4")):
        write_fastpm(tmp_path / f"fp-{name}", pos / 1000, vel, ids, FASTPM_HEADER)
        block = tmp_path / f"fp-{name}" / "1" / "Position" / "header"
        block.write_text(block.read_text().replace("DTYPE: <f4", f"DTYPE: {dtype}"))
        cases.append((f"bigfile {name} dtype", tmp_path / f"fp-{name}", "not a plain number type"))
    h5 = tmp_path / "strings.hdf5"
    write_gadget_hdf5(h5, pos, vel, ids, time=0.5, box=BOX_KPC, omega0=0.3, omega_lambda=0.7, h=0.7)
    with h5py.File(h5, "a") as f:
        del f["PartType1/Coordinates"]
        f["PartType1/Coordinates"] = np.array([["1.0"] * 3] * 50, dtype=h5py.string_dtype())
    cases.append(("object dataset", h5, "/PartType1/Coordinates has data type '|O'"))
    return cases


def test_broken_inputs_fail_cleanly(tmp_path, capsys):
    for name, path, message in bad_inputs(tmp_path):
        out = tmp_path / f"out-{name.replace(' ', '_')}.h5"
        status = main(["import", str(path), "--output", str(out)])
        err = capsys.readouterr().err
        assert status == 2, name
        assert len(err.strip().splitlines()) == 1, (name, err)
        assert message in err, (name, err)
        assert str(path.name) in err, (name, err)
        assert not out.exists(), name
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".out")]
    assert not leftovers


def test_cli_import(tmp_path, capsys):
    pos, vel, ids = particles(27, box=5000.0)
    write_gadget2(tmp_path / "s", header(27, box=5000.0), gadget2_blocks(pos, vel, ids), fmt=2)
    assert main(["import", str(tmp_path / "s"), "-o", str(tmp_path / "o.h5")]) == 2
    assert "--length-unit" in capsys.readouterr().err
    args = ["import", str(tmp_path / "s"), "-o", str(tmp_path / "o.h5"), "--length-unit", "Mpc/h"]
    assert main(args) == 0
    snap = read_snapshot(tmp_path / "o.h5")
    assert isinstance(snap, Snapshot) and snap.source == "gadget2" and snap.box_size == 5000.0
    np.testing.assert_array_equal(snap.position, pos)
    assert main([*args[:-2], "--format", "swift"]) == 2
    assert "not swift" in capsys.readouterr().err


def test_bigfile_block_attrs_round_trip(tmp_path):
    from bullseye.snapshots._formats.bigfile import BigBlock

    write_bigfile_block(
        tmp_path, "B", np.arange(10.0), attrs={"x": np.array([1.5, 2.5]), "s": "hi"}, nfile=4
    )
    block = BigBlock(tmp_path / "B")
    np.testing.assert_array_equal(block.read(2, 9), np.arange(2.0, 9.0))
    np.testing.assert_array_equal(block.attrs["x"], [1.5, 2.5])
    assert block.attrs["s"] == "hi"
