import re

import pytest

from bullseye import BullseyeError
from bullseye.study import legacy
from bullseye.study.models import (
    Model,
    Slicing,
    Tag,
    derive_seed,
    paired,
    parse_comparisons,
    parse_models,
    provenance,
    validate_models,
)


def test_pairing_follows_provenance():
    high = Model("high", 1.0)
    low = Model("low", 0.34)
    biased = Model("high_biased", tag=Tag(high, 1.0))
    other_tag = Model("high_rare", tag=Tag(high, 2.0))
    low_biased = Model("low_biased", tag=Tag(low, 1.0))
    # The same model (real vs redshift), a tagged subset of the same run, two tagged
    # subsets of one run: the same particles.
    assert paired(high, high) and paired(high, biased) and paired(biased, high)
    assert paired(biased, other_tag)
    # Different seeds (the default: each model its own seed group): independent.
    assert not paired(high, low) and not paired(biased, low) and not paired(biased, low_biased)
    # The same seed group: common random numbers, paired, and so are their tagged subsets.
    shared_high = Model("high", 1.0, seed_group="shared")
    shared_low = Model("low", 0.34, seed_group="shared")
    assert paired(shared_high, shared_low)
    assert paired(Model("a", tag=Tag(shared_high)), Model("b", tag=Tag(shared_low)))
    assert provenance(shared_high) == ("simulated", "shared")
    # Snapshot files: paired with themselves and their tags only.
    files = Model("sim", snapshots=("/a.h5", "/b.h5"))
    assert paired(files, Model("sim_biased", tag=Tag(files)))
    assert not paired(files, Model("sim2", snapshots=("/c.h5",)))
    assert not paired(files, high)


def test_paper_models_and_their_seeds_are_those_of_0_3():
    high, biased, low = legacy.paper_models()
    assert (high.omega_m, high.omega_lambda, low.omega_m, low.omega_lambda) == (1, 0, 0.34, 0)
    assert biased.tag == Tag(high, 1.0, 0.0) and biased.group == "high"
    flat = legacy.paper_models(flat_low=True, omega_m_low=0.3)[2]
    assert flat.omega_lambda == pytest.approx(0.7) and flat.omega_m + flat.omega_lambda == 1
    # 0.3's seed of run "high" (or "shared") realization r: sha256("bullseye-seed:S:run:r").
    import hashlib

    text = "bullseye-seed:0:high:2"
    want = int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")
    assert derive_seed(0, "high", 2) == want
    shared = legacy.paper_models(share_seeds=True)
    assert shared[0].group == shared[2].group == "shared"


def test_a_model_of_each_source_from_toml_tables(tmp_path):
    (tmp_path / "pk.txt").write_text("0.01 100\n0.1 1000\n1 10\n")
    (tmp_path / "s_0.h5").write_bytes(b"")
    models = parse_models(
        [
            {"name": "open", "omega_m": 0.3},
            {"name": "flat", "omega_m": 0.3, "omega_lambda": 0.7, "seed_group": "open"},
            {"name": "table", "omega_m": 0.3, "spectrum": "power_table", "spectrum_file": "pk.txt"},
            {"name": "files", "snapshots": "s_*.h5"},
            {"name": "open_biased", "tag": {"of": "open", "target_bias": 1.8}},
        ],
        base_dir=tmp_path,
    )
    open_, flat, table, files, biased = models
    assert open_.source == flat.source == table.source == "simulate"
    assert flat.cosmology().omega_k == pytest.approx(0.0) and open_.cosmology().omega_k > 0
    assert paired(open_, flat) and not paired(open_, table)
    assert table.spectrum_file == str(tmp_path / "pk.txt")
    assert table.cosmology_params()["power_spectrum_kind"] == "power"
    assert files.source == "snapshots" and files.snapshots == (str(tmp_path / "s_0.h5"),)
    assert biased.source == "tag" and biased.tag.of is open_ and biased.tag.target_bias == 1.8
    # Each writes back to the table it came from (what config.toml holds).
    tag = {"of": "open", "target_bias": 1.8, "kernel": "cic"}  # the default kernel, written
    assert biased.to_dict() == {"name": "open_biased", "tag": tag}
    assert flat.to_dict()["seed_group"] == "open" and "seed_group" not in open_.to_dict()
    assert parse_models([m.to_dict() for m in models], base_dir="/") == models


