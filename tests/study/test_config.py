import dataclasses
import re
from pathlib import Path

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
    # docs/science.md sec. 2: 256^3 in 341.333 Mpc/h (1.333 Mpc/h cells), 3 realizations,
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
    shared = cfg.from_dict({"share_seeds": True}, base=quick)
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
    assert config.model("high_biased").tag.nu == 1.5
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
    high, _, low = config.models
    (label_h, paths_h), (label_l, paths_l) = (high.name, high.snapshots), (low.name, low.snapshots)
    assert label_h == "high" and [p.rsplit("/", 1)[1] for p in paths_h] == ["h_0.h5", "h_1.h5"]
    assert label_l == "low" and len(paths_l) == 1
    assert config.model_names == ("high", "high_biased", "low")
    over = cfg.with_overrides(
        cfg.preset("tiny"), snapshots=[f"a={tmp_path}/sims/l_0.h5"], realizations=2
    )
    assert over.model_names == ("a",) and over.realizations == 2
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


# --- a study is a list of models (issue 12) ------------------------------------------------

EXAMPLES = Path(__file__).parents[2] / "examples"
DOCS = Path(__file__).parents[2] / "docs"

#: Config hashes of the presets under bullseye 0.3 (taken at 8dd5cbf): the default run
#: directory of `bullseye run --preset NAME` keeps its name across the move to models lists.
HASHES_0_3 = {
    "tiny": "b52e6674859b30aa153ff0096aab2004456f9f0089277736745edae5007daf5b",
    "quick": "702e92c5ef942d1c42a9c1bd5ba29fc1c68e2baa93d74893591168ea68755f58",
    "paper": "6e5383ebfb395c4155daae6ad686d088ac92beccabeaa6987bee0d395f3e2408",
}


def test_presets_are_the_papers_three_models_with_their_0_3_hash():
    for name, config in cfg.PRESETS.items():
        assert config.model_names == ("high", "high_biased", "low")
        high, biased, low = config.models
        assert (high.omega_m, low.omega_m, low.omega_lambda) == (1.0, 0.34, 0.0)
        assert biased.tag.of is high and biased.tag.nu == 1.0
        assert config.hash() == HASHES_0_3[name], name
        assert config.statistics.contour_filling_factor == 0.15  # the paper's Fig. 3


