"""The plan of a study with views, per-model slicing and tagging kernels (issue 13), and a
small study with a view run end to end."""

import json

import numpy as np
import pytest

from bullseye.study import config as cfg
from bullseye.study import models, pipeline, tables

TINY = cfg.preset("tiny")

#: The tiny preset's three models, a view of the tagged one at thickness 2 and a view of that
#: view at smoothing fraction 1 (a view of the root, sliced at its own settings only).
VIEW_MODELS = [
    {"name": "high", "omega_m": 1.0},
    {"name": "high_biased", "tag": {"of": "high", "nu": 1.0}},
    {"name": "low", "omega_m": 0.34},
    {"name": "biased_thick", "view_of": "high_biased", "slicing": {"thickness": 2}},
    {"name": "biased_smooth", "view_of": "biased_thick", "slicing": {"smoothing_fraction": 1.0}},
]


def _plan(model_tables, base=TINY):
    config = cfg.from_dict({"models": model_tables}, base=base)
    return config, pipeline.plan(config)


def test_a_view_adds_slices_and_statistics_on_its_parents_outputs_and_nothing_else():
    config, tasks = _plan(VIEW_MODELS)
    kinds = [t.kind for t in tasks.values()]
    # No simulation, tagging or point map of their own: 2 runs, 1 bias, 3 point maps.
    assert kinds.count("simulate") == 2 and kinds.count("bias") == 1
    assert kinds.count("points") == 3 and "points/biased_thick" not in tasks
    assert kinds.count("slices") == 5 and kinds.count("statistics") == 5 * 6
    for view in ("biased_thick", "biased_smooth"):
        slices = tasks[f"slices/{view}/r0"]
        assert slices.inputs == ("simulate/high/r0", "bias/high_biased/r0")
        assert slices.params["model"] == view
        assert slices.files["redshift/z"] == f"slices/{view}_redshift_z_r0.h5"
    thick, smooth = tasks["slices/biased_thick/r0"], tasks["slices/biased_smooth/r0"]
    assert (thick.params["thickness"], thick.params["smoothing_fraction"]) == (2, 0.5)
    assert (smooth.params["thickness"], smooth.params["smoothing_fraction"]) == (1, 1.0)
    assert len({t.key for t in tasks.values()}) == len(tasks)
    # The models they show are planned exactly as without them.
    _, alone = _plan(VIEW_MODELS[:3])
    assert {n: t.key for n, t in tasks.items() if n in alone} == {
        n: t.key for n, t in alone.items()
    }
    # Paired with the model shown (the same particles), so tested pair by pair too.
    thick_model = config.model("biased_thick")
    assert models.paired(thick_model, config.model("high_biased"))
    assert models.paired(thick_model, config.model("high"))
    assert not models.paired(thick_model, config.model("low"))


def test_a_models_own_slicing_changes_only_its_slices_and_statistics():
    base_tables = [{"name": "high", "omega_m": 1.0}, {"name": "low", "omega_m": 0.34}]
    _, base = _plan(base_tables)
    thick_tables = [base_tables[0], {**base_tables[1], "slicing": {"thickness": 2}}]
    _, thick = _plan(thick_tables)
    changed = {n for n in base if base[n].key != thick[n].key}
    assert changed == {n for n in base if n.startswith(("slices/low/", "statistics/low/"))}
    assert thick["slices/low/r0"].params["thickness"] == 2
    assert thick["slices/high/r0"].params["thickness"] == TINY.slices.thickness == 1
    # The study's value, given as the model's own: the same tasks (the params are equal).
    _, same = _plan([base_tables[0], {**base_tables[1], "slicing": {"thickness": 1}}])
    assert {n: t.key for n, t in same.items()} == {n: t.key for n, t in base.items()}


def test_the_bias_task_carries_the_tags_kernel_and_radius():
    tagged = [
        {"name": "high", "omega_m": 1.0},
        {"name": "b_cic", "tag": {"of": "high"}},
        {"name": "b_grid", "tag": {"of": "high", "kernel": "grid"}},
        {"name": "b_gauss", "tag": {"of": "high", "kernel": "gaussian"}},
        {"name": "b_wide", "tag": {"of": "high", "kernel": "gaussian", "radius": 2.0}},
    ]
    _, tasks = _plan(tagged)
    params = {n: tasks[f"bias/{n}/r0"].params for n in ("b_cic", "b_grid", "b_gauss", "b_wide")}
    assert [(p["kernel"], p["radius"]) for p in params.values()] == [
        ("cic", None),
        ("grid", None),
        ("gaussian", 2.0 / 3.0),
        ("gaussian", 2.0),
    ]
    assert len({tasks[f"bias/{n}/r0"].key for n in params}) == 4
    # The presets' high_biased tags with cic now (SCIENCE.md sec. 2).
    preset = pipeline.plan(TINY)["bias/high_biased/r0"].params
    assert (preset["kernel"], preset["radius"]) == ("cic", None)


def test_a_view_of_a_model_left_out_is_left_out_with_it(tmp_path, caplog):
    # Snapshot files without ic/delta_linear have no tagged model, and so no view of one.
    import h5py

    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as f:
        f.attrs["box_size"] = 64.0
    files = [
        {"name": "sim", "snapshots": str(path)},
        {"name": "sim_biased", "tag": {"of": "sim"}},
        {"name": "sim_thick", "view_of": "sim_biased", "slicing": {"thickness": 2}},
        {"name": "sim_view", "view_of": "sim", "slicing": {"thickness": 2}},
    ]
    with caplog.at_level("WARNING", logger="bullseye.run"):
        _, tasks = _plan(files)
    sliced = {t.params["model"] for t in tasks.values() if t.kind == "slices"}
    assert sliced == {"sim", "sim_view"}
    assert tasks["slices/sim_view/r0"].inputs == ("snapshot/sim/r0",)
    assert "sim_thick is left out: no sim_biased model to view" in caplog.text


#: A study small enough to run in seconds: 24^3 particles in 32 Mpc/h (the paper's 1.333 Mpc/h
#: cell), 4 PM steps, every 4th plane; the paper's high model, its cic-tagged subset, and a
#: view of that subset at 2 cells' thickness.
SMALL = {
    "realizations": 1,
    "simulation": {"n_side": 24, "box_size": 32.0, "steps": 4},
    "slices": {"stride": 4},
    "statistics": {"path_stride": 2},
    "models": [
        {"name": "high", "omega_m": 1.0},
        {"name": "high_biased", "tag": {"of": "high", "nu": 1.0}},
        {"name": "biased_thick", "view_of": "high_biased", "slicing": {"thickness": 2}},
    ],
}


@pytest.mark.slow
def test_a_small_study_with_a_view_at_thickness_2_runs_end_to_end(tmp_path):
    from bullseye.fields.slices import slice_ensembles, write_slices
    from bullseye.snapshots.format import read_snapshot

    config = cfg.from_dict(SMALL, base=TINY)
    out = tmp_path / "run"
    manifest = pipeline.run(config, out, quiet=True)
    assert cfg.load(out / "config.toml") == config
    ran = {stage: manifest["stages"][stage]["ran"] for stage in ("simulate", "bias", "slices")}
    assert ran == {"simulate": 1, "bias": 1, "slices": 3}
    # The view's slices are those of the shown model's particles and tags at 2 cells: the
    # same files as slicing them directly.
    snapshot = read_snapshot(out / "snapshots/high_r0.h5")
    with np.load(out / "bias/high_biased_r0.npz") as f:
        tags = f["tags"]
        measured = json.loads(str(f["measured"]))
    assert measured["kernel"] == "cic" and "radius_mpc_h" not in measured
    sl = config.slices
    sets = slice_ensembles(
        snapshot, sl.spaces, sl.axes, tags=tags, stride=4, thickness=2, cell_size=sl.cell_size
    )
    for (space, axis), sliceset in sets.items():
        write_slices(tmp_path / "direct.h5", sliceset)
        view = out / f"slices/biased_thick_{space}_{axis}_r0.h5"
        assert view.read_bytes() == (tmp_path / "direct.h5").read_bytes(), (space, axis)
    assert sliceset.thickness == 2
    results = tables.read_csv(out / "slice_results.csv")
    assert {r["model"] for r in results} == {"high", "high_biased", "biased_thick"}
    # The view against the model it shows is paired: its signed-rank rows are there.
    rows = tables.read_csv(out / "tables/wilcoxon.csv")
    pair = [r for r in rows if {r["model_a"], r["model_b"]} == {"high_biased", "biased_thick"}]
    assert pair and any(r["statistic"] == "signed_rank" for r in pair)
    # One bias table: the view is not a tagging of its own.
    assert sorted(p.name for p in (out / "tables").glob("bias*.csv")) == ["bias.csv"]
    assert not (out / "figures/data/points_biased_thick.npz").exists()


def test_a_release_reruns_only_the_stages_whose_numbers_changed(monkeypatch):
    """Task keys hold each stage's numbers version (bullseye._numerics), not the package
    version: a new release keeps every key; bumping one stage rekeys it and what reads it."""
    from bullseye import _numerics
    from bullseye.study import tasks as tasks_module

    tables = VIEW_MODELS[:3]
    _, before = _plan(tables)
    monkeypatch.setattr("bullseye._version.__version__", "99.0.0")
    _, release = _plan(tables)
    assert {n: t.key for n, t in release.items()} == {n: t.key for n, t in before.items()}
    monkeypatch.setitem(_numerics.STAGE_VERSIONS, "bias", "99.0.0")
    assert tasks_module.stage_version("bias") == "99.0.0"
    _, bumped = _plan(tables)
    changed = {n for n in before if before[n].key != bumped[n].key}
    # The tags, and the point map, slices, statistics and multipoles made from them; nothing
    # else.
    made_from_tags = ("bias/", "points/high_biased", "slices/high_biased/", "statistics/high_")
    made_from_tags += ("multipoles/high_biased/",)
    assert changed == {n for n in before if n.startswith(made_from_tags)}


def test_slicing_rule_keeps_the_keys_of_dense_tracers_and_thickens_sparse_ones(monkeypatch):
    """The slices tasks take the slicing rule (fields.slicing_rule) at a model's stated tracer
    density: at densities above its dense limit (the presets' particles, 0.42 (h/Mpc)^3, and
    the paper's, 2) every task key is the one without a density; at galaxy densities the
    slices are thicker (a real number of cells) and smoothed more."""
    from bullseye.fields.slicing_rule import slicing_rule
    from bullseye.study import tasks as tasks_module

    config, before = _plan(VIEW_MODELS)
    for density in (0.42, 2.0):
        monkeypatch.setattr(tasks_module, "tracer_density", lambda c, m, n=density: n)
        dense = pipeline.plan(config)
        assert {n: t.key for n, t in dense.items()} == {n: t.key for n, t in before.items()}
    monkeypatch.setattr(tasks_module, "tracer_density", lambda c, m: 1e-3)
    sparse = pipeline.plan(config)
    rule = slicing_rule(1e-3, config.cell_size)
    for model in ("high", "biased_thick"):  # thickness 1 and 2 cells: both below the rule's
        params = sparse[f"slices/{model}/r0"].params
        assert params["thickness"] * config.cell_size == pytest.approx(rule.thickness, rel=1e-12)
        assert params["extra_smoothing"] == rule.extra_smoothing > 0
    assert sparse["simulate/high/r0"].key == before["simulate/high/r0"].key
    assert sparse["slices/high/r0"].key != before["slices/high/r0"].key