@pytest.mark.parametrize(
    ("tables", "message"),
    [
        ([], r"^models: expected a non-empty list"),
        ([{"omega_m": 0.3}], r"^models\[0\]\.name: every model needs a name"),
        ([{"name": "Low", "omega_m": 0.3}], r"^models\[0\]\.name: labels are lower-case"),
        ([{"name": "a", "omega_m": 0.3}, {"name": "a", "omega_m": 1}], r"^models\.a: two models"),
        ([{"name": "a"}], r"^models\.a\.omega_m: a simulated model needs omega_m"),
        ([{"name": "a", "omega_m": "x"}], r"^models\.a\.omega_m: expected a number"),
        ([{"name": "a", "omega_m": 0.3, "colour": 1}], r"^models\.a\.colour: unknown key"),
        ([{"name": "a", "omega_m": 0.3, "spectrum": "eh"}], r"^models\.a\.spectrum: 'eh'"),
        (
            [{"name": "a", "omega_m": 0.3, "spectrum": "power_table"}],
            r"^models\.a\.spectrum_file: a power_table spectrum needs its file",
        ),
        (
            [{"name": "a", "omega_m": 0.3, "spectrum": "power_table", "gamma": 0.2}],
            r"^models\.a\.gamma: only the bbks spectrum",
        ),
        ([{"name": "a", "snapshots": "x.h5", "omega_m": 1}], r"^models\.a\.omega_m: a model of"),
        ([{"name": "a", "snapshots": "none-*.h5"}], r"^models\.a\.snapshots: no file matches"),
        ([{"name": "b", "tag": {"of": "a"}}], r"^models\.b\.tag\.of: 'a' is not a model"),
        (
            [{"name": "a", "omega_m": 1}, {"name": "b", "tag": {"of": "a", "smoothing": 1}}],
            r"^models\.b\.tag\.smoothing: unknown key",
        ),
        (
            [
                {"name": "a", "omega_m": 1},
                {"name": "b", "tag": {"of": "a", "nu": 1, "target_bias": 2}},
            ],
            r"^models\.b\.tag: give nu or target_bias, not both",
        ),
        (
            [{"name": "a", "omega_m": 1}, {"name": "b", "tag": {"of": "a"}, "realizations": 2}],
            r"^models\.b\.realizations: a tagged model has the cosmology",
        ),
        (
            [
                {"name": "a", "omega_m": 1},
                {"name": "b", "tag": {"of": "a"}},
                {"name": "c", "tag": {"of": "b"}},
            ],
            r"^models\.c\.tag\.of: 'b' is not a model with particles of its own",
        ),
    ],
)
def test_bad_models_give_one_line_errors_naming_the_key(tmp_path, tables, message):
    with pytest.raises(BullseyeError) as info:
        parse_models(tables, base_dir=tmp_path)
    assert "\n" not in str(info.value) and re.search(message, str(info.value)), str(info.value)


def test_comparisons_derive_paired_and_refuse_it_by_hand():
    models = legacy.paper_models()
    (a, b) = parse_comparisons(
        [
            {"statistic": "void_ratio", "model_a": "high", "model_b": "high_biased"},
            {"table": "3", "statistic": "delta_phi", "model_a": "high", "model_b": "low"},
        ],
        models,
        test_filling_factor=0.1,
    )
    assert (a.table, a.space_a, a.space_b, a.filling_factor, a.paired) == (
        "comparisons",
        "redshift",
        "redshift",
        0.1,
        True,
    )
    assert b.filling_factor is None and not b.paired
    with pytest.raises(BullseyeError, match=r"^comparisons\[0\]\.paired: follows from the models"):
        parse_comparisons(
            [{"statistic": "delta_phi", "model_a": "high", "model_b": "low", "paired": True}],
            models,
            0.1,
        )
    with pytest.raises(BullseyeError, match=r"^comparisons\[0\]\.filling_factor: 'delta_phi'"):
        parse_comparisons(
            [
                {
                    "statistic": "delta_phi",
                    "model_a": "high",
                    "model_b": "low",
                    "filling_factor": 0.1,
                }
            ],
            models,
            0.1,
        )


# --- tagging kernels, views and per-model slicing (issue 13) -------------------------------


