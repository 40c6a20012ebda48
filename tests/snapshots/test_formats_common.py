"""Tests of bullseye.snapshots._formats.common's header values given by the user
(GivenHeader, resolve_header), through every reader: IC-generator headers that leave
BoxSize, the cosmology, NumFiles (and Time) 0, and given values that replace a
header's own with a note.
"""

import warnings

import numpy as np
import pytest

from _writers import (
    BOX_KPC,
    FASTPM_HEADER,
    gadget2_blocks,
    gadget2_header,
    gas_and_dark_matter_ic,
    header,
    particles,
    write_fastpm,
    write_gadget2,
    write_gadget_hdf5,
    write_swift,
)
from bullseye import BullseyeError
from bullseye.snapshots.importers import HeaderNote, read_foreign

COSMOLOGY = dict(omega_m=0.3, omega_lambda=0.7, h=0.7)


def test_ic_file_names_the_missing_header_values(tmp_path):
    """BoxSize, Omega0, OmegaLambda, HubbleParam 0 (and Time 0): said so, with the options."""
    ics = tmp_path / "ics"
    gas_and_dark_matter_ic(ics)
    with pytest.raises(BullseyeError) as error:
        read_foreign(ics)
    message = str(error.value)
    assert "\n" not in message and "file(s)" not in message, message
    for word in ("BoxSize", "Omega0", "OmegaLambda", "HubbleParam"):
        assert word in message, message
    for option in ("--box-size", "--omega-m", "--omega-lambda", "--h"):
        assert option in message, message
    assert "Time" not in message and "--redshift" not in message, message
    ics = tmp_path / "ics"
    gas_and_dark_matter_ic(ics, time=0.0)
    with pytest.raises(BullseyeError, match=r"Time.*--redshift"):
        read_foreign(ics, box_size=64000.0, **COSMOLOGY)


def test_ic_file_read_with_the_given_header_values(tmp_path):
    ics = tmp_path / "ics"
    gas_and_dark_matter_ic(ics, time=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # filling zero header values is no note
        snap = read_foreign(ics, box_size=64000.0, redshift=49.0, **COSMOLOGY)
    assert snap.box_size == 64.0  # the given box is in the file's unit: kpc/h from 64000
    assert (snap.omega_m, snap.omega_lambda, snap.h) == (0.3, 0.7, 0.7)
    assert snap.scale_factor == pytest.approx(0.02, rel=1e-15)
    assert snap.attrs["import_redshift"] == pytest.approx(49.0, rel=1e-15)
    assert snap.attrs["import_header_given"] == "box_size omega_m omega_lambda h redshift"
    np.testing.assert_array_equal(np.sort(snap.id), np.arange(8**3) + 8**3 + 1)  # DM only
    assert snap.attrs["lagrangian_id_offset"] == 8**3 + 1


def test_open_model_keeps_a_zero_omega_lambda(tmp_path):
    """OmegaLambda = 0 beside a set Omega0 is an open model, not a missing value."""
    pos, vel, ids = particles(27)
    head = gadget2_header(
        [0, 27, 0, 0, 0, 0],
        [0, 27, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        0.5,
        BOX_KPC,
        0.34,
        0.0,
        2 / 3,
        1,
    )
    write_gadget2(tmp_path / "open", head, gadget2_blocks(pos, vel, ids))
    snap = read_foreign(tmp_path / "open")
    assert (snap.omega_m, snap.omega_lambda) == (0.34, 0.0)


def test_num_files_zero_is_one_file(tmp_path):
    pos, vel, ids = particles(27)
    write_gadget2(tmp_path / "g", header(27, num_files=0), gadget2_blocks(pos, vel, ids))
    np.testing.assert_array_equal(read_foreign(tmp_path / "g").id, ids)
    h5 = tmp_path / "g.hdf5"
    write_gadget_hdf5(h5, pos, vel, ids, time=0.5, box=BOX_KPC, num_files=0, **omega0(COSMOLOGY))
    np.testing.assert_array_equal(read_foreign(h5).id, ids)


def omega0(cosmology):
    """COSMOLOGY in write_gadget_hdf5's Gadget names."""
    return dict(
        omega0=cosmology["omega_m"], omega_lambda=cosmology["omega_lambda"], h=cosmology["h"]
    )


def each_format(tmp_path, pos, vel, ids):
    """One file per format, a = 0.5 and COSMOLOGY in each header: (format, path)."""
    write_gadget2(tmp_path / "g2", header(len(ids), a=0.5), gadget2_blocks(pos, vel, ids))
    write_gadget_hdf5(
        tmp_path / "g4.hdf5",
        pos,
        vel,
        ids,
        time=0.5,
        box=BOX_KPC,
        flavour="gadget4",
        **omega0(COSMOLOGY),
    )
    write_swift(
        tmp_path / "sw.hdf5", pos / 1000, vel, ids, scale_factor=0.5, box=100.0, **COSMOLOGY
    )
    write_fastpm(tmp_path / "fp", pos / 1000, vel, ids, FASTPM_HEADER)
    return [
        ("gadget2", tmp_path / "g2"),
        ("gadget-hdf5", tmp_path / "g4.hdf5"),
        ("swift", tmp_path / "sw.hdf5"),
        ("fastpm", tmp_path / "fp"),
    ]


def test_given_header_values_win_with_a_note(tmp_path):
    """Every reader: a given value replaces the header's; differing, with one HeaderNote."""
    pos, vel, ids = particles(27)
    for name, path in each_format(tmp_path, pos, vel, ids):
        own = read_foreign(path)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the header's own values: no note
            same = read_foreign(path, omega_m=own.omega_m, h=own.h, redshift=1.0)
        assert (same.omega_m, same.h, same.scale_factor) == (own.omega_m, own.h, 0.5), name
        with pytest.warns(HeaderNote) as notes:
            given = read_foreign(path, omega_m=0.25, omega_lambda=0.75, redshift=3.0)
        assert len(notes) == 3, (name, [str(n.message) for n in notes])
        assert all(str(path.name) in str(n.message) for n in notes), name
        assert (given.omega_m, given.omega_lambda, given.scale_factor) == (0.25, 0.75, 0.25), name
        assert given.attrs["import_redshift"] == 3.0, name
        # the box is in the file's length unit: twice the header's value, twice the box
        stored_box = own.box_size / own.attrs["import_length_unit_mpc_h"]
        with pytest.warns(HeaderNote, match="BoxSize"):
            double = read_foreign(path, box_size=2 * stored_box)
        assert double.box_size == pytest.approx(2 * own.box_size, rel=1e-12), name
        np.testing.assert_array_equal(double.position, own.position)


def test_given_header_values_are_checked(tmp_path):
    pos, vel, ids = particles(27)
    write_gadget2(tmp_path / "g", header(27), gadget2_blocks(pos, vel, ids))
    for bad, message in (
        (dict(box_size=-1.0), "given box size"),
        (dict(omega_m=0.0), "given Omega_m"),
        (dict(h=float("nan")), "given h"),
        (dict(redshift=-1.0), "given redshift"),
        (dict(omega_lambda=float("inf")), "given Omega_Lambda"),
    ):
        with pytest.raises(BullseyeError, match=message):
            read_foreign(tmp_path / "g", **bad)
