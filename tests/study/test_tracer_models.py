"""Models of tracers of a registered kind (``[models.tracers]``): parsing with one-line
errors, task keys that name the kind and its parameters, halos shared per snapshot and
finder, and the old ``tag`` form's keys unchanged (shipped presets and examples)."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.study import config as cfg
from bullseye.study import pipeline
from bullseye.study.tracer_models import Tracers
from bullseye.tracers import registry
from bullseye.tracers.kind import TracerKind

ROOT = Path(__file__).parents[2]
TINY = cfg.preset("tiny")
HIGH = {"name": "high", "omega_m": 1.0}


def _plan(*models, base=TINY):
    config = cfg.from_dict({"models": [HIGH, *models]}, base=base)
    return config, pipeline.plan(config)


#: Stages added after the digests were made (their tasks are new; the others' keys stand).
NEW_STAGES = ("multipoles",)


def _digest(tasks):
    keys = {name: task.key for name, task in tasks.items() if task.kind not in NEW_STAGES}
    return hashlib.sha256(json.dumps(keys, sort_keys=True).encode()).hexdigest()


def test_the_old_form_keeps_every_task_key_of_the_shipped_presets_and_examples():
    # Digests of every (task name, key) of each plan, made with the code before the
    # tracer kinds (commit d694edc): equal digests mean no run directory reruns. quick's
    # was remade once, on purpose, when its low model became flat (issue 24).
    want = json.loads((Path(__file__).parent / "data" / "task_key_digests.json").read_text())
    got = {f"preset:{name}": _digest(pipeline.plan(cfg.preset(name))) for name in cfg.PRESETS}
    for name in want:
        if name.startswith("examples/"):
            got[name] = _digest(pipeline.plan(cfg.load(ROOT / name)))
    assert got == want


def test_a_tracers_table_fills_the_kinds_defaults_and_reads_back_equal(tmp_path):
    table = {"of": "high", "kind": "lagrangian", "nu": 0.5, "number_density": 0.01}
    config, tasks = _plan({"name": "tags", "tracers": table})
    model = config.model("tags")
    assert model.source == "tracers" and model.particles.name == "high"
    assert model.tracers.parameters == {"nu": 0.5, "kernel": "cic", "radius": None}
    assert model.tracers.number_density == 0.01
    path = tmp_path / "c.toml"
    path.write_text(cfg.to_toml(config))
    assert cfg.load(path) == config
    task = tasks["tracers/tags/r0"]
    assert task.inputs == ("simulate/high/r0",) and task.output == "tracers/tags_r0.h5"
    assert task.params["kind"] == "lagrangian" and task.params["number_density"] == 0.01
    assert tasks["slices/tags/r0"].inputs == ("tracers/tags/r0",)
    assert tasks["points/tags"].inputs == ("tracers/tags/r0",)
    assert "bias/tags/r0" not in tasks


def test_the_kind_its_parameters_and_the_density_enter_the_key():
    base = {"of": "high", "kind": "particles", "number_density": 0.01}
    key = _plan({"name": "p", "tracers": base})[1]["tracers/p/r0"].key
    denser = _plan({"name": "p", "tracers": {**base, "number_density": 0.02}})[1]
    assert denser["tracers/p/r0"].key != key
    assert denser["slices/p/r0"].key != _plan({"name": "p", "tracers": base})[1]["slices/p/r0"].key
    tags = _plan({"name": "p", "tracers": {**base, "kind": "lagrangian"}})[1]
    assert tags["tracers/p/r0"].key != key
    nu = _plan({"name": "p", "tracers": {**base, "kind": "lagrangian", "nu": 0.5}})[1]
    assert nu["tracers/p/r0"].key != tags["tracers/p/r0"].key
    # two models of one kind draw with different seeds
    _, both = _plan({"name": "p", "tracers": base}, {"name": "q", "tracers": base})
    assert both["tracers/p/r0"].params["seed"] != both["tracers/q/r0"].params["seed"]


def test_a_kind_with_halos_reads_one_halo_task_per_snapshot_and_finder(monkeypatch):
    kind = TracerKind(
        "toy", None, {"linking_length": 0.2, "scale": 1.0}, selects=False, needs_halos=True,
        halo_parameters=("linking_length",),
    )  # fmt: skip
    monkeypatch.setitem(registry.KINDS, "toy", kind)
    config, tasks = _plan(
        {"name": "a", "tracers": {"of": "high", "kind": "toy", "scale": 1.0}},
        {"name": "b", "tracers": {"of": "high", "kind": "toy", "scale": 2.0}},
        {"name": "c", "tracers": {"of": "high", "kind": "toy", "linking_length": 0.15}},
    )
    halos = [t for t in tasks.values() if t.kind == "halos"]
    names = ["halos/high/linking_length0.2/r0", "halos/high/linking_length0.15/r0"]
    assert [t.name for t in halos] == names
    assert halos[0].params == {"linking_length": 0.2, "realization": 0}
    assert tasks["tracers/a/r0"].inputs[1] == tasks["tracers/b/r0"].inputs[1]
    assert tasks["tracers/c/r0"].inputs[1] != tasks["tracers/a/r0"].inputs[1]
    assert list(tasks).index(halos[0].name) < list(tasks).index("tracers/a/r0")


@pytest.mark.parametrize("table, message", [
    ({"of": "high"}, r"tracers\.kind: a tracers table needs one"),
    ({"of": "high", "kind": "galaxies"}, "'galaxies' is not one of lagrangian"),
    ({"of": "nobody", "kind": "particles"}, "'nobody' is not a model with particles"),
    ({"of": "high", "kind": "particles", "nu": 1.0}, "nu: not a parameter of the particles"),
    ({"of": "high", "kind": "lagrangian", "nu": "one"}, "nu: expected a number"),
    ({"of": "high", "kind": "particles", "number_density": -1.0}, "must be positive"),
    ({"of": "high", "kind": "density", "target_bias": 1.8}, "only the lagrangian kind"),
    ({"of": "high", "kind": "lagrangian", "nu": 1, "target_bias": 1.8}, "not both"),
])  # fmt: skip
def test_a_bad_tracers_table_is_one_line_naming_the_key(table, message):
    with pytest.raises(BullseyeError, match=message) as info:
        _plan({"name": "t", "tracers": table})
    assert "\n" not in str(info.value) and "models.t.tracers" in str(info.value)


def test_the_old_tag_translates_to_the_lagrangian_kind():
    config, _ = _plan({"name": "hb", "tag": {"of": "high", "nu": 0.5, "kernel": "gaussian"}})
    spec = Tracers.from_tag(config.model("hb").tag)
    assert spec.kind == "lagrangian" and spec.number_density is None
    assert spec.parameters == {"nu": 0.5, "kernel": "gaussian", "radius": 2.0 / 3.0}


@pytest.mark.slow
def test_a_study_of_drawn_tracers_runs_and_slices_the_tracers(tmp_path):
    from bullseye.study import tables
    from bullseye.tracers import read_tracers

    n_g = 0.05  # (h/Mpc)^3: 13107 of the tiny box's 48^3 = 110592 particles
    config, _ = _plan(
        {"name": "sparse", "tracers": {"of": "high", "kind": "particles", "number_density": n_g}},
        {"name": "tags", "tracers": {"of": "high", "kind": "lagrangian", "number_density": n_g}},
    )
    manifest = pipeline.run(config, tmp_path / "run", quiet=True)
    assert manifest["stages"]["tracers"]["ran"] == 2
    for name in ("sparse", "tags"):
        drawn = read_tracers(tmp_path / "run" / f"tracers/{name}_r0.h5")
        assert drawn.n_tracers == round(n_g * 64.0**3)
    rows = tables.read_csv(tmp_path / "run" / "slice_results.csv")
    assert {r["model"] for r in rows} == {"high", "sparse", "tags"}
    # each draw's b in its record, as the estimator's summaries read it: the nu = 1 tags
    # are biased (b about 1.7, docs/fields.md); a random subsample of all particles keeps
    # b = 1 (its sampling scatter at 13107 tracers measured at a few per cent)
    from bullseye.inference.summaries import _bias_of
    from bullseye.study import rundir

    tasks = pipeline.plan(config)
    record = rundir.read_record(rundir.record_path(tmp_path / "run" / "tracers/tags_r0.h5"))
    assert record["result"]["b_sigma8"] > 1.3
    assert _bias_of(tmp_path / "run", tasks, config.model("tags"), 0) == (
        record["result"]["b_sigma8"],
        1.0,
    )
    b_sparse, _ = _bias_of(tmp_path / "run", tasks, config.model("sparse"), 0)
    assert 0.85 < b_sparse < 1.15
    again = pipeline.run(config, tmp_path / "run", quiet=True)
    assert again["stages"]["tracers"]["ran"] == 0  # resumed: every draw is kept
    assert np.isfinite([float(r["void_ratio"]) for r in rows if r["model"] == "tags"]).any()
    # the estimator's Kaiser beta reads the drawn tracers, not the parent's particles,
    # and takes their Poisson noise off
    from bullseye.inference.kaiser import box_kaiser_beta, study_multipole_tasks

    task = tasks[study_multipole_tasks(config, tasks)[("tags", 0)]]
    assert task.inputs == ("tracers/tags/r0", "simulate/high/r0")  # the draw and its parent
    beta = box_kaiser_beta(tmp_path / "run" / "tracers/tags_r0.h5", axes=("z",))
    assert beta["n_tracers"] == round(n_g * 64.0**3) and beta["shot_noise_subtracted"]
    # the multipoles stage: the draw's b_cross against its parent's matter, as biased as
    # its b_sigma8 says (nu = 1 tags), the subsample's near 1
    with np.load(tmp_path / "run" / "multipoles/tags_r0.npz") as f:
        assert f["b_cross"] > 1.3
    with np.load(tmp_path / "run" / "multipoles/sparse_r0.npz") as f:
        assert 0.85 < f["b_cross"] < 1.15


def test_the_docs_tracers_example_reads_as_described():
    import tomllib

    text = (ROOT / "docs" / "config.md").read_text()
    block = text[text.index("**Tracers of a kind**") :]
    block = block[block.index("```toml") + len("```toml") : block.index("```\n", 10)]
    models = tomllib.loads(block)["models"]
    if "hod" not in registry.KINDS:  # until the halos branch is merged
        models = [m for m in models if m["tracers"]["kind"] != "hod"]
    config, tasks = _plan(*models)
    sparse = config.model("sparse_tags").tracers
    assert sparse.target_bias == 1.8 and sparse.number_density == 0.01
    assert tasks["tracers/sparse_tags/r0"].params["target_bias"] == 1.8


@pytest.mark.slow
def test_hod_models_share_one_cached_halo_task_per_snapshot_and_resume(tmp_path, monkeypatch):
    # The hod kind on stand-ins of the halos branch's modules (tests/tracers/_fake_halos.py):
    # the plumbing of the halos and tracers stages, not the physics of either.
    from bullseye.tracers import read_tracers
    from tracers._fake_halos import install_fake_halo_modules

    calls = {}
    install_fake_halo_modules(monkeypatch, n_halos=60, galaxies_per_halo=4, calls=calls)
    hod = {"of": "high", "kind": "hod", "log_m_min": 12.0}
    config, tasks = _plan(
        {"name": "gal_a", "tracers": hod},
        {"name": "gal_b", "tracers": {**hod, "alpha": 1.2}},
    )
    assert [t.name for t in tasks.values() if t.kind == "halos"] == [
        "halos/high/linking_length0.2_min_members20/r0"
    ]
    manifest = pipeline.run(config, tmp_path / "run", quiet=True)
    assert manifest["stages"]["halos"]["ran"] == 1 and len(calls["find"]) == 1
    assert manifest["stages"]["tracers"]["ran"] == 2
    a = read_tracers(tmp_path / "run" / "tracers/gal_a_r0.h5")
    assert a.provenance["kind"] == "hod" and a.provenance["n_halos"] == 60
    again = pipeline.run(config, tmp_path / "run", quiet=True)
    assert again["stages"]["halos"]["ran"] == 0 and again["stages"]["tracers"]["ran"] == 0
    assert len(calls["find"]) == 1  # the catalogue was read back, not found again
