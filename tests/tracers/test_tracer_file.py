"""The tracer file: a round trip that keeps every array bit for bit and the provenance,
units on every dataset, fletcher32, atomic writes and one-line errors."""

import json

import h5py
import numpy as np
import pytest

from _snapshots import lattice_snapshot
from bullseye import BullseyeError
from bullseye.tracers import make_tracers, read_tracers, tracer_snapshot, write_tracers
from bullseye.tracers.tracer_set import TracerSet


def _tracers():
    field = np.random.default_rng(2).normal(size=(8, 8, 8))
    snap = lattice_snapshot(field, 16.0, displacement_scale=0.3)
    return snap, make_tracers(snap, "lagrangian", seed=1, number_density=0.02, nu=0.0)


def test_the_round_trip_keeps_the_arrays_and_the_provenance(tmp_path):
    snap, tracers = _tracers()
    write_tracers(tmp_path / "t.h5", tracers)
    back = read_tracers(tmp_path / "t.h5")
    np.testing.assert_array_equal(back.position, tracers.position)
    np.testing.assert_array_equal(back.velocity, tracers.velocity)
    assert back.box_size == tracers.box_size and back.weight is None
    assert back.provenance == tracers.provenance
    with h5py.File(tmp_path / "t.h5") as f:
        assert f["tracers/position"].fletcher32 and f["tracers/velocity"].fletcher32
        assert f["tracers/position"].attrs["units"] == "Mpc/h, comoving"
        assert f.attrs["kind"] == "lagrangian" and f.attrs["radius"] == "none"
        assert '"radius": "Mpc/h"' in f.attrs["provenance_units"]
        assert f.attrs["number_density"] == pytest.approx(tracers.number_density)


def test_weights_travel_and_the_snapshot_view_keeps_the_background(tmp_path):
    snap, tracers = _tracers()
    weight = np.full(tracers.n_tracers, 0.5, np.float32)
    weighted = TracerSet(
        tracers.position, tracers.velocity, tracers.box_size, weight, tracers.provenance
    )
    write_tracers(tmp_path / "w.h5", weighted)
    np.testing.assert_array_equal(read_tracers(tmp_path / "w.h5").weight, 0.5)
    view = tracer_snapshot(tracers)
    assert (view.scale_factor, view.omega_m, view.h) == (snap.scale_factor, snap.omega_m, snap.h)
    assert view.attrs == {"tracer_kind": "lagrangian", "n_side": 8}
    np.testing.assert_array_equal(view.position, tracers.position)


def test_a_file_that_is_not_a_tracer_file_is_refused_in_one_line(tmp_path):
    with pytest.raises(BullseyeError, match="no such file"):
        read_tracers(tmp_path / "missing.h5")
    (tmp_path / "text.h5").write_text("hello")
    with pytest.raises(BullseyeError, match="not an HDF5 tracer file"):
        read_tracers(tmp_path / "text.h5")
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(BullseyeError, match="not a bullseye tracer file"):
        read_tracers(tmp_path / "other.h5")


def test_a_failed_write_leaves_no_file(tmp_path):
    _, tracers = _tracers()
    bad = TracerSet(tracers.position[:, :2], tracers.velocity, 16.0, provenance={})
    with pytest.raises(BullseyeError, match=r"\(N, 3\)"):
        write_tracers(tmp_path / "bad.h5", bad)
    assert list(tmp_path.iterdir()) == []


def test_a_kinds_own_provenance_tables_and_numpy_values_are_written(tmp_path):
    _, tracers = _tracers()
    extra = {"n_halos": np.int64(40), "masses": np.array([1.0, 2.0]), "hod": {"alpha": 1.0}}
    rich = TracerSet(tracers.position, tracers.velocity, 16.0, None,
                     {**tracers.provenance, **extra})  # fmt: skip
    write_tracers(tmp_path / "r.h5", rich)
    back = read_tracers(tmp_path / "r.h5").provenance
    assert back["n_halos"] == 40 and back["masses"] == [1.0, 2.0]
    assert json.loads(back["hod"]) == {"alpha": 1.0}
