import dataclasses
import re

import pytest

from bullseye import BullseyeError
from bullseye.study import config as cfg


def write(tmp_path, text, name="study.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_presets_are_valid_and_match_the_paper():
    for name, config in cfg.PRESETS.items():
        assert cfg.validate(config) is config and config.name == name
    paper = cfg.preset("paper")
    # SCIENCE.md sec. 2: 256^3 in 341.333 Mpc/h (1.333 Mpc/h cells), 3 realizations,
    # every 4th plane of 3 axes: 3 x 3 x 64 = 576 slices per model and space.
    assert paper.simulation.n_side == 256 and paper.simulation.box_size == 341.333
    assert paper.realizations * len(paper.slices.axes) * 256 // paper.slices.stride == 576
    quick = cfg.preset("quick")
    assert quick.cell_size == pytest.approx(4 / 3, rel=1e-4)
    assert cfg.preset("tiny").cell_size == pytest.approx(4 / 3, rel=1e-4)


def test_unknown_preset():
    with pytest.raises(BullseyeError, match="unknown preset 'huge'"):
        cfg.preset("huge")


def test_hash_names_the_results_not_the_label():
    quick = cfg.preset("quick")
    renamed = dataclasses.replace(quick, name="other")
    assert renamed.hash() == quick.hash()
    more = dataclasses.replace(quick, realizations=2)
    assert more.hash() != quick.hash()
    assert str(quick.default_out_dir()) == f"bullseye-run-{quick.hash()[:12]}"
    assert len(quick.hash()) == 64


def test_seeds_are_deterministic_distinct_and_shareable():
    quick = cfg.preset("quick")
    seeds = {(run, r): quick.seed_for(run, r) for run in ("high", "low") for r in range(3)}
    assert len(set(seeds.values())) == 6
    assert quick.seed_for("high", 1) == seeds["high", 1]
    shared = dataclasses.replace(quick, share_seeds=True)
    assert shared.seed_for("high", 0) == shared.seed_for("low", 0)
    assert shared.seed_for("high", 0) != shared.seed_for("high", 1)
    other = dataclasses.replace(quick, seed=1)
    assert other.seed_for("high", 0) != seeds["high", 0]


def test_toml_overrides_and_round_trip(tmp_path):
    path = write(
        tmp_path,
        'preset = "tiny"\nrealizations = 2\n[simulation]\nbox_size = 50\n[statistics]\nnu = 1.5\n',
    )
    config = cfg.load(path)
    assert config.name == "tiny" and config.realizations == 2
    assert config.simulation.box_size == 50.0 and isinstance(config.simulation.box_size, float)
    assert config.statistics.nu == 1.5
    assert config.simulation.n_side == 48  # from the preset
    again = cfg.load(write(tmp_path, cfg.to_toml(config), "resolved.toml"))
    assert again == config and again.hash() == config.hash()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("colour = 3\n", r"^colour: unknown key"),
        ("[simulation]\nnside = 64\n", r"^simulation\.nside: unknown key"),
        ("[simulation]\nn_side = 64.5\n", r"^simulation\.n_side: expected an integer"),
        ("[simulation]\nn_side = true\n", r"^simulation\.n_side: expected an integer"),
        ('[simulation]\nbox_size = "big"\n', r"^simulation\.box_size: expected a number"),
        ("[simulation]\nbox_size = -1\n", r"^simulation\.box_size: must be positive"),
        ("[simulation]\nbox_size = nan\n", r"^simulation\.box_size: expected a finite"),
        ("[simulation]\na_start = 1.5\n", r"^simulation\.a_start: must lie in \(0, 1\)"),
        ("[simulation]\nlpt_order = 3\n", r"^simulation\.lpt_order: must be 1 or 2"),
        ("realizations = 0\n", r"^realizations: must be positive"),
        ('share_seeds = "yes"\n', r"^share_seeds: expected true or false"),
        ('[slices]\naxes = ["x", "w"]\n', r"^slices\.axes: 'w' is not one of x, y, z"),
        ('[slices]\nspaces = "real"\n', r"^slices\.spaces: expected a non-empty list"),
        ("[statistics]\nfilling_factors = [0.1, 1.2]\n", r"^statistics\.filling_factors\[1\]"),
        ("[statistics]\nfilling_factors = [0.2, 0.1]\n", r"must be increasing"),
        ("[statistics]\ntest_filling_factor = 0.11\n", r"^statistics\.test_filling_factor"),
        ("simulation = 3\n", r"^simulation: expected a table"),
        ('preset = "huge"\n', r"^preset: unknown preset"),
        ('[snapshots]\nhigh = "nothing-*.h5"\n', r"^snapshots\.high: no file matches"),
        ('[snapshots]\nHigh = "x.h5"\n', r"^snapshots\.High: labels are lower-case"),
    ],
)
def test_bad_configs_give_one_line_errors_naming_the_key(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(BullseyeError) as info:
        cfg.load(path)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(f"{path}: ")
    assert re.search(message, text.removeprefix(f"{path}: ")), text


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(BullseyeError, match="no such config file"):
        cfg.load(tmp_path / "missing.toml")
    with pytest.raises(BullseyeError, match="not valid TOML"):
        cfg.load(write(tmp_path, "[simulation\n"))


def test_snapshot_patterns_resolve_sorted_and_relative_to_the_file(tmp_path):
    (tmp_path / "sims").mkdir()
    for name in ("h_1.h5", "h_0.h5", "l_0.h5"):
        (tmp_path / "sims" / name).write_bytes(b"")
    path = write(tmp_path, '[snapshots]\nhigh = "sims/h_*.h5"\nlow = ["sims/l_0.h5"]\n')
    config = cfg.load(path)
    (label_h, paths_h), (label_l, paths_l) = config.snapshots
    assert label_h == "high" and [p.rsplit("/", 1)[1] for p in paths_h] == ["h_0.h5", "h_1.h5"]
    assert label_l == "low" and len(paths_l) == 1
    assert config.models == ("high", "high_biased", "low")
    over = cfg.with_overrides(
        cfg.preset("tiny"), snapshots=[f"a={tmp_path}/sims/l_0.h5"], realizations=2
    )
    assert over.models == ("a",) and over.realizations == 2
    with pytest.raises(BullseyeError, match="expected LABEL=PATTERN"):
        cfg.with_overrides(cfg.preset("tiny"), snapshots=["justapath.h5"])
    # The simulation settings do not name the results of an imported study.
    other = dataclasses.replace(over, simulation=cfg.preset("paper").simulation)
    assert other.hash() == over.hash()


@pytest.mark.parametrize(
    "text",
    ["colour = 3\n", "[simulation]\nn_side = 64.5\n", "[simulation]\nbox_size = -1\n"],
)
def test_bullseye_run_with_a_bad_config_writes_nothing(tmp_path, capsys, text):
    from bullseye.cli import main

    path = write(tmp_path, text)
    out = tmp_path / "run"
    assert main(["run", "--config", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("bullseye run: error: ")
    assert not out.exists()
