"""``bullseye mock`` and ``bullseye survey`` end to end: files written, bad input gives one
line and exit status 2 with nothing written."""

import csv
import json

import numpy as np
import pytest

from bullseye.cli import main
from bullseye.sim.snapshot import Snapshot
from bullseye.snapshots.format import write_snapshot


@pytest.fixture(scope="module")
def snapshot_file(tmp_path_factory):
    rng = np.random.default_rng(0)
    n, box = 100000, 150.0
    snap = Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=0.3,
        omega_lambda=0.7,
        h=0.7,
        position=(rng.random((n, 3)) * box).astype(np.float32),
        velocity=rng.normal(0, 300, (n, 3)).astype(np.float32),
        id=np.arange(n, dtype=np.uint64),
    )
    path = tmp_path_factory.mktemp("snap") / "snap.h5"
    write_snapshot(path, snap)
    return path


def _one_line_error(capsys, argv, where):
    before = sorted(p.name for p in where.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err
    assert sorted(p.name for p in where.iterdir()) == before
    return err


def test_mock_then_survey(tmp_path, snapshot_file, capsys):
    cat = tmp_path / "cat.fits"
    real = tmp_path / "real.fits"
    common = [
        str(snapshot_file),
        "--max-distance",
        "100",
        "--ra-range",
        "150",
        "225",
        "--dec-range",
        "-5",
        "5",
        "--density",
        "0.025",
    ]
    assert main(["mock", *common, "--out", str(cat), "--randoms", str(tmp_path / "r.fits")]) == 0
    assert main(["mock", *common, "--out", str(real), "--space", "real"]) == 0
    assert "box replica" in capsys.readouterr().out
    out = tmp_path / "stats"
    argv = [
        "survey",
        str(cat),
        "--null",
        str(real),
        "--omega-m",
        "0.3",
        "--ra-range",
        "150",
        "225",
        "--dec-range",
        "-5",
        "5",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    # the last line names the report (issue 24)
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"report: {out / 'report.html'}"
    with open(out / "slab_statistics.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) > 0 and "void_double_ratio" in rows[0]
    assert {float(r["filling_factor"]) for r in rows} == {0.05, 0.1, 0.15, 0.2, 0.3}
    written = sorted(p.name for p in out.iterdir())
    assert written == [
        "null_slab_statistics.csv",
        "ratio_curves.pdf",
        "ratio_curves.png",
        "report.html",
        "slab_statistics.csv",
        "survey_ensemble.csv",
        "wedge.pdf",
        "wedge.png",
    ]
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 2 and "Provenance" in page
    assert "bullseye mock" in page  # the mock's own record of its command, shown
    assert "Percolation" in page  # the wedge's spanning, radially and transversely
    with open(out / "survey_ensemble.csv") as f:
        ensemble = list(csv.DictReader(f))
    # one catalogue: errors from the sky-region jackknife, the double ratio against the null
    assert {r["error_method"] for r in ensemble} <= {"jackknife_sky_regions", "none"}
    assert len(ensemble) == 2 * 5 and "double_ratio_median" in ensemble[0]
    from astropy.table import Table

    provenance = json.loads(Table.read(cat).meta["PROVENANCE"])
    assert provenance["command"] == "bullseye mock" and provenance["options"]["density"] == 0.025
    # with the randoms instead of the catalogue's own n(z)
    argv = [
        "survey",
        str(cat),
        "--randoms",
        str(tmp_path / "r.fits"),
        "--out",
        str(tmp_path / "stats_r"),
        "--no-report",
        "--ra-range",
        "150",
        "225",
        "--dec-range",
        "-5",
        "5",
    ]
    assert main(argv) == 0
    assert sorted(p.name for p in (tmp_path / "stats_r").iterdir()) == [
        "slab_statistics.csv",
        "survey_ensemble.csv",
    ]
    # the summary counts the galaxies inside the footprint and distance range only; with a
    # near edge the slabs hold only the galaxies beyond it
    capsys.readouterr()
    near = ["survey", str(cat), "--no-report", "--min-distance", "40"]
    near += ["--ra-range", "150", "225", "--dec-range", "-5", "5"]
    assert main([*near, "--out", str(tmp_path / "stats_near")]) == 0
    table = Table.read(cat)
    used = (table["DIST_MPCH"] >= 40) & (table["RA"] >= 150) & (table["RA"] <= 225)
    used &= np.abs(table["DEC"]) <= 5
    assert f"{int(used.sum())} galaxies in the footprint" in capsys.readouterr().out
    with open(tmp_path / "stats_r" / "slab_statistics.csv") as f:
        whole = {r["slab"]: int(r["n_galaxies"]) for r in csv.DictReader(f)}
    with open(tmp_path / "stats_near" / "slab_statistics.csv") as f:
        beyond = {r["slab"]: int(r["n_galaxies"]) for r in csv.DictReader(f)}
    assert beyond.keys() == whole.keys() and all(beyond[k] < whole[k] for k in whole)
    # a slab that does not exist: one line, nothing written
    argv = ["survey", str(cat), "--ra-range", "150", "225", "--dec-range", "-5", "5"]
    err = _one_line_error(
        capsys, [*argv, "--wedge-slab", "99", "--out", str(tmp_path / "o")], tmp_path
    )
    assert "--wedge-slab 99 is not a slab" in err


def test_mock_rings(tmp_path, snapshot_file, capsys):
    # Uniform particles with random velocities: no rings to find, but every file written.
    rings = tmp_path / "rings"
    argv = ["mock", str(snapshot_file), "--density", "0.02", "--rings", str(rings)]
    assert main([*argv, "--ring-observers", "2"]) == 0
    assert "radial / tangential crossings" in capsys.readouterr().out
    written = sorted(p.name for p in rings.iterdir())
    assert written == ["rings.csv", "rings.json", "rings.pdf", "rings.png"]
    assert json.loads((rings / "rings.json").read_text())["thickness"] == 16.0
    with open(rings / "rings.csv") as f:
        table = list(csv.DictReader(f))
    assert {float(r["filling_factor"]) for r in table} == {0.3, 0.5}
    assert {int(r["n_wedges"]) for r in table} == {6}  # 2 observers x 3 planes
    # magnitude-limited: the selection's r^2 n(r) per bin and the two peaks recorded
    limited = tmp_path / "limited"
    argv = ["mock", str(snapshot_file), "--density", "0.02", "--rings", str(limited)]
    assert main([*argv, "--mag-limit", "14"]) == 0
    assert "the selection r^2 n(r) at" in capsys.readouterr().out
    peaks = json.loads((limited / "rings.json").read_text())["peaks"]
    assert [p["filling_factor"] for p in peaks] == [0.3, 0.5]
    with open(limited / "rings.csv") as f:
        r2n = [float(r["r2_n_per_mpch_sr"]) for r in csv.DictReader(f)]
    assert all(v > 0 for v in r2n) and 0 < peaks[0]["selection_peak_mpch"] < 75
    bad = [
        (["--rings", str(tmp_path / "r2"), "--ra-range", "0", "90"], "needs the whole sky"),
        (["--rings", str(tmp_path / "r2"), "--ring-thickness", "-1"], "--ring-thickness must"),
        (["--rings", str(tmp_path / "r2"), "--ring-smoothing", "0"], "--ring-smoothing must"),
        (["--out", str(tmp_path / "m.fits"), "--ring-smoothing", "3"], "need --rings DIR"),
        (["--rings", str(tmp_path / "r2"), "--ring-observers", "0"], "--ring-observers must"),
        ([], "give --out"),
    ]
    for options, message in bad:
        argv = ["mock", str(snapshot_file), "--density", "0.02", *options]
        assert message in _one_line_error(capsys, argv, tmp_path)


def test_bad_inputs_are_one_line_exit_2(tmp_path, snapshot_file, capsys):
    table = tmp_path / "bad.csv"
    table.write_text("RA,DEC,Z\n10,95,0.1\n20,5,0.2\n")
    err = _one_line_error(capsys, ["survey", str(table), "--out", str(tmp_path / "o")], tmp_path)
    assert "Dec outside" in err
    table.write_text("RA,DEC,Z\n10,5,-0.1\n20,5,0.2\n")
    assert "negative redshift" in _one_line_error(
        capsys, ["survey", str(table), "--out", str(tmp_path / "o")], tmp_path
    )
    assert "no redshift column" in _one_line_error(
        capsys, ["survey", str(table), "--z-col", "ZHEL", "--out", str(tmp_path / "o")], tmp_path
    )
    table.write_text("RA,DEC,Z\n10,-10,0.01\n20,10,0.02\n12,0,0.015\n")
    assert "too few galaxies" in _one_line_error(
        capsys, ["survey", str(table), "--out", str(tmp_path / "o")], tmp_path
    )
    assert "empty footprint" in _one_line_error(
        capsys,
        [
            "survey",
            str(table),
            "--ra-range",
            "100",
            "110",
            "--dec-range",
            "0",
            "10",
            "--out",
            str(tmp_path / "o"),
        ],
        tmp_path,
    )
    for bad, message in (("-1", "must be >= 0"), ("150", "must be less than --max-distance")):
        argv = ["survey", str(table), "--min-distance", bad, "--max-distance", "150"]
        assert message in _one_line_error(capsys, [*argv, "--out", str(tmp_path / "o")], tmp_path)
    assert "empty footprint" in _one_line_error(
        capsys,
        ["mock", str(snapshot_file), "--dec-range", "5", "5", "--out", str(tmp_path / "m.fits")],
        tmp_path,
    )
    assert "unknown catalogue format" in _one_line_error(
        capsys, ["mock", str(snapshot_file), "--out", str(tmp_path / "m.txt")], tmp_path
    )


def test_mock_magnitude_limited(tmp_path, snapshot_file, capsys):
    from astropy.table import Table

    cat = tmp_path / "cat.ecsv"
    argv = ["mock", str(snapshot_file), "--max-distance", "60", "--density", "0.02"]
    assert main([*argv, "--mag-limit", "14", "--out", str(cat)]) == 0
    assert "magnitude-limited at 14" in capsys.readouterr().out
    stored = json.loads(Table.read(cat).meta["PROVENANCE"])["schechter"]
    # the 2dFGRS defaults of Norberg et al. (2002) with the given limit
    assert (stored["m_star"], stored["alpha"], stored["mag_limit"]) == (-19.66, -1.21, 14.0)
    bad = [*argv, "--schechter", "-20", "-1", "--abs-mag-range", "-16", "-22"]
    err = _one_line_error(capsys, [*bad, "--out", str(tmp_path / "m.fits")], tmp_path)
    assert "bright < faint" in err
