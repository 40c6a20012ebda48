import subprocess
import sys

import numpy as np

from _writers import gas_and_dark_matter_ic, write_gadget4_dark_matter
from bullseye import __version__, read_snapshot
from bullseye.cli import main


def test_version_and_help(capsys):
    out = subprocess.run(
        [sys.executable, "-m", "bullseye", "--version"], capture_output=True, text=True
    )
    assert out.returncode == 0 and __version__ in out.stdout
    assert main([]) == 0
    assert "COMMAND" in capsys.readouterr().out


def test_unknown_command_is_one_line_exit_2():
    out = subprocess.run(
        [sys.executable, "-m", "bullseye", "frobnicate"], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1


# --- bullseye import: Gadget ICs as IC generators write them ---------------------


def test_import_gas_and_dark_matter_ics_end_to_end(tmp_path, capsys):
    """Gadget-4 outputs with Gadget-2 gas + DM ICs (NumFiles, BoxSize, cosmology and Time
    all 0; DM ids from N_gas + 1): the options supply the header, ic/delta_linear comes back."""
    n, box_kpc = 8, 64000.0
    delta = gas_and_dark_matter_ic(tmp_path / "ics", n, box_kpc / 1000, a_ic=0.02, time=0.0)
    write_gadget4_dark_matter(tmp_path / "snap_005.hdf5", n, box_kpc, first_id=n**3 + 1)
    base = [
        "import",
        str(tmp_path / "snap_005.hdf5"),
        "--initial-conditions",
        str(tmp_path / "ics"),
        "-o",
        str(tmp_path / "out.h5"),
    ]
    assert main(base) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for word in ("ics", "BoxSize", "--box-size", "--omega-m", "--omega-lambda", "--h"):
        assert word in err, err
    assert not (tmp_path / "out.h5").exists()
    header = ["--box-size", "64000", "--omega-m", "0.3", "--omega-lambda", "0.7", "--h", "0.7"]
    assert main([*base, *header]) == 2
    assert "--ic-redshift" in capsys.readouterr().err
    assert main([*base, *header, "--ic-redshift", "49"]) == 0
    assert capsys.readouterr().err == ""  # the values agree with the snapshot's header: no note
    snap = read_snapshot(tmp_path / "out.h5")
    assert snap.box_size == 64.0 and snap.scale_factor == 1.0
    assert (snap.omega_m, snap.omega_lambda, snap.h) == (0.3, 0.7, 0.7)
    assert snap.attrs["lagrangian_id_offset"] == n**3 + 1
    # float32 positions: 1e-4 of the field, as in tests/snapshots/test_importers.py
    assert np.abs(snap.delta_linear - delta).max() / delta.std() < 1e-3
    explicit = [*base[:-1], str(tmp_path / "explicit.h5"), *header, "--ic-redshift", "49"]
    assert main([*explicit, "--id-offset", str(n**3 + 1)]) == 0
    again = read_snapshot(tmp_path / "explicit.h5")
    np.testing.assert_array_equal(again.delta_linear, snap.delta_linear)


def test_import_note_when_an_option_replaces_a_header_value(tmp_path, capsys):
    write_gadget4_dark_matter(tmp_path / "snap.hdf5", 3, 64000.0, first_id=1)
    out = tmp_path / "o.h5"
    assert main(["import", str(tmp_path / "snap.hdf5"), "-o", str(out), "--omega-m", "0.31"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "note" in err[0] and "Omega0" in err[0] and "0.31" in err[0], err
    assert read_snapshot(out).omega_m == 0.31


def test_no_help_text_prints_a_doubled_percent_sign():
    """argparse %-formats help strings but not descriptions: "68%%" there printed as is."""
    import argparse

    from bullseye.cli import build_parser

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subparsers.choices.items():
        text = sub.format_help()
        assert "%%" not in text, name
    assert "68% and 95%" in subparsers.choices["estimate"].format_help()


def test_the_last_line_of_a_run_names_its_report(tmp_path, monkeypatch, capsys):
    """docs/cli.md: "The last line says where report.html is", estimate made or not."""
    from bullseye.cli import run as run_command
    from bullseye.inference import report

    for refused in (None, "low: the calibration does not apply: box side"):
        monkeypatch.setattr(report, "estimate_into_report", lambda *a, r=refused, **k: r)
        run_command._estimate(tmp_path, None, quiet=False)
        last = capsys.readouterr().err.strip().splitlines()[-1]
        assert last.endswith(str(tmp_path / "report.html")), last
        assert ("not made" in last) == (refused is not None)


def test_parser_and_every_help_load_no_heavy_module():
    """``bullseye --help`` and ``bullseye CMD --help`` (issue 24: under 0.5 s) build the whole
    parser and print help without numba, scipy, matplotlib, h5py, astropy or dask: the
    command modules import science code inside their handlers only. A test of behaviour
    (what is imported), not of time, so that a loaded machine cannot fail it."""
    probe = """
import contextlib, io, sys
from bullseye.cli import COMMANDS, build_parser
parser = build_parser()
names = [c.rstrip("_").replace("_", "-") for c in COMMANDS]  # modules to commands
for argv in [["--help"], *([name, "--help"] for name in names)]:
    with contextlib.redirect_stdout(io.StringIO()) as text, contextlib.suppress(SystemExit):
        parser.parse_args(argv)
    assert "usage: bullseye" in text.getvalue(), argv
heavy = ("numba", "scipy", "matplotlib", "h5py", "astropy", "dask", "distributed", "jax")
print(" ".join(m for m in heavy if m in sys.modules))
"""
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == []
