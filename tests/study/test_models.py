import re

import pytest

from bullseye import BullseyeError
from bullseye.study import legacy
from bullseye.study.models import (
    Model,
    Tag,
    derive_seed,
    paired,
    parse_comparisons,
    parse_models,
    provenance,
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
    assert biased.to_dict() == {"name": "open_biased", "tag": {"of": "open", "target_bias": 1.8}}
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
            [{"name": "a", "omega_m": 1}, {"name": "b", "tag": {"of": "a", "kernel": "gauss"}}],
            r"^models\.b\.tag\.kernel: unknown key",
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
