import h5py
import numpy as np
import pytest

from bullseye import BullseyeError, Snapshot, read_snapshot, write_snapshot


def _snapshot(n=4, box=10.0):
    rng = np.random.default_rng(0)
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=0.34,
        omega_lambda=0.0,
        h=2 / 3,
        position=rng.uniform(0, box, (n**3, 3)).astype(np.float32),
        velocity=rng.normal(0, 300, (n**3, 3)).astype(np.float32),
        id=np.arange(n**3, dtype=np.uint64),
        delta_linear=rng.normal(size=(n, n, n)).astype(np.float32),
        attrs={"seed": 7, "n_side": n},
    )


def test_round_trip_is_exact(tmp_path):
    snap = _snapshot()
    write_snapshot(tmp_path / "s.h5", snap)
    back = read_snapshot(tmp_path / "s.h5")
    for name in ("position", "velocity", "id", "delta_linear"):
        assert np.array_equal(getattr(back, name), getattr(snap, name))
    assert back.box_size == 10.0 and back.omega_m == 0.34 and back.attrs["seed"] == 7
    with h5py.File(tmp_path / "s.h5") as f:
        assert f.attrs["bullseye_version"]
        assert f.attrs["source"] == "bullseye"
    assert [p.name for p in tmp_path.iterdir()] == ["s.h5"]


def test_position_that_rounds_to_box_is_wrapped_to_zero(tmp_path):
    snap = _snapshot()
    snap.position[0, 0] = np.nextafter(np.float32(10.0), np.float32(0))
    snap.position[1, 1] = np.float32(10.0)
    write_snapshot(tmp_path / "s.h5", snap)
    back = read_snapshot(tmp_path / "s.h5")
    assert back.position.max() < 10.0 and back.position[1, 1] == 0


def _corrupt(tmp_path, edit):
    write_snapshot(tmp_path / "s.h5", _snapshot())
    with h5py.File(tmp_path / "s.h5", "a") as f:
        edit(f)
    return tmp_path / "s.h5"


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda f: f.attrs.__delitem__("box_size"), "box_size"),
        (lambda f: f.__delitem__("particles/velocity"), "particles/velocity"),
        (lambda f: f["particles/position"].__setitem__((0, 0), np.nan), "NaN"),
        (lambda f: f["particles/position"].__setitem__((0, 0), 11.0), "outside the box"),
    ],
)
def test_malformed_snapshots_are_named(tmp_path, edit, message):
    path = _corrupt(tmp_path, edit)
    with pytest.raises(BullseyeError, match=message):
        read_snapshot(path)


def test_missing_file_and_non_hdf5(tmp_path):
    with pytest.raises(BullseyeError, match="no such file"):
        read_snapshot(tmp_path / "nope.h5")
    (tmp_path / "bad.h5").write_text("not hdf5")
    with pytest.raises(BullseyeError, match="not an HDF5"):
        read_snapshot(tmp_path / "bad.h5")


def test_failed_write_leaves_nothing(tmp_path):
    snap = _snapshot()
    snap.attrs["bad"] = object()  # h5py cannot store this
    with pytest.raises(TypeError):
        write_snapshot(tmp_path / "s.h5", snap)
    assert list(tmp_path.iterdir()) == []


def _datasets(f):
    names = []
    f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
    return sorted(names)


def test_every_dataset_carries_its_units(tmp_path):
    """docs/snapshot-format.md: each dataset has a ``units`` attribute, the ids included."""
    write_snapshot(tmp_path / "s.h5", _snapshot())
    with h5py.File(tmp_path / "s.h5") as f:
        names = _datasets(f)
        assert names == [
            "ic/delta_linear",
            "particles/id",
            "particles/position",
            "particles/velocity",
        ]
        units = {name: f[name].attrs.get("units") for name in names}
    assert all(isinstance(u, str) and u for u in units.values()), units
    assert units["particles/id"] == "dimensionless particle id"


def test_files_without_units_attributes_still_read(tmp_path):
    """Files written before the ids had units (or by hand, with none) read the same."""
    snap = _snapshot()
    path = _corrupt(tmp_path, lambda f: [f[n].attrs.pop("units", None) for n in _datasets(f)])
    back = read_snapshot(path)
    for name in ("position", "velocity", "id", "delta_linear"):
        assert np.array_equal(getattr(back, name), getattr(snap, name))


def test_zeroed_particle_data_is_one_line_naming_file_and_dataset(tmp_path):
    # Issue 23: a snapshot with 400 kB zeroed in the middle of its particle data read as
    # data. 40^3 particles hold 768 kB of positions; their fletcher32 checksums catch it.
    from _damage import zero_dataset_bytes

    path = tmp_path / "s.h5"
    write_snapshot(path, _snapshot(n=40, box=100.0))
    assert zero_dataset_bytes(path, "particles/position", 400_000) == 400_000
    with pytest.raises(BullseyeError) as corrupt:
        read_snapshot(path)
    message = str(corrupt.value)
    assert (
        message.startswith(f"{path}: dataset particles/position is corrupt") and "\n" not in message
    )


def test_snapshots_written_without_checksums_still_read(tmp_path):
    # Files of bullseye 0.8 and earlier: contiguous datasets, no filter.
    snap = _snapshot()
    path = tmp_path / "old.h5"
    write_snapshot(path, snap)
    with h5py.File(path, "r") as f, h5py.File(tmp_path / "plain.h5", "w") as g:
        g.attrs.update(f.attrs)
        for name in ("particles/position", "particles/velocity", "particles/id", "ic/delta_linear"):
            g.create_dataset(name, data=f[name][...])
        assert f["particles/position"].fletcher32 and not g["particles/position"].fletcher32
    back = read_snapshot(tmp_path / "plain.h5")
    for name in ("position", "velocity", "id", "delta_linear"):
        assert np.array_equal(getattr(back, name), getattr(snap, name))
