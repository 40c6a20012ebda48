"""``bullseye tracers``: the file holds what the Python call returns (one code path), the
number density is hit exactly, and bad input is one line with exit status 2."""

import numpy as np
import pytest

from bullseye.cli import main
from bullseye.fields.bias import draw_tracers
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.pm import SimulationConfig, simulate
from bullseye.snapshots.format import write_snapshot
from bullseye.tracers import read_tracers


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory):
    config = SimulationConfig(n_side=16, box_size=32.0, seed=3, steps=4, a_start=0.1)
    snap = simulate(Cosmology(omega_m=1.0, omega_lambda=0.0), config)
    path = tmp_path_factory.mktemp("snap") / "snap.h5"
    write_snapshot(path, snap)
    return path, snap


def test_the_file_holds_the_python_calls_tracers_at_the_number_density(tmp_path, snapshot):
    path, snap = snapshot
    out = tmp_path / "t.h5"
    argv = [str(path), "--kind", "lagrangian", "--param", "nu=0.5", "--param", "kernel=grid"]
    assert (
        main(["tracers", *argv, "--number-density", "0.02", "--seed", "7", "--out", str(out)]) == 0
    )
    got = read_tracers(out)
    assert got.n_tracers == round(0.02 * 32.0**3)
    want = draw_tracers(snap, "lagrangian", 7, 0.02, nu=0.5, kernel="grid")
    np.testing.assert_array_equal(got.position, want.position)
    np.testing.assert_array_equal(got.velocity, want.velocity)
    assert got.provenance["kind"] == "lagrangian" and got.provenance["seed"] == 7


def test_a_target_bias_finds_nu_and_records_both(tmp_path, snapshot, capsys):
    path, _ = snapshot
    out = tmp_path / "b.h5"
    argv = ["tracers", str(path), "--kind", "lagrangian", "--target-bias", "1.5", "--out", str(out)]
    assert main(argv) == 0
    provenance = read_tracers(out).provenance
    assert provenance["target_bias"] == 1.5 and "nu " in capsys.readouterr().out
    assert provenance["nu"] != 1.0  # the default was replaced by the nu found


def _status(argv):
    """Exit status of the command, from main's return or the option parser's exit."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("extra, message", [
    (["--kind", "galaxies"], "unknown tracer kind 'galaxies'"),
    (["--kind", "particles", "--param", "nu=1"], "has no parameter 'nu'"),
    (["--kind", "particles", "--param", "nu"], "expected NAME=VALUE"),
    (["--kind", "particles", "--number-density", "10"], "only 4096"),
    (["--kind", "density", "--target-bias", "1.8"], "for lagrangian tracers"),
    (["--kind", "particles", "--halos", "h.h5"], "reads no halos"),
])  # fmt: skip
def test_bad_input_is_one_line_and_exit_status_2(tmp_path, snapshot, capsys, extra, message):
    path, _ = snapshot
    out = tmp_path / "x.h5"
    assert _status(["tracers", str(path), *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