def test_tag_kernels_parse_and_write_back():
    from bullseye.fields.bias import PAPER_TAGGING_RADIUS, TAGGING_KERNELS

    tables = [{"name": "high", "omega_m": 1.0}]
    tables += [{"name": f"t_{k}", "tag": {"of": "high", "kernel": k}} for k in TAGGING_KERNELS]
    tables += [
        {"name": "t_default", "tag": {"of": "high"}},
        {"name": "t_wide", "tag": {"of": "high", "kernel": "gaussian", "radius": 2.0}},
    ]
    models = {m.name: m for m in parse_models(tables)}
    assert [models[f"t_{k}"].tag.kernel for k in TAGGING_KERNELS] == list(TAGGING_KERNELS)
    # The spec's rule (SCIENCE.md sec. 2) is the default: delta_linear CIC-windowed.
    assert models["t_default"].tag == Tag(models["high"]) and Tag(models["high"]).kernel == "cic"
    assert models["t_cic"].tag == models["t_default"].tag and models["t_cic"].tag.radius is None
    # A gaussian tag without a radius has the paper's R = 1 Mpc = 2/3 Mpc/h, resolved.
    assert models["t_gaussian"].tag.radius == PAPER_TAGGING_RADIUS
    assert Tag(models["high"], kernel="gaussian") == models["t_gaussian"].tag
    assert models["t_wide"].tag.radius == 2.0
    assert models["t_wide"].to_dict()["tag"] == {
        "of": "high",
        "nu": 1.0,
        "kernel": "gaussian",
        "radius": 2.0,
    }
    assert "gaussian field of R = 2 Mpc/h" in models["t_wide"].describe()
    assert "cic field" in models["t_default"].describe()
    assert parse_models([m.to_dict() for m in models.values()]) == tuple(models.values())


def test_views_show_the_particles_of_their_root_with_their_own_slicing():
    models = parse_models(
        [
            {"name": "high", "omega_m": 1.0},
            {"name": "thick2", "view_of": "thick", "slicing": {"smoothing_fraction": 1.0}},
            {"name": "thick", "view_of": "biased", "slicing": {"thickness": 2}},
            {"name": "biased", "tag": {"of": "high"}, "slicing": {"thickness": 4}},
            {"name": "low", "omega_m": 0.34, "slicing": {"smoothing_fraction": 1, "thickness": 1}},
        ]
    )
    high, thick2, thick, biased, low = models
    assert thick.source == thick2.source == "view"
    # A view of a view is a view of the root; it keeps only its own slicing (not the
    # thickness of the view it names, nor that of the root).
    assert thick.view_of is biased and thick2.view_of is biased and thick2.root is biased
    assert thick2.slicing == Slicing(smoothing_fraction=1.0)
    assert thick.slicing.thickness == 2 and thick.slicing.smoothing_fraction is None
    assert biased.slicing.thickness == 4 and low.slicing.smoothing_fraction == 1.0
    # The same particles as the model viewed: paired, with its provenance and seed group.
    assert paired(thick, biased) and paired(thick2, high) and not paired(thick, low)
    assert provenance(thick) == provenance(biased) == ("simulated", "high")
    assert thick.particles is high and thick.group == "high"
    assert thick2.to_dict() == {
        "name": "thick2",
        "view_of": "biased",
        "slicing": {"smoothing_fraction": 1.0},
    }
    assert "slicing" not in high.to_dict() and low.to_dict()["slicing"]["thickness"] == 1
    assert thick.describe() == "thick: a view of biased, sliced at thickness (cells) 2"
    assert parse_models([m.to_dict() for m in models]) == models


@pytest.mark.parametrize(
    ("tables", "message"),
    [
        (
            [{"name": "b", "tag": {"of": "a", "kernel": "tophat"}}, {"name": "a", "omega_m": 1}],
            r"^models\.b\.tag\.kernel: 'tophat' is not one of cic, painted, gaussian, grid$",
        ),
        (
            [{"name": "a", "omega_m": 1}, {"name": "b", "tag": {"of": "a", "radius": 1.0}}],
            r"^models\.b\.tag\.radius: only the gaussian tagging kernel has a radius, not 'cic'$",
        ),
        (
            [
                {"name": "a", "omega_m": 1},
                {"name": "b", "tag": {"of": "a", "kernel": "grid", "radius": 1.0}},
            ],
            r"^models\.b\.tag\.radius: only the gaussian tagging kernel has a radius, not 'grid'",
        ),
        (
            [
                {"name": "a", "omega_m": 1},
                {"name": "b", "tag": {"of": "a", "kernel": "gaussian", "radius": 0}},
            ],
            r"^models\.b\.tag\.radius: must be positive \(Mpc/h\), got 0\.0$",
        ),
        (
            [{"name": "a", "omega_m": 1}, {"name": "v", "view_of": "missing"}],
            r"^models\.v\.view_of: 'missing' is not a model of the study$",
        ),
        (
            [{"name": "a", "omega_m": 1}, {"name": "v", "view_of": "a", "omega_m": 0.3}],
            r"^models\.v\.omega_m: a view has the particles, cosmology and tags of the model",
        ),
        (
            [{"name": "a", "omega_m": 1}, {"name": "v", "view_of": "a", "realizations": 3}],
            r"^models\.v\.realizations: a view has the particles",
        ),
        (
            [{"name": "a", "omega_m": 1}, {"name": "v", "view_of": "a", "tag": {"of": "a"}}],
            r"^models\.v\.view_of: a model has one source of particles, not tag and view_of$",
        ),
        (
            [
                {"name": "a", "omega_m": 1},
                {"name": "v", "view_of": "w"},
                {"name": "w", "view_of": "v"},
            ],
            r"^models\.v\.view_of: the views v -> w -> v loop$",
        ),
        (
            [
                {"name": "a", "omega_m": 1},
                {"name": "v", "view_of": "a"},
                {"name": "t", "tag": {"of": "v"}},
            ],
            r"^models\.t\.tag\.of: 'v' is not a model with particles of its own$",
        ),
        (
            [{"name": "a", "omega_m": 1, "slicing": {"thickness": 0}}],
            r"^models\.a\.slicing\.thickness: must be positive, got 0$",
        ),
        (
            [
                {"name": "a", "omega_m": 1},
                {"name": "v", "view_of": "a", "slicing": {"thickness": 0}},
            ],
            r"^models\.v\.slicing\.thickness: must be positive, got 0$",
        ),
        (
            [{"name": "a", "omega_m": 1, "slicing": {"thickness": 1.5}}],
            r"^models\.a\.slicing\.thickness: expected an integer, got number 1\.5$",
        ),
        (
            [{"name": "a", "omega_m": 1, "slicing": {"smoothing_fraction": 0}}],
            r"^models\.a\.slicing\.smoothing_fraction: must lie in \(0, 4\], got 0\.0$",
        ),
        (
            [{"name": "a", "omega_m": 1, "slicing": {"stride": 2}}],
            r"^models\.a\.slicing\.stride: unknown key \(known: smoothing_fraction, thickness\)$",
        ),
    ],
)
def test_bad_tags_views_and_slicing_give_one_line_errors(tables, message):
    with pytest.raises(BullseyeError) as info:
        parse_models(tables)
    assert "\n" not in str(info.value) and re.search(message, str(info.value)), str(info.value)


