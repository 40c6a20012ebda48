"""calibrate -> estimate -> validate end to end on a tiny grid, through the CLI and Python.

The grid is the tiny preset's (48^3 particles in 64 Mpc/h, 8 PM steps): too small for
physics, big enough that every stage runs for real. What is checked here is what the
machinery promises: the calibration records its provenance and setup, the estimate of
a grid node's own boxes brackets that node, a mismatched setup is refused in one line
with nothing written, and the validation runs only against the declared held-out boxes
and records the calibration's hash.
"""

import csv
import html
import json

import numpy as np
import pytest

from _inference import TINY_GRID as CONFIG
from bullseye import BullseyeError
from bullseye.cli import main
from bullseye.inference.calibration import file_hash, model_of, read_calibration
from bullseye.inference.estimate import estimate
from bullseye.inference.report import estimate_html, headline_rows
from bullseye.inference.robustness import precision_answer, precision_rows

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def calibrated(tiny_grid):
    return tiny_grid


def test_the_calibration_records_its_provenance_and_nodes(calibrated):
    _, _, path = calibrated
    calibration = read_calibration(path)
    assert len(calibration.nodes) == 3 * 2 * 2
    assert "[held_out]" in calibration.provenance["config_toml"]
    assert calibration.provenance["held_out"]["omega_m"] == [0.45]
    assert calibration.setup.box_size == pytest.approx(64.0)
    lo, hi = calibration.setup.tracer_density
    assert lo < hi  # tagged subsets are sparser than all particles
    for node in calibration.nodes:
        assert node.values.shape == (3, len(calibration.names))
    model = model_of(calibration)
    assert model.ranges["omega_m"] == (0.3, 1.0)
    assert model.ranges["b"][0] == pytest.approx(1.0)
    assert calibration.precision is None  # made with precision=False (conftest.py)


def test_a_grid_node_estimated_from_its_own_boxes_is_bracketed(calibrated):
    root, _, path = calibrated
    result = estimate(root / "grid", calibration=path, models=["om1p00_s1p00"], figures=True)
    rows = {(r["statistics"], r["b_known"]): r for r in result.rows}
    joint = rows[("joint", False)]
    # the node sits at the top of the prior: the 95% interval must reach it
    assert joint["omega_m_hi95"] >= 0.9
    for r in result.rows:
        for q in ("f", "f_sigma8", "omega_m", "b"):
            assert r[f"{q}_lo95"] <= r[f"{q}_lo68"] <= r[f"{q}_median"] <= r[f"{q}_hi68"]
            assert r[f"{q}_hi68"] <= r[f"{q}_hi95"]
        # f follows Omega_m through the flat background: f ~ Omega_m^0.55
        assert r["f_median"] == pytest.approx(r["omega_m_median"] ** 0.55, abs=0.03)
    with open(result.output) as f:
        assert len(list(csv.DictReader(f))) == len(result.rows)
    assert any(str(p).endswith(".png") for p in result.figures)
    # the report's section carries the estimate and the calibration's precision and answer
    # (a small table: two statistic sets at two volumes)
    sets, volumes = [("joint", False), ("kaiser", False)], {"small": 64.0**3, "large": 1e9}
    rows = precision_rows(model_of(read_calibration(path)), 64.0, volumes=volumes, sets=sets)
    joint = [r for r in rows if r["statistics"] == "joint"]
    assert joint[1]["sigma_f"] < joint[0]["sigma_f"]  # the larger volume
    precision = {"rows": rows, "answer": precision_answer(rows)}
    section = estimate_html(result, root / "grid", path, precision)
    assert "What this calibration can deliver" in section
    assert html.escape(precision["answer"][1]) in section
    # the headline table (a row per model), every statistic set's, the precision table
    headline = headline_rows(result.rows)
    assert [r["statistics"] for r in headline] == ["joint"]
    assert section.count("<tr>") == 1 + len(headline) + 1 + len(result.rows) + 1 + len(rows)
    # the figures are embedded (a copied report keeps them), not linked
    assert section.count("<img") == section.count('src="data:image/png;base64,') > 0


