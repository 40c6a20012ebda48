"""``bullseye survey-calibrate`` then ``bullseye survey --calibration`` on a tiny design
(cli/survey_calibrate.py, cli/survey.py): the calibration file, the estimate table with its
units, a rerun that makes no mock, another catalogue refused in one line (exit 2)."""

import csv

import pytest

from _survey_design import FAR, NEAR, SMOOTHING, data_catalogue, write_design
from bullseye.cli import main
from bullseye.inference.survey_calibration import read_survey_calibration
from bullseye.survey.footprint import Footprint

SAMPLE = ["--footprint", "bounds", "--min-distance", str(NEAR), "--max-distance", str(FAR)]


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    where = tmp_path_factory.mktemp("survey_cli")
    design = write_design(where / "design")
    data = data_catalogue(where / "data.fits", design, Footprint.from_bounds(0, 360, 0, 90))
    argv = ["survey-calibrate", str(data), "--design", str(design), "--out", str(where / "cal.h5")]
    argv += [*SAMPLE, "--smoothing", str(SMOOTHING), "--n-mocks", "12", "--no-multipoles"]
    assert main(argv) == 0
    return where, data, argv


def test_calibrate_then_estimate(calibrated, capsys):
    where, data, argv = calibrated
    survey = read_survey_calibration(where / "cal.h5")
    assert set(survey.calibrations) == {"bullseye"} and survey.rows["made"] >= 6
    assert survey.geometry["smoothing_mpch"] == SMOOTHING
    capsys.readouterr()
    # a rerun finds every mock made: the study is keyed by the geometry
    assert main(argv) == 0
    (line,) = capsys.readouterr().out.strip().splitlines()  # no line of a mock made
    assert line.startswith(f"{where / 'cal.h5'}: bullseye on")
    run = where / "run"
    call = ["survey", str(data), "--calibration", str(where / "cal.h5"), "--out", str(run)]
    assert main([*call, "--footprint", "bounds", "--no-report", "--smoothing", "1"]) == 0
    out = capsys.readouterr().out
    assert "f sigma8(z_eff)" in out and "bullseye:" in out
    lines = (run / "fsigma8.csv").read_text().splitlines()
    assert lines[0].startswith("# bullseye") and "(h/Mpc)^3" in lines[0]
    (row,) = list(csv.DictReader(lines[1:]))
    assert row["statistics"] == "bullseye"
    lo, median, hi = (float(row[f"f_sigma8_{k}"]) for k in ("lo68", "median", "hi68"))
    assert lo < median < hi and float(row["f_sigma8_lo95"]) <= lo
    assert float(row["z_eff"]) == pytest.approx(survey.z_eff)


def test_another_footprint_is_refused_in_one_line(calibrated, tmp_path, capsys):
    where, data, _ = calibrated
    call = [
        "survey",
        str(data),
        "--calibration",
        str(where / "cal.h5"),
        "--out",
        str(tmp_path / "r"),
    ]
    # the same galaxies with a HEALPix-less footprint of other bounds: another sky
    status = main([*call, "--footprint", "coverage", "--no-report", "--smoothing", "1"])
    err = capsys.readouterr().err
    assert status == 2 and "footprint" in err and "is not the calibration's" in err
    assert len(err.strip().splitlines()) == 1


def test_contradictory_columns_are_one_line(calibrated, capsys):
    where, data, argv = calibrated
    assert main([*argv, "--z-col", "Z", "--cz-col", "CZ"]) == 2
    assert "not both" in capsys.readouterr().err


def test_the_report_opens_with_the_estimate_and_loses_it_without_a_calibration(
    calibrated, tmp_path, capsys
):
    where, data, _ = calibrated
    run = tmp_path / "run"
    call = ["survey", str(data), "--out", str(run), "--footprint", "bounds", "--smoothing", "1"]
    assert main([*call, "--calibration", str(where / "cal.h5")]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"report: {run / 'report.html'}"
    (row,) = list(csv.DictReader((run / "fsigma8.csv").read_text().splitlines()[1:]))
    page = (run / "report.html").read_text()
    section = page.index("<h2>f sigma8 of this catalogue</h2>")
    assert section < page.index("<h2>Figures</h2>")
    assert f"{float(row['f_sigma8_median']):.3f} [{float(row['f_sigma8_lo68']):.3f}," in page
    assert str(where / "cal.h5") in page
    # the same statistics without the calibration: the report (not remade) loses the section
    assert main(call) == 0
    assert "f sigma8 of this catalogue" not in (run / "report.html").read_text()
    assert not (run / "fsigma8.csv").exists()
