import dataclasses
import hashlib

import h5py
import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.inference import grid
from bullseye.inference.calibration import (
    Calibration,
    Node,
    file_hash,
    nodes_from_summaries,
    provenance_of,
    read_calibration,
    write_calibration,
)
from bullseye.inference.setup import Setup
from bullseye.inference.summaries import SUMMARY_NAMES, summary_units


def _node(name, rng, nu=None, m=4):
    values = rng.normal(size=(m, 10))
    values[1, 3] = np.nan  # a missing component
    return Node(
        model=name,
        omega_m=0.3,
        omega_lambda=0.7,
        sigma8=0.93,
        nu=nu,
        background="flat",
        values=values,
        b=1.0 + rng.random(m),
        realizations=np.arange(m, dtype=np.int64),
        seeds=rng.integers(0, 2**32, m, dtype=np.int64),
        tracer_density=rng.random(m),
    )


@pytest.fixture
def calibration():
    rng = np.random.default_rng(0)
    spec = grid.load_spec()
    names = SUMMARY_NAMES()
    return Calibration(
        provenance=provenance_of(spec, grid.calibration_config(spec)),
        setup=Setup(tracer_density=(0.03, 0.42)),
        names=names,
        units=summary_units(names),
        nodes=(
            _node("om0p30_s0p93", rng),
            _node("om0p30_s0p93_nu1p00", rng, nu=1.0),
            dataclasses.replace(_node("an0p30_s0p93", rng), role="anchor"),
        ),
        emulator={
            "kind": "gaussian process",
            "length_scales": rng.random(3),
            "fit": {"weights": rng.normal(size=(5, 10)), "labels": ["omega_m", "sigma8", "b"]},
        },
        precision={"rows": [{"volume": "paper", "sigma_f": 0.03, "b_known": False}], "answer": []},
    )


def test_round_trip_is_bit_exact(calibration, tmp_path):
    path = tmp_path / "cal.h5"
    write_calibration(path, calibration)
    back = read_calibration(path)
    assert back.provenance == calibration.provenance
    assert back.setup == calibration.setup
    assert back.names == calibration.names and back.units == calibration.units
    for a, b in zip(calibration.nodes, back.nodes, strict=True):
        assert (a.model, a.omega_m, a.omega_lambda, a.sigma8, a.nu, a.background, a.role) == (
            b.model, b.omega_m, b.omega_lambda, b.sigma8, b.nu, b.background, b.role
        )  # fmt: skip
        for key in ("values", "b", "realizations", "seeds", "tracer_density"):
            x, y = getattr(a, key), getattr(b, key)
            assert x.dtype == y.dtype
            assert x.tobytes() == y.tobytes()  # NaN included, bit for bit
    assert back.emulator["kind"] == "gaussian process"
    assert back.emulator["fit"]["labels"] == ["omega_m", "sigma8", "b"]
    assert (
        back.emulator["fit"]["weights"].tobytes()
        == calibration.emulator["fit"]["weights"].tobytes()
    )
    assert back.node("om0p30_s0p93_nu1p00").nu == 1.0 and back.nodes[0].nu is None
    assert back.precision == calibration.precision
    # written again from what was read: the same content
    write_calibration(tmp_path / "again.h5", back)
    assert read_calibration(tmp_path / "again.h5").provenance == back.provenance


def test_provenance_declares_the_held_out_seeds_apart(calibration, tmp_path):
    path = tmp_path / "cal.h5"
    write_calibration(path, calibration)
    provenance = read_calibration(path).provenance
    held_out = provenance["held_out"]
    assert held_out["seed_group"] != held_out["grid_seed_group"]
    assert held_out["omega_m"] == [0.35, 0.45, 0.7]
    assert "[held_out]" in provenance["config_toml"]
    spec = grid.load_spec()
    assert provenance["config_hash"] == grid.calibration_config(spec).hash()
    with h5py.File(path, "r") as f:  # the units travel with the numbers
        assert f["setup"].attrs["box_size_units"] == "Mpc/h"
        assert "per (Mpc/h)^3" in f["nodes/om0p30_s0p93/tracer_density"].attrs["units"]


def test_file_hash_is_the_sha256_of_the_bytes(calibration, tmp_path):
    path = tmp_path / "cal.h5"
    write_calibration(path, calibration)
    assert file_hash(path) == hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_file_that_is_not_a_calibration_is_one_line(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["box_size"] = 1.0
    for path, words in (
        (text, "not HDF5"),
        (other, "not a calibration file"),
        (tmp_path / "missing.h5", "no such file"),
    ):
        with pytest.raises(BullseyeError) as error:
            read_calibration(path)
        message = str(error.value)
        assert message.startswith(str(path)) and words in message and "\n" not in message


def test_a_failed_write_leaves_nothing(calibration, tmp_path):
    bad = Calibration(
        calibration.provenance,
        calibration.setup,
        calibration.names[:-1],  # one name short of the nodes' columns
        calibration.units[:-1],
        calibration.nodes,
    )
    with pytest.raises(BullseyeError, match="values must be"):
        write_calibration(tmp_path / "cal.h5", bad)
    assert list(tmp_path.iterdir()) == []


def test_nodes_from_a_study(tiny_study):
    from bullseye.inference.summaries import study_summaries

    run_dir, config = tiny_study
    summaries = study_summaries(run_dir, config, kaiser=False)
    nodes = nodes_from_summaries(config, summaries, "open")
    assert [n.model for n in nodes] == ["high", "high_biased", "low"]
    assert nodes[1].nu == 1.0 and nodes[0].nu is None
    np.testing.assert_array_equal(nodes[1].seeds, summaries["high"].seeds)


def test_a_damaged_calibration_is_one_line_naming_the_dataset(calibration, tmp_path):
    # Issue 23: calibration datasets carry fletcher32 checksums.
    from _damage import zero_dataset_bytes

    path = tmp_path / "cal.h5"
    write_calibration(path, calibration)
    name = calibration.nodes[0].model
    with h5py.File(path) as f:
        assert all(f[f"nodes/{node.model}/values"].fletcher32 for node in calibration.nodes)
    zero_dataset_bytes(path, f"nodes/{name}/values", 8)
    with pytest.raises(BullseyeError, match=rf"dataset nodes/{name}/values is corrupt"):
        read_calibration(path)


def test_the_shipped_calibration_carries_checksums_on_every_array():
    # Rewritten in 0.9 with fletcher32 (docs/estimate.md: its arrays compared identical to
    # the frozen file's, sha256 2ceb5fc0... before, 93ce85cd... after).
    from bullseye.inference.calibration import default_calibration_path

    path = default_calibration_path()
    assert file_hash(path).startswith("93ce85cd8abf16e2")
    arrays = []

    def collect(name, item):
        if isinstance(item, h5py.Dataset) and item.shape:  # a scalar cannot be chunked
            arrays.append(item.fletcher32)

    with h5py.File(path) as f:
        f.visititems(collect)
    assert len(arrays) > 500 and all(arrays)
    assert len(read_calibration(path).nodes) == 112