def test_models_built_in_code_are_validated_like_parsed_ones():
    from bullseye.study.models import validate_models

    high = Model("high", 1.0)
    with pytest.raises(BullseyeError, match=r"^models\.b\.tag\.radius: only the gaussian"):
        validate_models((high, Model("b", tag=Tag(high, radius=1.0))))
    with pytest.raises(BullseyeError, match=r"^models\.b\.tag\.kernel: 'box' is not one of"):
        validate_models((high, Model("b", tag=Tag(high, kernel="box"))))
    with pytest.raises(BullseyeError, match=r"^models\.v\.view_of: 'low' is not a model of this"):
        validate_models((high, Model("v", view_of=Model("low", 0.34))))
    with pytest.raises(BullseyeError, match=r"^models\.high\.slicing\.thickness: must be positive"):
        validate_models((Model("high", 1.0, slicing=Slicing(thickness=0)),))


def test_cli_tagging_options_agree_with_the_config_tag():
    # `bullseye bias --tagging K --smoothing-radius R` is the study's tag {kernel = K,
    # radius = R}: the same kernels, the same default (cic), the same default radius.
    import argparse

    from bullseye.cli.bias import add_tagging_arguments
    from bullseye.fields.bias import PAPER_TAGGING_RADIUS, TAGGING_KERNELS

    parser = argparse.ArgumentParser()
    add_tagging_arguments(parser)
    actions = {a.dest: a for a in parser._actions}
    assert tuple(actions["tagging"].choices) == TAGGING_KERNELS
    assert actions["tagging"].default == Tag(Model("high")).kernel == "cic"
    assert actions["smoothing_radius"].default is None  # None: PAPER_TAGGING_RADIUS
    assert Tag(Model("high"), kernel="gaussian").radius == PAPER_TAGGING_RADIUS


def test_camb_planck18_model_takes_the_tables_flat_planck_background():
    (model,) = parse_models([{"name": "lcdm", "omega_m": 0.3, "spectrum": "camb_planck18"}])
    cosmology = model.cosmology()
    assert cosmology.spectrum == "camb_planck18"
    assert (cosmology.h, cosmology.n_s, cosmology.omega_k) == (0.6766, 0.9665, 0.0)
    # written back with everything it used, it reads back equal (same task keys)
    (again,) = parse_models([model.to_dict()])
    assert again == model


@pytest.mark.parametrize(
    "extra, words",
    [
        ({"gamma": 0.2}, "only the bbks spectrum has a shape"),
        ({"spectrum_file": "p.txt"}, "camb_planck18 spectrum reads no file"),
        ({"h": 0.7}, "tabulated at h = 0.6766"),
    ],
)
def test_camb_planck18_model_refuses_what_the_table_lacks(extra, words):
    item = {"name": "lcdm", "omega_m": 0.3, "spectrum": "camb_planck18", **extra}
    with pytest.raises(BullseyeError, match=words):
        validate_models(parse_models([item]))
