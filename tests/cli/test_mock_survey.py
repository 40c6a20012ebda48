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
        "manifest.json",
        "null_slab_statistics.csv",
        "ratio_curves.pdf",
        "ratio_curves.png",
        "report.html",
        "report.html.done",
        "slab_statistics.csv",
        "slab_statistics.csv.done",
        "survey_ensemble.csv",
        "wedge.pdf",
        "wedge.png",
    ]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["null"] == "real" and manifest["omega_m"]["source"] == "given"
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
        "manifest.json",
        "slab_statistics.csv",
        "slab_statistics.csv.done",
        "survey_ensemble.csv",
    ]
    # the summary counts the galaxies inside the footprint and distance range only; with a
    # near edge the slabs hold only the galaxies beyond it
    capsys.readouterr()
    # (--depth-quantile 1: the farthest galaxy is the depth, as the count below assumes)
    near = ["survey", str(cat), "--no-report", "--min-distance", "40", "--depth-quantile", "1"]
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
    assert "(--wedge-slab) 99 is not a slab" in err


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
    # z <= 0 rows are dropped and counted (issue 27), and refused with --strict
    assert "redshift <= 0" in _one_line_error(
        capsys, ["survey", str(table), "--strict", "--out", str(tmp_path / "o")], tmp_path
    )
    assert "no redshift column" in _one_line_error(
        capsys, ["survey", str(table), "--z-col", "ZHEL", "--out", str(tmp_path / "o")], tmp_path
    )
    table.write_text("RA,DEC,Z\n10,-10,0.01\n20,10,0.02\n12,0,0.015\n")
    # three galaxies: no slab (in 20 deg or in 80 deg) holds enough of them
    assert "too few galaxies" in _one_line_error(
        capsys, ["survey", str(table), "--out", str(tmp_path / "o")], tmp_path
    )
    table.write_text("RA,DEC,Z\n10,-40,0.01\n20,40,0.02\n12,0,0.015\n")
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
    for bad, message in (("-1", "must be >= 0"), ("150", "less than max_distance (--max")):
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


def test_survey_input_a_real_catalogue_has(tmp_path, capsys):
    """Issue 27's bad input: each case a one-line error and exit 2 with nothing written, or
    a row dropped and named in the summary."""
    from astropy.table import Table

    from bullseye.survey.footprint import Footprint
    from bullseye.survey.sky import DistanceRedshift

    rng = np.random.default_rng(4)
    ra, dec = Footprint.from_bounds(150, 190, -4, 4).random_directions(3000, rng)
    z = DistanceRedshift(0.3).redshift(100 * np.cbrt(rng.random(3000)))
    lines = ["RA,DEC,Z,CZ"] + [
        f"{a},{d},{c},{c * 299792.458}" for a, d, c in zip(ra, dec, z, strict=True)
    ]
    good = tmp_path / "good.csv"
    good.write_text("\n".join(lines) + "\n")
    out = ["--out", str(tmp_path / "o")]

    def bad(text, options=()):
        path = tmp_path / "bad.csv"
        path.write_text(text)
        err = _one_line_error(capsys, ["survey", str(path), *options, *out], tmp_path)
        path.unlink()
        return err

    blank = "\n".join([*lines[:5], "160,0,,", *lines[5:]]) + "\n"
    assert "is not a number column (row 3 is 'abc')" in bad(
        "\n".join([*lines[:3], "160,0,abc,1", *lines[3:]]) + "\n"
    )
    assert "RA outside [0, 360] deg (e.g. 400)" in bad(
        "\n".join([*lines[:3], "400,0,0.01,3000", *lines[3:]]) + "\n"
    )
    assert "an empty or non-finite" in bad(blank, ["--strict"])
    assert "no redshift column 'ZCMB'" in bad(blank, ["--z-col", "ZCMB"])
    for options, message in (
        (["--z-col", "Z", "--cz-col", "CZ"], "not both"),
        (["--smoothing", "0"], "--smoothing, Gaussian sigma in Mpc/h) must be a positive"),
        (["--depth-quantile", "0"], "must be in (0, 1]"),
        (["--depth-fraction", "1"], "must be in (0, 1)"),
        (["--omega-m", "-1"], "Omega_m must be a positive"),
        (["--footprint", str(tmp_path / "none.fits")], "no such file"),
    ):
        assert message in _one_line_error(capsys, ["survey", str(good), *options, *out], tmp_path)
    truncated = tmp_path / "t.fits"
    Table.read(good, format="ascii.csv").write(truncated)
    truncated.write_bytes(truncated.read_bytes()[:20000])
    err = _one_line_error(capsys, ["survey", str(truncated), *out], tmp_path)
    assert "truncated" in err
    truncated.unlink()
    # a blank redshift was read as z = 0; now the row is dropped and named in the summary
    (tmp_path / "blank.csv").write_text(blank)
    assert main(["survey", str(tmp_path / "blank.csv"), "--no-report", *out]) == 0
    printed = capsys.readouterr().out
    assert "dropped 1 rows with an empty or non-finite" in printed
    assert "Omega_m = 0.3 from the default" in printed
    manifest = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert manifest["galaxies"]["dropped"] == {"non_finite": 1}
    # the same catalogue by cz: the same galaxies (z = cz / c), the same statistics
    argv = ["survey", str(good), "--cz-col", "CZ", "--no-report", "--out", str(tmp_path / "cz")]
    assert main(argv) == 0
    argv = ["survey", str(good), "--no-report", "--out", str(tmp_path / "z")]
    assert main(argv) == 0
    from bullseye.survey.pipeline import read_rows

    by_cz, by_z = (read_rows(tmp_path / d / "slab_statistics.csv") for d in ("cz", "z"))
    assert [r["n_galaxies"] for r in by_cz] == [r["n_galaxies"] for r in by_z]
    # cz / c rounds z in its last bits (1e-16), which moves paths by no more than 1e-12
    for column in ("void_ratio", "structure_ratio"):
        np.testing.assert_allclose(
            [r[column] for r in by_cz], [r[column] for r in by_z], rtol=1e-9, equal_nan=True
        )