def test_old_model_keys_translate_into_the_same_models_list(tmp_path):
    old = cfg.load(
        write(
            tmp_path,
            'preset = "tiny"\nshare_seeds = true\n[simulation]\nomega_m_low = 0.3\n'
            "flat_low = true\nsigma8 = 0.8\ngamma = 0.2\n[statistics]\ntarget_bias = 1.8\n",
        )
    )
    new = cfg.load(
        write(
            tmp_path,
            'preset = "tiny"\n'
            '[[models]]\nname = "high"\nomega_m = 1.0\nsigma8 = 0.8\ngamma = 0.2\n'
            'seed_group = "shared"\n'
            '[[models]]\nname = "high_biased"\ntag = {of = "high", target_bias = 1.8}\n'
            '[[models]]\nname = "low"\nomega_m = 0.3\nomega_lambda = 0.7\nsigma8 = 0.8\n'
            'gamma = 0.2\nseed_group = "shared"\n',
            "new.toml",
        )
    )
    assert old == new and old.hash() == new.hash()
    # share_seeds: high and low in the group "shared", exactly 0.3's seeds.
    assert old.seed_for("high", 0) == old.seed_for("low", 0) == old.seed_for("high_biased", 0)
    assert old.model("low").omega_lambda == pytest.approx(0.7)
    # The paper's models written as [[models]] are the preset, with its hash.
    trio = "".join(
        f"[[models]]\n{line}\n"
        for line in (
            'name = "high"\nomega_m = 1.0',
            'name = "high_biased"\ntag = {of = "high"}',
            'name = "low"\nomega_m = 0.34',
        )
    )
    assert cfg.load(write(tmp_path, 'preset = "quick"\n' + trio, "trio.toml")) == cfg.preset(
        "quick"
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            '[simulation]\nomega_m_low = 0.3\n[[models]]\nname = "a"\nomega_m = 1\n',
            r"^models: cannot be mixed with the old model keys \(omega_m_low\)",
        ),
        (
            'share_seeds = true\n[[models]]\nname = "a"\nomega_m = 1\n',
            r"^models: cannot be mixed with the old model keys \(share_seeds\)",
        ),
        ('[[models]]\nname = "a"\nomega_m = -1\n', r"^models\.a\.omega_m: must be positive"),
        (
            '[[models]]\nname = "a"\nomega_m = 1\n[[comparisons]]\nstatistic = "void_ratio"\n'
            'model_a = "a"\nmodel_b = "b"\n',
            r"^comparisons\[0\]\.model_b: 'b' is not a model of the study",
        ),
        (
            '[[models]]\nname = "a"\nomega_m = 1\n[[comparisons]]\nstatistic = "delta_phi"\n'
            'model_a = "a"\nmodel_b = "a"\npaired = true\n',
            r"^comparisons\[0\]\.paired: follows from the models",
        ),
        (
            '[[comparisons]]\nstatistic = "void_ratio"\nmodel_a = "high"\nmodel_b = "low"\n'
            "filling_factor = 0.11\n",
            r"^comparisons\[0\]\.filling_factor: 0\.11 is not one of statistics\.filling_factors",
        ),
        (
            '[[comparisons]]\nstatistic = "genus"\nmodel_a = "high"\nmodel_b = "low"\n',
            r"^comparisons\[0\]\.statistic: 'genus' is not one of",
        ),
        ("[simulation]\nseed = 3\n", r"^simulation\.seed: unknown key"),
        ("[statistics]\ncontour_filling_factor = 1.5\n", r"^statistics\.contour_filling_factor"),
        ("[simulation]\nsteps = 0\n", r"^simulation\.steps: must be a positive integer"),
    ],
)
def test_bad_models_and_comparisons_give_one_line_errors(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(BullseyeError) as info:
        cfg.load(path)
    text = str(info.value).removeprefix(f"{path}: ")
    assert "\n" not in text and re.search(message, text), text


def test_resolved_config_toml_is_models_form_and_loads_back(tmp_path):
    for config in (
        *cfg.PRESETS.values(),
        cfg.load(EXAMPLES / "four_models.toml"),
        cfg.load(EXAMPLES / "omega_grid.toml"),
        cfg.from_dict({"share_seeds": True, "statistics": {"contour_filling_factor": 0.2}}),
    ):
        text = cfg.to_toml(config)
        assert "[[models]]" in text and "omega_m_high" not in text and "share_seeds" not in text
        again = cfg.load(write(tmp_path, text, "resolved.toml"))
        assert again == config and again.hash() == config.hash()


def test_hash_covers_models_comparisons_and_spectrum_tables(tmp_path):
    quick = cfg.preset("quick")
    four = cfg.load(EXAMPLES / "four_models.toml")
    assert len({quick.hash(), four.hash()}) == 2
    no_comparisons = dataclasses.replace(four, comparisons=())
    assert no_comparisons.hash() != four.hash()
    contour = cfg.from_dict({"statistics": {"contour_filling_factor": 0.2}})
    assert contour.hash() != quick.hash()
    table = tmp_path / "pk.txt"
    table.write_text("0.01 100\n0.1 1000\n1 10\n")
    path = write(
        tmp_path,
        '[[models]]\nname = "a"\nomega_m = 1\nspectrum = "power_table"\nspectrum_file = "pk.txt"\n',
    )
    before = cfg.load(path).hash()
    table.write_text("0.01 100\n0.1 2000\n1 10\n")  # same path, other spectrum
    assert cfg.load(path).hash() != before
    # A model's own realizations: the study's count no longer names its results.
    own = cfg.from_dict({"models": [{"name": "a", "omega_m": 1.0, "realizations": 2}]})
    assert dataclasses.replace(own, realizations=5).hash() == own.hash()
    assert own.realizations_of("a") == 2


def test_docs_four_model_example_is_the_examples_file():
    # docs/config.md shows examples/four_models.toml verbatim (a test runs it:
    # tests/study/test_pipeline.py), so the documented example runs as written.
    example = (EXAMPLES / "four_models.toml").read_text()
    assert example in (DOCS / "config.md").read_text()
    config = cfg.load(EXAMPLES / "four_models.toml")
    assert config.model_names == ("high", "high_biased", "low", "low_flat")
    assert len(config.models) >= 4
    open_flat = [c for c in config.comparisons if c.table == "open_flat"]
    assert len(open_flat) == 2 and all(c.paired for c in open_flat)  # seed group "low"