def test_estimate_without_figures_writes_the_same_rows_and_no_figure(calibrated, tmp_path):
    root, _, path = calibrated
    with_figures = tmp_path / "a" / "estimate.csv"
    without = tmp_path / "b" / "estimate.csv"
    for out, extra in ((with_figures, []), (without, ["--no-figures"])):
        args = ["estimate", "--legacy", str(root / "grid"), "--calibration", str(path), "--models"]
        assert main([*args, "om1p00_s1p00", "--output", str(out), "--quiet", *extra]) == 0
    assert without.read_text() == with_figures.read_text()
    assert (tmp_path / "a" / "posterior.png").exists()
    assert not list((tmp_path / "b").glob("*.png"))


def test_the_pdf_copies_only_with_pdf_and_no_earlier_one_is_left_beside_new_pngs(
    calibrated, tmp_path
):
    root, _, path = calibrated
    args = ["estimate", "--legacy", str(root / "grid"), "--calibration", str(path), "--models"]
    args += ["om1p00_s1p00", "--output", str(tmp_path / "estimate.csv"), "--quiet"]

    def figures():
        return {p.name for p in tmp_path.iterdir() if p.suffix in (".png", ".pdf")}

    names = ("posterior", "calibration_curves")
    assert main([*args, "--pdf"]) == 0
    assert figures() == {f"{n}.{e}" for n in names for e in ("png", "pdf")}
    assert (tmp_path / "posterior.pdf").read_bytes().startswith(b"%PDF")
    assert main(args) == 0  # PNG only: the PDFs of the estimate before would show that one
    assert figures() == {f"{n}.png" for n in names}


def test_kaiser_with_b_known_uses_the_measured_bias(calibrated):
    root, _, path = calibrated
    result = estimate(root / "grid", calibration=path, models=["om0p60_s0p80_nu1p00"])
    known = [r for r in result.rows if r["b_known"]]
    assert known and all(r["b_lo95"] == r["b_hi95"] for r in known)


