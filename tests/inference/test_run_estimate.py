"""The estimate of ``bullseye run`` as a keyed task (inference/run_estimate.py): made once,
kept while its inputs and the report it went into are unchanged, redone otherwise."""

import shutil

import h5py

from bullseye.inference import run_estimate
from bullseye.inference.calibration import default_calibration_path
from bullseye.study.collect import COLLECT_RECORD
from bullseye.study.report import ESTIMATE_BEGIN, ESTIMATE_END


def _section(report):
    text = report.read_text()
    return text[text.index(ESTIMATE_BEGIN) : text.index(ESTIMATE_END)]


def test_estimate_is_kept_until_its_report_or_calibration_changes(tiny_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(tiny_run[0], out)
    calibration = tmp_path / "calibration.h5"
    shutil.copyfile(default_calibration_path(), calibration)
    report = out / "report.html"
    empty = report.read_bytes()
    # The shipped calibration's boxes are not the tiny preset's: the section says why, and
    # that refusal is the task's result like an estimate.
    refused, made = run_estimate.estimate_run(out, calibration)
    assert made and refused and refused in _section(report)
    filled = report.read_bytes()
    assert filled != empty
    record = (out / run_estimate.ESTIMATE_RECORD).read_text()
    assert run_estimate.estimate_run(out, calibration) == (refused, False)
    assert report.read_bytes() == filled
    assert (out / run_estimate.ESTIMATE_RECORD).read_text() == record
    # The study rewrote its report (an empty section): the estimate goes back in.
    report.write_bytes(empty)
    assert run_estimate.estimate_run(out, calibration) == (refused, True)
    assert report.read_bytes() == filled
    # Another calibration file (one attribute more) has another key.
    key = run_estimate.estimate_key(out, calibration)
    with h5py.File(calibration, "a") as f:
        f.attrs["touched"] = 1
    assert run_estimate.estimate_key(out, calibration) != key
    assert run_estimate.estimate_run(out, calibration)[1]
    # Without a record of the collected outputs there is nothing to key it by: always made.
    (out / COLLECT_RECORD).unlink()
    assert run_estimate.estimate_key(out, calibration) is None
    assert run_estimate.estimate_run(out, calibration)[1]
    assert run_estimate.estimate_run(out, calibration)[1]


def test_the_sampling_started_beside_the_figures_is_what_the_report_gets(tiny_run, tmp_path):
    # run_estimate.start_estimate samples in a thread while the study draws its figures
    # (issue 24: the first run); the report then holds what the inline estimate writes
    # (here the tiny boxes' refusal, which the shipped calibration cannot take)
    calibration = tmp_path / "calibration.h5"
    shutil.copyfile(default_calibration_path(), calibration)
    reports = []
    for name, beside in (("inline", False), ("beside", True)):
        out = tmp_path / name
        shutil.copytree(tiny_run[0], out)
        ahead = run_estimate.start_estimate(out, calibration) if beside else None
        refused, made = run_estimate.estimate_run(out, calibration, ahead=ahead)
        assert made and refused
        reports.append(_section(out / "report.html"))
        if beside:  # up to date now: a rerun starts no process
            assert run_estimate.start_estimate(out, calibration) is None
            assert run_estimate.estimate_run(out, calibration) == (refused, False)
    assert reports[0] == reports[1]


def test_what_the_process_cannot_give_back_is_made_by_the_caller(tiny_run, tmp_path):
    # a refusal comes back as the section and its line; a process that is killed gives
    # None (the caller then makes the section itself); neither leaves its file behind
    section, refused = run_estimate.start_estimate(tmp_path).result()
    assert refused.endswith("not a run directory (no config.toml)") and refused in section
    out = tmp_path / "run"
    shutil.copytree(tiny_run[0], out)
    ahead = run_estimate.start_estimate(out)
    ahead._process.kill()
    assert ahead.result() is None
    assert not list(out.glob(".*estimate-section*")) and not list(tmp_path.glob(".*.tmp"))
