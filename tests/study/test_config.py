import dataclasses
import re
import tomllib
from pathlib import Path

import pytest

from bullseye import BullseyeError
from bullseye.study import config as cfg
from bullseye.study import tasks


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

#: Config hashes of the presets under bullseye 0.3 (taken at 8dd5cbf), when 0.3 tagged on the
#: grid field: the default run directory of `bullseye run --preset NAME` kept its name across
#: the move to models lists.
HASHES_0_3 = {
    "tiny": "b52e6674859b30aa153ff0096aab2004456f9f0089277736745edae5007daf5b",
    "quick": "702e92c5ef942d1c42a9c1bd5ba29fc1c68e2baa93d74893591168ea68755f58",
    "paper": "6e5383ebfb395c4155daae6ad686d088ac92beccabeaa6987bee0d395f3e2408",
}

#: The presets' hashes since they tag with the cic kernel (issue 13): the 0.3 hash dict
#: with the kernel added, so their run directories have new names.
HASHES_CIC = {
    "tiny": "960866e47899220f547eac2aef4568a7dbc34cc216f67f10e54ab143b352b26e",
    "quick": "bc91a42a4107c15bce78380321ae2f43e8afc4a829c2d8125acc7010e148bcae",
    "paper": "e565532c3b4c6a9fd750b3b0f1ef3660eab2d1c2aacaa8e18e334e982ec8cc6b",
}
#: quick's hash was 46d138ebc668... until its low model became flat (issue 24).
#: quick with its flat low model tagged on the grid field: the 0.3 keys with flat_low.
QUICK_0_3 = "f59f7afa338e88f1686004e43b66015cb8ca8261b62c839d12c8188fdc2bed7f"