def test_mock_and_survey_in_a_healpix_footprint_file(tmp_path, snapshot_file, capsys):
    healpy = pytest.importorskip("healpy")
    from astropy.table import Table

    from bullseye.survey.footprint import Footprint, read_healpix_footprint

    # a map of a 75 x 10 deg strip with a 15 deg hole: pixels whose centres are inside
    nside = 32
    ra, dec = healpy.pix2ang(nside, np.arange(12 * nside**2), lonlat=True)
    inside = Footprint.from_bounds(150, 225, -5, 5).contains(ra, dec)
    inside &= ~Footprint.from_bounds(180, 195, -90, 90).contains(ra, dec)
    path = tmp_path / "map.fits"
    healpy.write_map(str(path), inside.astype(np.float32), dtype=np.float32)
    footprint = read_healpix_footprint(path)
    cat, randoms = tmp_path / "cat.fits", tmp_path / "randoms.fits"
    argv = ["mock", str(snapshot_file), "--max-distance", "100", "--density", "0.025"]
    argv += ["--footprint", str(path), "--out", str(cat), "--randoms", str(randoms)]
    assert main(argv) == 0
    for table in (Table.read(cat), Table.read(randoms)):
        assert footprint.contains(table["RA"], table["DEC"]).all()
        assert not np.any((table["RA"] > 181) & (table["RA"] < 194))  # the hole
    provenance = json.loads(Table.read(cat).meta["PROVENANCE"])
    assert provenance["footprint"]["healpix_pixels"] == int(inside.sum())
    capsys.readouterr()
    out = tmp_path / "stats"
    argv = ["survey", str(cat), "--footprint", str(path), "--no-report", "--out", str(out)]
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["footprint"]["rule"].startswith("HEALPix map")
    assert manifest["galaxies"]["outside_footprint"] == 0
    assert manifest["inputs"]["footprint"]["sha256"]
    # Omega_m from the mock's own provenance (the snapshot's 0.3), and said so
    assert "Omega_m = 0.3 from the catalogue's provenance" in capsys.readouterr().out
    # a map with no pixel set is an empty footprint: one line, nothing written
    empty = tmp_path / "empty.fits"
    healpy.write_map(str(empty), np.zeros(12 * nside**2, np.float32), dtype=np.float32)
    argv = ["survey", str(cat), "--footprint", str(empty), "--out", str(tmp_path / "o")]
    assert "empty footprint" in _one_line_error(capsys, argv, tmp_path)