def test_a_mismatched_setup_is_refused_in_one_line(calibrated, tmp_path, capsys):
    root, _, path = calibrated
    other = tmp_path / "other.toml"
    other.write_text('preset = "tiny"\n[simulation]\nbox_size = 80.0\n')
    run2 = tmp_path / "other"
    assert main(["run", "--config", str(other), "--out", str(run2), "--quiet"]) == 0
    capsys.readouterr()
    # the run's own estimate (the shipped calibration's, a keyed task) may leave its record
    before = sorted(p.relative_to(run2) for p in run2.rglob("*"))
    status = main(["estimate", "--legacy", str(run2), "--calibration", str(path)])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1
    assert "box side: data 80 Mpc/h, calibration 64 Mpc/h" in err, err
    assert sorted(p.relative_to(run2) for p in run2.rglob("*")) == before  # nothing written
    assert not (run2 / "estimate" / "estimate.csv").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["estimate", "--legacy", "/nonexistent/run"], "no such file or directory"),
        (["estimate", "--legacy", "RUN", "--calibration", "/nonexistent.h5"], "no such file"),
        (["estimate", "--legacy", "RUN", "--prior", "omega_m=0.1,0.5"], "must lie inside"),
        (["estimate", "--legacy", "RUN", "--models", "nope"], "is not a model"),
    ],
)
def test_bad_estimate_input_is_one_line(calibrated, args, message, capsys):
    root, _, path = calibrated
    args = [str(root / "grid") if a == "RUN" else a for a in args]
    if "--calibration" not in args:
        args += ["--calibration", str(path)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_validation_uses_only_the_declared_held_out_boxes(calibrated, tmp_path):
    root, config, path = calibrated
    from bullseye.inference.validate import validate

    result = validate(path, config, root / "held", quiet=True)
    assert result["calibration_sha256"] == file_hash(path)
    assert result["boxes"] == 2
    coverage = (root / "held" / "validation" / "coverage.csv").read_text()
    assert "joint" in coverage
    assert (root / "held" / "validation" / "coverage.png").exists()
    # a config whose [held_out] differs from the frozen declaration is refused
    changed = tmp_path / "changed.toml"
    changed.write_text(CONFIG.replace("omega_m = [0.45]", "omega_m = [0.5]"))
    with pytest.raises(BullseyeError, match="differs from the one the calibration was frozen"):
        validate(path, changed, tmp_path / "held2", quiet=True)
    json.loads((root / "held" / "validation" / "validation.json").read_text())
    assert np.isfinite(result["joint"][0]["mean_z"])


def test_a_grid_with_one_sigma8_is_calibrated_without_a_precision_table(calibrated, capsys):
    """The precision table needs a posterior over sigma8; with one level the calibration is
    still written (from the same run directory: nothing reruns), and says why not."""
    from bullseye.inference.calibrate import calibrate

    root, _, _ = calibrated
    config = root / "one_sigma8.toml"
    config.write_text(CONFIG.replace("sigma8 = [0.8, 1.0]", "sigma8 = [0.8]"))
    path = calibrate(config, root / "grid", root / "one.h5", precision=True)
    assert read_calibration(path).precision is None
    assert "no precision table (prior on sigma8" in capsys.readouterr().err


def test_an_anchor_set_joins_the_calibration_and_its_removed_slices_stay_removed(calibrated):
    """[[anchor_sets]]: a study of its own under anchor_sets/<group>, its tagged subsets
    the anchor's levels; deleting its snapshots and slices remakes nothing, and the
    calibration made again has the same nodes."""
    import shutil

    from bullseye.inference.calibrate import calibrate
    from bullseye.inference.posterior import AnchoredEmulator

    root, _, _ = calibrated
    config = root / "anchored.toml"
    config.write_text(
        CONFIG
        + "\n[[anchor_sets]]\nomega_m = [0.45]\nsigma8 = [0.9]\nnu = [0.5, 1.0]\n"
        + 'realizations = 2\nseed_group = "retired"\n'
    )
    path = calibrate(config, root / "grid", root / "anchored.h5", quiet=True, precision=False)
    calibration = read_calibration(path)
    anchors = [n for n in calibration.nodes if n.role == "anchor"]
    assert [n.model for n in anchors] == [
        "retired.ho0p45_s0p90_nu0p50",
        "retired.ho0p45_s0p90_nu1p00",
    ]
    for node in anchors:
        assert node.values.shape == (2, len(calibration.names))
        assert np.all(np.isfinite(node.values)) and np.all(node.b > 1)
    grid_seeds = {int(s) for n in calibration.nodes if n.role == "grid" for s in n.seeds}
    assert not grid_seeds & {int(s) for n in anchors for s in n.seeds}
    model = model_of(calibration)
    assert isinstance(model.emulator, AnchoredEmulator) and model.anchor_count == 2
    directory = root / "grid" / "anchor_sets" / "retired"
    for folder in ("snapshots", "slices"):
        shutil.rmtree(directory / folder)
    again = read_calibration(
        calibrate(config, root / "grid", root / "again.h5", quiet=True, precision=False)
    )
    assert not (directory / "snapshots").exists() and not (directory / "slices").exists()
    for a, b in zip(again.nodes, calibration.nodes, strict=True):
        assert a.model == b.model
        np.testing.assert_array_equal(a.values, b.values)


class _Killed(Exception):
    """Stands for a kill while the figures are drawn."""


def test_the_table_comes_before_the_figures_and_stale_temporaries_go(calibrated, tmp_path):
    # Issue 23: figures were written before estimate.csv (a kill could leave figures without
    # the table), and a killed estimate's temporaries stayed for good.
    import subprocess
    import sys

    from bullseye._io import host_name
    from bullseye.inference import estimate as estimate_module

    root, _, path = calibrated
    output = tmp_path / "estimate.csv"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = tmp_path / f".posterior_om1p00_s1p00.png.{host_name()}.{dead}.0123abcd.tmp"
    stale_before_0_9 = tmp_path / f".estimate.csv.{dead}.tmp"
    someone_elses = tmp_path / f".notes.txt.{host_name()}.{dead}.0123abcd.tmp"
    for p in (stale, stale_before_0_9, someone_elses):
        p.write_bytes(b"half")

    def killed(*args):
        assert output.exists()  # the table is there before the first figure is begun
        raise _Killed

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(estimate_module, "_figures", killed)
        with pytest.raises(_Killed):
            estimate(root / "grid", calibration=path, models=["om1p00_s1p00"], output=output)
    assert not stale.exists() and not stale_before_0_9.exists()
    assert someone_elses.exists()  # not an estimate's: left alone in the user's directory