def test_presets_are_the_papers_three_models_tagged_with_cic():
    for name, config in cfg.PRESETS.items():
        assert config.model_names == ("high", "high_biased", "low")
        high, biased, low = config.models
        # quick's low model is flat, the shipped calibration's background (issue 24);
        # tiny and paper keep the paper's open one.
        flat = name == "quick"
        assert (high.omega_m, low.omega_m) == (1.0, 0.34)
        assert low.omega_lambda == pytest.approx(0.66 if flat else 0.0, abs=1e-12)
        assert biased.tag.of is high and biased.tag.nu == 1.0
        assert (biased.tag.kernel, biased.tag.radius) == ("cic", None)  # SCIENCE.md sec. 2
        assert config.statistics.contour_filling_factor == 0.15  # the paper's Fig. 3
        assert config.statistics.pairs == "all"
        assert config.hash() == HASHES_CIC[name], name
        # Tagged on the grid field as 0.3 did, a preset is 0.3's study, with 0.3's hash.
        grid = dataclasses.replace(biased, tag=dataclasses.replace(biased.tag, kernel="grid"))
        as_0_3 = dataclasses.replace(config, models=(high, grid, low))
        assert as_0_3.hash() == (QUICK_0_3 if flat else HASHES_0_3[name]), name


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
    assert cfg.load(write(tmp_path, 'preset = "paper"\n' + trio, "trio.toml")) == cfg.preset(
        "paper"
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


# --- kernels, views, per-model slicing and [statistics] pairs (issue 13) ------------------

#: The hash of a two-model study with no tag, taken before the tag kernel, views, per-model
#: slicing and pairs were added (at f07d541): none of them may rename a study that uses none.
UNTAGGED = {
    "preset": "tiny",
    "models": [
        {"name": "high", "omega_m": 1.0},
        {"name": "low", "omega_m": 0.34, "seed_group": "high"},
    ],
}
UNTAGGED_HASH = "a2282ebdf116f18589f00646b62bafec6f807db72f519cb496b27b139e807ffb"

VIEWS = """preset = "tiny"

[slices]
thickness = 1
smoothing_fraction = 0.5

[statistics]
pairs = "paper"

[[models]]
name = "high"
omega_m = 1.0

[[models]]
name = "high_biased"
tag = {of = "high", nu = 1.0, kernel = "gaussian", radius = 1.0}

[[models]]
name = "high_thick"
view_of = "high_biased"
slicing = {thickness = 2}

[[models]]
name = "low"
omega_m = 0.34
slicing = {smoothing_fraction = 1.0}
"""


def test_new_keys_leave_the_hash_of_a_study_that_uses_none_of_them():
    config = cfg.from_dict(UNTAGGED)
    assert config.hash() == UNTAGGED_HASH
    assert config.statistics.pairs == "all"
    paper_pairs = dataclasses.replace(
        config, statistics=dataclasses.replace(config.statistics, pairs="paper")
    )
    assert paper_pairs.hash() != UNTAGGED_HASH
    high, low = UNTAGGED["models"]
    thick = cfg.from_dict({**UNTAGGED, "models": [high, {**low, "slicing": {"thickness": 1}}]})
    # Set, a model's slicing names another study, even at the study's own value.
    assert thick.hash() != UNTAGGED_HASH and thick.slices_of("low") == config.slices


def test_a_end_enters_the_hash_and_the_runs_only_when_not_today(tmp_path):
    today = cfg.from_dict({**UNTAGGED, "simulation": {"a_end": 1.0}})
    assert today.hash() == UNTAGGED_HASH and "a_end" not in cfg.to_toml(today)
    epoch = cfg.from_dict({**UNTAGGED, "simulation": {"a_end": 0.926}})
    assert epoch.simulation.a_end == 0.926 and epoch.hash() != UNTAGGED_HASH
    again = cfg.load(write(tmp_path, cfg.to_toml(epoch)))
    assert again == epoch and again.hash() == epoch.hash()
    params = tasks.simulate_params(epoch, epoch.models[0], 0)
    assert params["simulation"]["a_end"] == 0.926
    assert "a_end" not in tasks.simulate_params(today, today.models[0], 0)["simulation"]


def test_views_slicing_kernel_and_pairs_load_write_back_and_hash(tmp_path):
    config = cfg.load(write(tmp_path, VIEWS))
    biased, view = config.model("high_biased"), config.model("high_thick")
    assert (biased.tag.kernel, biased.tag.radius) == ("gaussian", 1.0)
    assert view.view_of is biased and config.statistics.pairs == "paper"
    # Missing keys of a model's slicing are the study's [slices].
    assert config.slices_of("high_thick") == dataclasses.replace(config.slices, thickness=2)
    assert config.slices_of("low") == dataclasses.replace(config.slices, smoothing_fraction=1.0)
    assert config.slices_of("high") is config.slices
    # A view has the realizations (and so the seeds) of the model it shows.
    assert config.realizations_of("high_thick") == config.realizations_of("high")
    text = cfg.to_toml(config)
    assert 'view_of = "high_biased"' in text and 'pairs = "paper"' in text
    assert 'kernel = "gaussian", radius = 1.0' in text
    again = cfg.load(write(tmp_path, text, "resolved.toml"))
    assert again == config and again.hash() == config.hash()
    # Each new value names another study.
    other = VIEWS.replace("thickness = 2", "thickness = 4")
    hashes = {
        cfg.load(write(tmp_path, text, f"v{i}.toml")).hash()
        for i, text in enumerate(
            (
                VIEWS,
                other,
                VIEWS.replace("radius = 1.0", "radius = 2.0"),
                VIEWS.replace('kernel = "gaussian", radius = 1.0', 'kernel = "painted"'),
                VIEWS.replace('pairs = "paper"', 'pairs = "all"'),
                VIEWS.replace("smoothing_fraction = 1.0}", "smoothing_fraction = 2.0}"),
            )
        )
    }
    assert len(hashes) == 6


def test_a_changed_study_slicing_reaches_the_models_that_leave_it_unset():
    config = cfg.from_dict({"slices": {"thickness": 3}}, base=cfg.from_dict(tomllib.loads(VIEWS)))
    assert config.slices_of("high").thickness == 3 and config.slices_of("low").thickness == 3
    assert config.slices_of("high_thick").thickness == 2
    assert config.slices_of("low").smoothing_fraction == 1.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[statistics]\npairs = "some"\n', r"^statistics\.pairs: 'some' is not one of all, paper$"),
        ("[statistics]\npairs = 1\n", r"^statistics\.pairs: expected a string"),
        ("[slices]\nthickness = 0\n", r"^slices\.thickness: must be positive, got 0$"),
        (
            '[[models]]\nname = "a"\nomega_m = 1\nslicing = {thickness = 0}\n',
            r"^models\.a\.slicing\.thickness: must be positive, got 0$",
        ),
        (
            '[[models]]\nname = "a"\nomega_m = 1\n[[models]]\nname = "v"\nview_of = "b"\n',
            r"^models\.v\.view_of: 'b' is not a model of the study$",
        ),
        (
            '[[models]]\nname = "a"\nomega_m = 1\n[[models]]\nname = "v"\nview_of = "a"\n'
            "sigma8 = 0.8\n",
            r"^models\.v\.sigma8: a view has the particles, cosmology and tags",
        ),
        (
            '[[models]]\nname = "a"\nomega_m = 1\n[[models]]\nname = "b"\n'
            'tag = {of = "a", kernel = "top_hat"}\n',
            r"^models\.b\.tag\.kernel: 'top_hat' is not one of cic, painted, gaussian, grid$",
        ),
        (
            '[[models]]\nname = "a"\nomega_m = 1\n[[models]]\nname = "b"\n'
            'tag = {of = "a", radius = 0.5}\n',
            r"^models\.b\.tag\.radius: only the gaussian tagging kernel has a radius, not 'cic'$",
        ),
    ],
)
def test_bad_new_keys_give_one_line_errors(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(BullseyeError) as info:
        cfg.load(path)
    text = str(info.value).removeprefix(f"{path}: ")
    assert "\n" not in text and re.search(message, text), text


def test_old_keys_tag_with_cic_and_keep_the_kernel_of_their_base():
    # A 0.3-form file gets the cic kernel like the presets; over a base whose high_biased
    # tags otherwise, its keys keep that base's kernel (as they keep its other settings).
    old = cfg.from_dict({"preset": "tiny", "statistics": {"nu": 1.5}})
    assert old.model("high_biased").tag == dataclasses.replace(
        cfg.preset("tiny").model("high_biased").tag, nu=1.5
    )
    assert old.model("high_biased").tag.kernel == "cic"
    base = cfg.preset("tiny")
    high, biased, low = base.models
    gaussian = dataclasses.replace(biased, tag=dataclasses.replace(biased.tag, kernel="gaussian"))
    base = dataclasses.replace(base, models=(high, gaussian, low))
    over = cfg.from_dict({"statistics": {"target_bias": 1.8}}, base=base)
    tag = over.model("high_biased").tag
    assert (tag.kernel, tag.target_bias) == ("gaussian", 1.8)
    assert (
        over.hash()
        != cfg.from_dict({"statistics": {"target_bias": 1.8}}, base=cfg.preset("tiny")).hash()
    )


def test_docs_view_and_slicing_example_loads_as_described():
    text = (DOCS / "config.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", text, re.S)
    (example,) = [b for b in blocks if "view_of" in b]
    config = cfg.from_dict(tomllib.loads(example), base=cfg.preset("tiny"))
    view = config.model("high_biased_thick")
    assert (
        view.view_of is config.model("high_biased") and config.slices_of(view.name).thickness == 2
    )
    assert config.model("high_biased").tag.radius == 0.6667
    assert config.slices_of("low").smoothing_fraction == 1.0
