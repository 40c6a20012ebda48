"""``bullseye simulate``: a small run end to end, presets and one-line errors."""

import numpy as np
import pytest

from bullseye import read_snapshot
from bullseye.cli import main
from bullseye.cli.simulate import PRESETS


def test_small_run_writes_snapshot_and_summary(tmp_path, capsys):
    out = tmp_path / "s.h5"
    args = [
        "simulate", str(out), "--n-side", "8", "--box-size", "40", "--steps", "2",
        "--omega-m", "0.34", "--seed", "3", "--gamma", "0.2", "--threads", "1",
    ]  # fmt: skip
    assert main(args) == 0
    snap = read_snapshot(out)
    assert snap.n_particles == 512 and snap.box_size == 40.0 and snap.omega_m == 0.34
    assert snap.attrs["seed"] == 3 and snap.attrs["steps"] == 2 and snap.attrs["gamma"] == 0.2
    assert np.all(np.isfinite(snap.velocity))
    summary = capsys.readouterr().out
    # gamma in h/Mpc and Gamma*h in 1/Mpc (0.2 * 2/3), both with their units.
    assert "gamma = 0.2 h/Mpc" in summary and "Gamma*h = 0.1333 1/Mpc" in summary


def test_presets_are_the_paper_models():
    for preset in PRESETS.values():
        assert preset["n_side"] == 256 and preset["box_size"] == pytest.approx(341.333, abs=1e-3)
    assert PRESETS["paper-low"]["omega_m"] == 0.34 and PRESETS["paper-high"]["omega_m"] == 1.0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--n-side", "0"], "--n-side must be a positive integer"),
        (["--n-side", "2.5"], "invalid int value"),
        (["--box-size", "-3"], "--box-size must be positive"),
        (["--omega-m", "0"], "--omega-m must be in"),
        (["--omega-lambda", "5"], "--omega-lambda must be in"),
        (["--steps", "0"], "--steps must be a positive integer"),
        (["--a-start", "2"], "a_start must lie in (0, 1)"),
        (["--power-spectrum", "/no/such/table.txt"], "no such file"),
    ],
)
def test_bad_values_give_one_line_and_no_file(tmp_path, capsys, extra, message):
    out = tmp_path / "bad.h5"
    with pytest.raises(SystemExit) if "invalid" in message else _no_raise():
        assert main(["simulate", str(out), "--n-side", "4", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and not list(tmp_path.iterdir())


def test_unwritable_output(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "missing" / "x.h5"), "--n-side", "4"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["simulate", str(tmp_path), "--n-side", "4"]) == 2
    assert "is a directory" in capsys.readouterr().err


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False
