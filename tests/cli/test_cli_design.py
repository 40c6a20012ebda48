"""``bullseye design``: show, declare and run, and its one-line errors."""

import tomllib
from pathlib import Path

import pytest

from bullseye.cli import main
from bullseye.inference import design


def test_show_prints_the_declared_sizes(capsys):
    assert main(["design", "show"]) == 0
    out = capsys.readouterr().out
    assert design.DesignSpec().hash()[:12] in out
    assert "design: 200 points, 200 boxes, 800 tracer draws" in out
    assert "covariance: 2 points, 60 boxes, 120 tracer draws" in out


def test_declare_then_run_a_tiny_declaration(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    assert main(["design", "declare", "--out", str(path)]) == 0
    text = path.read_text().replace("n_side = 128", "n_side = 48")
    text = text.replace("box_size = 170.667", "box_size = 96.0").replace("steps = 30", "steps = 6")
    # a declaration is checked against its hash: a changed one is re-hashed to be run
    spec = design.spec_from_dict(tomllib.loads(text)["design"])
    text = text.replace(design.DesignSpec().hash(), spec.hash())
    path.write_text(text)
    out = tmp_path / "run"
    argv = ["design", "run", "--declaration", str(path), "--boxes", "1", "--out", str(out)]
    assert main([*argv, "--quiet"]) == 0
    assert "5 rows, 1 boxes" in capsys.readouterr().out
    assert (out / "design" / "halos").is_dir()


@pytest.mark.parametrize(
    "argv, words",
    [
        (["design", "declare"], "--out FILE.toml is needed"),
        (["design", "run", "--boxes", "0"], "--boxes must be positive"),
        (["design", "show", "--declaration", "/no/such.toml"], "cannot read"),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, words, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and "\n" not in err


def test_challenge_on_workers_is_the_inline_challenge(tmp_path, capsys):
    """``design challenge`` on the shipped bundle and 2 of the declared held-out boxes
    (tests/data): the same scores and estimates from this process and from 2 workers, each
    family group's rows those of the file (the same to the last bit whatever the BLAS
    threads: tests/inference/test_shipped_galaxy_calibration.py)."""
    import json
    from importlib import resources

    import numpy as np

    from bullseye.inference.training import read_training_set, write_training_set

    held = read_training_set(Path(__file__).parent.parent / "data" / "galaxy_held_out_camb.h5")
    boxes = np.unique(held.box)[:2]
    part = held.rows(np.isin(held.box, boxes))
    bundle = resources.files("bullseye") / "data" / "galaxy_calibration_camb.h5"
    found = {}
    for workers in ("1", "2"):
        out = tmp_path / f"w{workers}"
        (out / "held_out").mkdir(parents=True)
        write_training_set(out / "held_out" / "training_set.h5", part)
        argv = ["design", "challenge", "--out", str(out), "--calibration", str(bundle)]
        assert main([*argv, "--sets", "multipoles", "--workers", workers]) == 0
        assert "challenge:" in capsys.readouterr().out
        found[workers] = json.loads((out / "challenge.json").read_text())["results"]
    assert found["1"] == found["2"]
    galaxies, matter = found["1"]
    assert galaxies["n"] == int(np.sum(part.family != "matter"))
    assert matter["n"] == int(np.sum(part.family == "matter")) == len(boxes)
    assert sorted(matter["box"]) == sorted(part.box[part.family == "matter"].tolist())
