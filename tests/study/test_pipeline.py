import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye._io import atomic_path
from bullseye.study import config as cfg
from bullseye.study import models, pipeline, rundir, stages
from bullseye.study.executor import ProcessExecutor
from bullseye.study.tasks import Task, input_file, producer

TINY = cfg.preset("tiny")


# Fake task functions: deterministic, fast, and slow enough (SLEEP) to be killed mid-run.
SLEEP = float(os.environ.get("BULLSEYE_TEST_SLEEP", "0"))


def _fake(task, inputs, out):
    time.sleep(SLEEP)
    seed = int.from_bytes(bytes.fromhex(task.key[:8]), "little")
    data = np.random.default_rng(seed).normal(size=16)
    names = np.array([Path(i).name for i in inputs], dtype=str)
    if isinstance(out, dict):  # a task with several files writes each atomically
        for part, path in out.items():
            with atomic_path(path) as tmp:
                stages.savez(tmp, data=data, part=np.array(part), inputs=names)
    else:
        stages.savez(out, data=data, inputs=names)
    if task.kind == "bias":
        return {"tagged_fraction": 0.2, "nu": 1.0, "b_sigma8": 1.8, "b_power": 1.7}
    return {"first": float(data[0])}


FAKE = dict.fromkeys(pipeline.STAGES, _fake)


class _Interrupted(Exception):
    """Stands for a run stopped inside a task."""


def run_fake(out, config=TINY, executor=None):
    return pipeline.run(config, out, executor=executor, quiet=True, functions=FAKE, collect=False)


def outputs_of(out):
    """name -> bytes of every task output (not records, logs or manifest)."""
    return {
        str(p.relative_to(out)): p.read_bytes()
        for p in Path(out).rglob("*")
        if p.is_file() and p.suffix in (".h5", ".npz")
    }


def test_plan_covers_the_study_with_distinct_content_keys():
    tasks = pipeline.plan(TINY)
    kinds = [t.kind for t in tasks.values()]
    # 1 realization: 2 runs, 1 bias, 3 point maps, one slices task per model (one read of
    # its snapshot for 2 spaces x 3 axes), and the statistics of each of the 18 sets.
    assert kinds.count("simulate") == 2 and kinds.count("bias") == 1
    assert kinds.count("points") == 3
    assert kinds.count("slices") == 3 and kinds.count("statistics") == 18
    assert kinds.count("multipoles") == 3  # one per model's tracers: high, high_biased, low
    assert tasks["multipoles/high_biased/r0"].inputs == ("simulate/high/r0", "bias/high_biased/r0")
    assert len({t.key for t in tasks.values()}) == len(tasks)
    files = [t.output for t in tasks.values()]
    files += [f for t in tasks.values() for f in t.files.values()]
    assert len(set(files)) == len(files) == len(tasks) + 18
    seeds = {t.params["simulation"]["seed"] for t in tasks.values() if t.kind == "simulate"}
    assert len(seeds) == 2  # distinct seeds per model
    biased = tasks["slices/high_biased/r0"]
    assert biased.inputs == ("simulate/high/r0", "bias/high_biased/r0")
    assert biased.files["redshift/y"] == "slices/high_biased_redshift_y_r0.h5"
    statistics = tasks["statistics/high_biased/redshift/y/r0"]
    assert statistics.inputs == ("slices/high_biased/r0:redshift/y",)
    assert input_file(tasks, statistics.inputs[0]) == biased.files["redshift/y"]
    # Every set of a slices task has its own statistics, whose key is distinct per set.
    read = {ref for t in tasks.values() if t.kind == "statistics" for ref in t.inputs}
    assert read == {f"{n}:{part}" for n, t in tasks.items() for part in t.files}
    # Stages come in data-flow order and inputs always precede their users.
    order = list(tasks)
    assert all(
        order.index(producer(i)[0]) < order.index(n) for n, t in tasks.items() for i in t.inputs
    )


def test_keys_follow_inputs_and_parameters():
    base = pipeline.plan(TINY)
    nu = pipeline.plan(cfg.from_dict({"statistics": {"nu": 1.5}}, base=TINY))
    assert nu["simulate/high/r0"].key == base["simulate/high/r0"].key
    assert nu["bias/high_biased/r0"].key != base["bias/high_biased/r0"].key
    assert nu["slices/high_biased/r0"].key != base["slices/high_biased/r0"].key
    assert nu["slices/high/r0"].key == base["slices/high/r0"].key
    assert nu["statistics/high/real/x/r0"].key == base["statistics/high/real/x/r0"].key
    steps = pipeline.plan(
        dataclasses.replace(TINY, simulation=dataclasses.replace(TINY.simulation, steps=9))
    )
    assert steps["statistics/low/real/x/r0"].key != base["statistics/low/real/x/r0"].key
    more = pipeline.plan(dataclasses.replace(TINY, realizations=2))
    assert more["simulate/low/r0"].key == base["simulate/low/r0"].key  # earlier boxes kept
    shared = pipeline.plan(cfg.from_dict({"share_seeds": True}, base=TINY))
    s = {t.params["simulation"]["seed"] for t in shared.values() if t.kind == "simulate"}
    assert len(s) == 1


def test_rerun_skips_finished_tasks_and_redoes_changed_ones(tmp_path):
    out = tmp_path / "run"
    first = run_fake(out)
    assert all(v["ran"] == v["tasks"] for v in first["stages"].values())
    files = outputs_of(out)
    record = json.loads((out / "snapshots/high_r0.h5.done").read_text())
    assert record["key"] == pipeline.plan(TINY)["simulate/high/r0"].key
    second = run_fake(out)
    assert all(v["ran"] == 0 for v in second["stages"].values())
    assert outputs_of(out) == files
    # A damaged record (or a missing output) is redone, and only that task.
    (out / "bias/high_biased_r0.npz.done").write_text("{")
    (out / "slices/low_real_x_r0.h5").unlink()
    third = run_fake(out)
    assert third["stages"]["bias"]["ran"] == 1 and third["stages"]["slices"]["ran"] == 1
    assert third["stages"]["simulate"]["ran"] == 0
    assert outputs_of(out) == files
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["outputs"]["slices/high_biased_real_x_r0.h5"]["made_from"] == [
        "snapshots/high_r0.h5",
        "bias/high_biased_r0.npz",
    ]
    assert manifest["outputs"]["statistics/high_real_y_r0.npz"]["made_from"] == [
        "slices/high_real_y_r0.h5"
    ]
    assert set(manifest["seeds"]) == {"simulate/high/r0", "simulate/low/r0"}
    assert manifest["versions"]["numpy"] == np.__version__
    assert "simulate: 2 of 2 tasks to run" in (out / "run.log").read_text()
    assert (out / "config.toml").exists() and cfg.load(out / "config.toml") == TINY


def test_removed_intermediates_stay_removed_unless_a_needed_task_reads_them(tmp_path):
    """remake_intermediates=False: snapshots and slices deleted after the statistics are
    not remade; a lost statistics file remakes exactly the chain that feeds it."""
    out = tmp_path / "run"
    run_fake(out)
    statistics = {p: p.read_bytes() for p in (out / "statistics").glob("*.npz")}
    for folder in ("snapshots", "slices"):
        for path in (out / folder).iterdir():
            path.unlink()

    def lean():
        return pipeline.run(
            TINY, out, quiet=True, functions=FAKE, collect=False, remake_intermediates=False
        )

    first = lean()
    assert all(v["ran"] == 0 for v in first["stages"].values())
    assert not any((out / "snapshots").iterdir()) and not any((out / "slices").iterdir())
    assert "simulate: 2 removed intermediates not remade" in (out / "run.log").read_text()
    (out / "statistics/low_real_x_r0.npz").unlink()
    second = lean()
    ran = {stage: v["ran"] for stage, v in second["stages"].items()}
    assert ran == {
        "simulate": 1, "bias": 0, "points": 0, "slices": 1, "statistics": 1, "multipoles": 0
    }  # fmt: skip
    assert sorted(p.name for p in (out / "snapshots").glob("*.h5")) == ["low_r0.h5"]
    assert {p: p.read_bytes() for p in (out / "statistics").glob("*.npz")} == statistics
    # the default remakes them all; a collecting run must
    assert run_fake(out)["stages"]["simulate"]["ran"] == 1
    with pytest.raises(BullseyeError, match="collect remakes them"):
        pipeline.run(TINY, out, quiet=True, functions=FAKE, remake_intermediates=False)


def test_a_new_stage_does_not_remake_removed_intermediates(tmp_path):
    """A run directory of before the multipoles stage, its snapshots deleted: a lean rerun
    adds the multipoles only of the boxes whose inputs are at hand."""
    out = tmp_path / "run"
    run_fake(out)
    for path in (out / "multipoles").iterdir():
        path.unlink()
    for path in (out / "snapshots").glob("high_r0.h5*"):
        path.unlink()
    for path in (out / "slices").iterdir():
        path.unlink()
    lean = pipeline.run(
        TINY, out, quiet=True, functions=FAKE, collect=False, remake_intermediates=False
    )
    ran = {stage: v["ran"] for stage, v in lean["stages"].items()}
    assert ran == {
        "simulate": 0, "bias": 0, "points": 0, "slices": 0, "statistics": 0, "multipoles": 1
    }  # fmt: skip
    assert sorted(p.name for p in (out / "multipoles").glob("*.npz")) == ["low_r0.npz"]
    assert not (out / "snapshots/high_r0.h5").exists()


def _fake_interrupted_after_two_files(task, inputs, out):
    _fake(task, inputs, dict(list(out.items())[:2]))
    raise _Interrupted


def test_task_stopped_under_another_config_is_redone_when_the_first_comes_back(tmp_path):
    # A run of another config rewrites two files of a finished slices task, then stops. Its
    # old record must not vouch for them when the first config is run again.
    out = tmp_path / "run"
    run_fake(out)
    files = outputs_of(out)
    other = dataclasses.replace(
        TINY, slices=dataclasses.replace(TINY.slices, smoothing_fraction=0.25)
    )
    functions = {**FAKE, "slices": _fake_interrupted_after_two_files}
    with pytest.raises(_Interrupted):
        pipeline.run(other, out, quiet=True, functions=functions, collect=False)
    assert outputs_of(out) != files  # the other config's bytes are there now
    again = run_fake(out)
    assert again["stages"]["slices"]["ran"] == 1 and again["stages"]["statistics"]["ran"] == 0
    assert outputs_of(out) == files


def test_stale_temporaries_of_dead_writers_are_removed(tmp_path):
    out = tmp_path / "run"
    (out / "snapshots").mkdir(parents=True)
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = out / "snapshots" / f".high_r0.h5.{dead}.tmp"
    stale.write_bytes(b"half")
    mine = out / "snapshots" / f".other.h5.{os.getpid()}.tmp"
    mine.write_bytes(b"live")
    run_fake(out)
    assert not stale.exists() and mine.exists()


def test_bad_out_dirs_write_nothing(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(BullseyeError, match="not a directory"):
        run_fake(blocker)
    with pytest.raises(BullseyeError, match="cannot create"):
        run_fake(blocker / "sub" / "run")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user who can write anywhere")
        with pytest.raises(BullseyeError, match="cannot create"):
            run_fake(locked / "run")
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o700)


def test_unwritable_out_dir_is_one_line_even_for_root(capsys):
    # /proc refuses new entries to every user, root included (permission bits say writable).
    from bullseye.cli import main

    if not Path("/proc/self").exists():
        pytest.skip("no /proc")
    with pytest.raises(BullseyeError, match="--out: cannot write in /proc/bullseye-run"):
        run_fake("/proc/bullseye-run")
    assert main(["run", "--preset", "tiny", "--out", "/proc/bullseye-run", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot write" in err


def test_process_pool_gives_the_same_outputs(tmp_path):
    run_fake(tmp_path / "inline")
    with ProcessExecutor(2, threads=1) as ex:
        run_fake(tmp_path / "pool", executor=ex)
    assert outputs_of(tmp_path / "inline") == outputs_of(tmp_path / "pool")


_CHILD = """
import sys
sys.path.insert(0, {tests!r})
import test_pipeline
test_pipeline.run_fake({out!r})
"""


def test_kill_9_at_any_point_then_rerun_gives_the_same_outputs(tmp_path):
    reference = tmp_path / "reference"
    run_fake(reference)
    expected = outputs_of(reference)
    out = tmp_path / "killed"
    code = _CHILD.format(tests=str(Path(__file__).parent), out=str(out))
    env = {**os.environ, "BULLSEYE_TEST_SLEEP": "0.05"}
    for stop_after in (5, 20):  # kill once early and once later, mid-task
        child = subprocess.Popen([sys.executable, "-c", code], env=env)
        deadline = time.monotonic() + 60
        while len(list(out.rglob("*.done"))) < stop_after and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.02)
        child.send_signal(signal.SIGKILL)
        child.wait()
    done_before = len(list(out.rglob("*.done")))
    assert 0 < done_before < len(pipeline.plan(TINY))  # it really stopped mid-run
    run_fake(out)
    assert outputs_of(out) == expected
    assert not list(out.rglob(".*.tmp"))


# --- the real science code on the tiny preset ---------------------------------------------
#
# The tiny preset (48^3 particles in 64 Mpc/h, the paper's 1.333 Mpc/h cell, 8 PM steps, every
# 2nd plane: 72 slices per model and space) runs through every real task once (module fixture);
# the tests below compare other ways of running it against that reference.


def science_outputs(out):
    """name -> bytes of the results: task outputs, the per-slice table and the tables."""
    out = Path(out)
    files = {
        str(p.relative_to(out)): p.read_bytes()
        for p in out.rglob("*")
        if p.is_file()
        and not p.name.startswith(".")
        and (p.suffix in (".h5", ".npz") or p.parent.name == "tables")
    }
    results = out / "slice_results.csv"
    if results.exists():
        files["slice_results.csv"] = results.read_bytes()
    return files


def statistics_outputs(out):
    return {k: v for k, v in science_outputs(out).items() if k.startswith("statistics/")}


# tiny_run: the session fixture of tests/conftest.py


def _header(path):
    with open(path, newline="") as f:
        return f.readline().rstrip("\r\n").split(",")


def test_tiny_preset_writes_the_table_contracts(tiny_run):
    from bullseye.study import tables

    out, manifest = tiny_run
    for name, columns in (
        ("wilcoxon", tables.WILCOXON_COLUMNS),
        ("path_ratio_medians", tables.PATH_RATIO_COLUMNS),
        ("percolation", tables.PERCOLATION_COLUMNS),
        ("bias", tables.BIAS_COLUMNS),
    ):
        assert _header(out / "tables" / f"{name}.csv") == list(columns)
        assert (out / "tables" / f"{name}.md").read_text().count("\n|") > 1
        assert "\\begin{tabular}" in (out / "tables" / f"{name}.tex").read_text()
    # Issue 4 item 3: the column names asked for, literally.
    assert _header(out / "tables/wilcoxon.csv") == (
        "table,statistic,unit,comparison,model_a,space_a,model_b,space_b,phi,p_value,p_floor,"
        "p_t,verdict,p_value_paper,p_value_paper_is_upper_bound,n_a,n_b".split(",")
    )
    rows = tables.read_csv(out / "tables/wilcoxon.csv")
    keys = {
        (int(r["table"]), r["statistic"], r["model_a"], r["space_a"], r["model_b"], r["space_b"])
        for r in rows
    }
    assert set(tables.PAPER_P_VALUES) <= keys  # Tables 1-3 and the K-S checks of the text
    for r in rows:
        assert r["table"] in ("1", "2", "3")
        assert r["statistic"] in (
            "wilcoxon",
            "ks",
            "signed_rank",
            "rank_sum_realizations",
            "sign_flip_realizations",
        )
        assert {r["model_a"], r["model_b"]} <= {"high", "high_biased", "low"}
        assert {r["space_a"], r["space_b"]} <= {"real", "redshift"}
        assert 0 <= float(r["p_value"]) <= 1
        if r["unit"] == "realizations":  # one realization: 1 a side, floor 1/2, no verdict
            assert int(r["n_a"]) == int(r["n_b"]) == 1 and float(r["p_floor"]) == 0.5
            assert r["verdict"] == "no verdict (one realization)" and r["p_value_paper"] == ""
            continue
        assert r["unit"] == "slices" and r["p_floor"] == r["p_t"] == r["verdict"] == ""
        assert int(r["n_a"]) == int(r["n_b"]) == 72  # every slice has a void path (2N rule)
        paper = tables.PAPER_P_VALUES.get(
            (
                int(r["table"]),
                r["statistic"],
                r["model_a"],
                r["space_a"],
                r["model_b"],
                r["space_b"],
            )
        )
        if paper is None:
            assert r["p_value_paper"] == r["p_value_paper_is_upper_bound"] == ""
        else:
            assert float(r["p_value_paper"]) == paper[0]
            assert r["p_value_paper_is_upper_bound"] == ("true" if paper[1] else "false")
        assert (r["phi"] == "0.1") == (r["table"] == "1")
    medians = tables.read_csv(out / "tables/path_ratio_medians.csv")
    assert {(r["space"], r["model"], r["kind"]) for r in medians} == {
        (s, m, k)
        for s in ("real", "redshift")
        for m in ("high", "high_biased", "low")
        for k in ("void", "structure")
    }
    for r in medians:
        assert float(r["lo68"]) <= float(r["median"]) <= float(r["hi68"])
        assert float(r["median_error"]) > 0 and r["error_realizations"] == ""
        assert r["error_method"] == "none" and r["m_realizations"] == "1"
        assert 0 < int(r["n_slices"]) <= 72
        assert r["kind"] == "structure" or int(r["n_slices"]) == 72
    percolation = tables.read_csv(out / "tables/percolation.csv")
    assert len(percolation) == 6
    for r in percolation:
        assert 0 < float(r["median_phi_l"]) <= 1 and 0 < float(r["median_phi_t"]) <= 1
        assert int(r["n_slices"]) == 72
    (bias,) = tables.read_csv(out / "tables/bias.csv")
    # Tagging nu = 1 sigma of the (Gaussian) linear field tags P(> 1 sigma) = 15.9% of
    # 110592 particles (binomial error 0.1%); tagging peaks makes b > 1.
    assert abs(float(bias["tagged_fraction"]) - 0.1587) < 0.01
    assert float(bias["b_sigma8"]) > 1.2 and float(bias["b_power"]) > 1.2
    # The per-slice table: model x space x axis x slice x filling factor rows.
    results = tables.read_csv(out / "slice_results.csv")
    assert len(results) == 3 * 2 * 3 * 24 * len(TINY.statistics.filling_factors)
    assert list(results[0])[:5] == ["model", "space", "realization", "axis", "slice"]
    # The run directory around them.
    assert (out / "report.html").stat().st_size > 10000
    assert cfg.load(out / "config.toml") == TINY
    # every stage the tiny study has tasks in (it has no halos or drawn tracers)
    planned = {t.kind for t in pipeline.plan(TINY).values()}
    assert set(manifest["stages"]) == {*planned, "tables, figures"}
    assert planned == set(pipeline.STAGES) - {"halos", "tracers"}
    assert "done in" in (out / "run.log").read_text()
    assert len(list((out / "figures").glob("*.png"))) == len(list((out / "figures").glob("*.pdf")))
    # Figs. 2-5, the delta_phi histograms and the bias-sensitivity figure
    assert len(list((out / "figures").glob("*.png"))) == 6


def test_tiny_preset_comes_out_in_the_papers_direction(tiny_run):
    from bullseye.study import tables

    out, _ = tiny_run
    medians = {
        (r["space"], r["model"], float(r["phi"])): r
        for r in tables.read_csv(out / "tables/path_ratio_medians.csv")
        if r["kind"] == "void"
    }

    def value(space, model, phi):
        r = medians[(space, model, phi)]
        # One realization: no realization-level error, so the paper's interval / sqrt(n),
        # which is optimistic (slices of one box are correlated).
        return float(r["median"]), float(r["median_error"])

    for model in ("high", "high_biased", "low"):
        # Redshift space, low phi: voids are longer along the line of sight (the Bull's Eye
        # infall). Measured for seed 0 at phi = 0.05: 3.6 (low) to 11.5 (high) of those
        # errors above 1 (with the block bootstrap's larger error, over seeds 0-2: 3.3 to
        # 11.5); asserted: 2 errors.
        median, error = value("redshift", model, 0.05)
        assert median - 1 > 2 * error, (model, median, error)
        # Real space: no preferred direction. Measured within 0.7 errors of 1 at these phi
        # for seed 0 (within 1.6 block-bootstrap errors over seeds 0-2); asserted: 3 errors.
        for phi in (0.05, 0.1, 0.15):
            median, error = value("real", model, phi)
            assert abs(median - 1) < 3 * error, (model, phi, median, error)
    # Table 1's direction: the high-Omega ratio is the larger (paper: P < 1e-7 on 576 slices;
    # here 72 slices, measured P = 1e-5).
    tests = {
        (int(r["table"]), r["statistic"], r["model_a"], r["model_b"]): float(r["p_value"])
        for r in tables.read_csv(out / "tables/wilcoxon.csv")
    }
    assert tests[(1, "wilcoxon", "high", "low")] < 1e-3
    assert tests[(1, "wilcoxon", "high_biased", "low")] < 1e-2


def _bullseye(*args):
    return [sys.executable, "-m", "bullseye", *args]


def _kill_when(child, ready, timeout=120):
    """SIGKILL ``child`` as soon as ``ready()`` is true; False if it finished first."""
    deadline = time.monotonic() + timeout
    while not ready() and child.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    if child.poll() is not None:
        return False
    child.send_signal(signal.SIGKILL)
    child.wait()
    return True


def test_real_run_killed_at_three_points_resumes_to_the_same_results(tiny_run, tmp_path):
    reference, _ = tiny_run
    out = tmp_path / "killed"
    command = _bullseye("run", "--preset", "tiny", "--out", str(out), "--quiet")
    n_tasks = len(pipeline.plan(TINY))

    def done():
        return len(list(out.rglob("*.done")))

    # Mid-simulation (the first box written, the second being run), mid-slices (the first
    # set of the second model's slices task written, usually before the task's index), and
    # while the tables and figures are being written (every task done, no report yet).
    for ready in (
        lambda: done() >= 1,
        lambda: (out / "slices/high_biased_real_x_r0.h5").exists(),
        lambda: (out / "tables" / "wilcoxon.csv").exists(),
    ):
        child = subprocess.Popen(command, stderr=subprocess.DEVNULL)
        assert _kill_when(child, ready), "the run finished before it could be killed"
        assert not (out / "report.html").exists()
    assert done() == n_tasks  # the last kill came after every task
    finished = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert finished.returncode == 0, finished.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert all(stage["ran"] == 0 for name, stage in manifest["stages"].items() if "ran" in stage)
    assert science_outputs(out) == science_outputs(reference)
    assert not list(out.rglob(".*.tmp"))


@pytest.mark.slow
def test_soak_five_kills_with_two_workers_leave_nothing_running(tiny_run, tmp_path):
    # Issue 23, benchmarks/soak_kill.py's short form: 5 SIGKILLs of `bullseye run --workers 2`
    # at seeded random times in its first 20 s (the tiny run takes 30-130 s on 2 cores), each
    # resumed. No process of a killed run may outlive it by 3 s (the workers get SIGKILL from
    # the kernel at once: 0.1-0.4 s measured on a loaded machine), and the resumed run's
    # tables and per-slice table are byte for byte the uninterrupted run's.
    sys.path.insert(0, str(Path(__file__).parents[2] / "benchmarks"))
    from soak_kill import soak

    reference, _ = tiny_run
    result = soak(
        "tiny", kills=5, workers=2, out=tmp_path / "soak", seed=23, earliest=1.0, latest=20.0,
        grace=3.0, reference=reference, say=lambda line: None,
    )  # fmt: skip
    assert result["kills"] == 5
    assert result["survivors"] == []
    assert result["identical"], result["differing"]
    assert not list((tmp_path / "soak").rglob(".*.tmp"))


def test_slices_task_writes_what_separate_slice_ensemble_calls_write(tiny_run, tmp_path):
    # One slices task per model reads its snapshot once and shares the real-space mesh
    # (slices.slice_ensembles); its files must be byte for byte those of the per-(space,
    # axis) route it replaced: slice_ensemble then write_slices for each set.
    from bullseye.fields.slices import slice_ensemble, write_slices
    from bullseye.snapshots.format import read_snapshot

    reference, manifest = tiny_run
    tasks = pipeline.plan(TINY)
    sl = TINY.slices
    compared = 0
    for name, task in tasks.items():
        if task.kind != "slices":
            continue
        snapshot = read_snapshot(reference / tasks[task.inputs[0]].output)
        tags = None
        if len(task.inputs) > 1:
            with np.load(reference / tasks[task.inputs[1]].output) as f:
                tags = f["tags"]
        index = json.loads((reference / task.output).read_text())
        assert index["task"] == name and index["files"] == task.files
        for part, path in task.files.items():
            space, axis = part.split("/")
            alone = slice_ensemble(
                snapshot,
                space,
                axis,
                tags=tags,
                stride=sl.stride,
                thickness=sl.thickness,
                cell_size=sl.cell_size,
                smoothing_fraction=sl.smoothing_fraction,
            )
            write_slices(tmp_path / "alone.h5", alone)
            assert (reference / path).read_bytes() == (tmp_path / "alone.h5").read_bytes(), path
            assert index["result"]["n_slices"][part] == alone.n_slices == 24
            assert manifest["outputs"][path]["made_from"] == [tasks[i].output for i in task.inputs]
            compared += 1
    assert compared == 18


def test_point_maps_equal_mapping_every_particle_then_cutting_the_slab(tiny_run):
    # The points task maps to redshift space only the particles of the slab (picked by
    # their real z, which a line of sight along x leaves alone); its twin maps them all
    # and cuts afterwards, as Fig. 2 is defined. Same points, bit for bit.
    from bullseye.fields.mesh import mesh_size, space_positions
    from bullseye.snapshots.format import read_snapshot

    reference, _ = tiny_run
    tasks = pipeline.plan(TINY)
    for name, task in tasks.items():
        if task.kind != "points":
            continue
        snapshot = read_snapshot(reference / tasks[task.inputs[0]].output)
        position = np.asarray(space_positions(snapshot, "redshift", "x"), dtype=np.float64)
        if len(task.inputs) > 1:
            with np.load(reference / tasks[task.inputs[1]].output) as f:
                position = position[f["tags"]]
        box = float(snapshot.box_size)
        cell = box / mesh_size(snapshot, task.params["cell_size"])
        slab = position[position[:, 2] < cell][:, :2]
        wanted = int(round(task.params["number_density"] * box * box * cell))
        assert len(slab) > wanted > 100  # a real subsample of a well-filled slab
        rng = np.random.default_rng(task.params["seed"])
        slab = slab[np.sort(rng.choice(len(slab), wanted, replace=False))]
        with np.load(reference / task.output) as f:
            assert np.array_equal(f["position"], slab.astype(np.float32)), name
            assert float(f["cell_size"]) == cell and float(f["box_size"]) == box


def _slices_interrupted_after_two_files(task, inputs, files):
    """The real slices task writing only its first two files, then interrupted."""
    first_two = dict(list(files.items())[:2])
    stages.TASK_FUNCTIONS["slices"](task, inputs, files)
    for part, path in files.items():
        if part not in first_two:
            os.unlink(path)
    raise _Interrupted


def test_slices_task_interrupted_between_its_files_is_redone_whole(tiny_run, tmp_path):
    # A slices task stopped after some of its files (no index, no record) is not done: the
    # rerun redoes it whole, and only it, and ends with the uninterrupted run's bytes.
    import shutil

    reference, _ = tiny_run
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    task = pipeline.plan(TINY)["slices/low/r0"]
    for path in (task.output, f"{task.output}.done", *task.files.values()):
        (out / path).unlink()
    functions = {**stages.TASK_FUNCTIONS, "slices": _slices_interrupted_after_two_files}
    with pytest.raises(_Interrupted):
        pipeline.run(TINY, out, quiet=True, functions=functions, collect=False)
    written = [part for part, path in task.files.items() if (out / path).exists()]
    assert written == list(task.files)[:2] and not (out / task.output).exists()
    assert not rundir.is_done(out, task)
    manifest = pipeline.run(TINY, out, quiet=True, collect=False)
    ran = {name: stage["ran"] for name, stage in manifest["stages"].items()}
    assert ran == {
        "simulate": 0, "bias": 0, "points": 0, "slices": 1, "statistics": 0, "multipoles": 0
    }  # fmt: skip
    assert science_outputs(out) == science_outputs(reference)


def test_worker_processes_give_the_same_results(tiny_run, tmp_path):
    # Two processes of one thread each, against the reference run inline with every core:
    # the results do not depend on how the work is shared out.
    reference, _ = tiny_run
    with ProcessExecutor(2, threads=1) as executor:
        pipeline.run(TINY, tmp_path / "pool", executor=executor, quiet=True, collect=False)
    got = science_outputs(tmp_path / "pool")
    want = {k: v for k, v in science_outputs(reference).items() if k in got}
    assert set(got) == {k for k in want if not k.startswith("tables")} and got == want


def _slices_but_die_once(marker, task, inputs, files):
    """The real slices task, except that the first call kills its own worker (SIGKILL)."""
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))  # one worker wins
    except FileExistsError:
        return stages.TASK_FUNCTIONS["slices"](task, inputs, files)
    os.kill(os.getpid(), signal.SIGKILL)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_results_after_a_worker_dies(tiny_run, tmp_path):
    pytest.importorskip("distributed")
    import functools

    from bullseye.study.executor import DaskExecutor

    reference, _ = tiny_run
    marker = tmp_path / "died"
    functions = {
        **stages.TASK_FUNCTIONS,
        "slices": functools.partial(_slices_but_die_once, str(marker)),
    }
    with DaskExecutor(local_workers=2) as executor:
        assert "127.0.0.1" in executor.description
        pipeline.run(
            TINY,
            tmp_path / "dask",
            executor=executor,
            quiet=True,
            functions=functions,
            collect=False,
        )
    assert marker.exists()  # a worker really died, and its task was redone
    got = science_outputs(tmp_path / "dask")
    assert set(got) == {k for k in science_outputs(reference) if k.endswith((".h5", ".npz"))}
    assert got == {k: science_outputs(reference)[k] for k in got}


def test_run_on_existing_snapshots_reproduces_the_simulated_run(tiny_run, tmp_path, capsys):
    # The reference run's own snapshots, given back as files: the same particles give the
    # same slices, statistics and tables, byte for byte (issue 5 item 2).
    from bullseye.cli import main

    reference, _ = tiny_run
    out = tmp_path / "from-files"
    high, low = reference / "snapshots/high_r0.h5", reference / "snapshots/low_r0.h5"
    argv = ["run", "--preset", "tiny", "--snapshots", f"high={high}", f"low={low}"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert "simulate" not in manifest["stages"] and manifest["stages"]["bias"]["ran"] == 1
    got, want = science_outputs(out), science_outputs(reference)
    assert not any(k.startswith("snapshots/") for k in got)  # the user's files are used
    assert {k: v for k, v in want.items() if not k.startswith("snapshots/")} == got
    # An unmatched pattern is a one-line error, and nothing is written.
    assert main([*argv[:4], f"high={tmp_path}/none*.h5", "--out", str(tmp_path / "x")]) == 2
    assert "no file matches" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_run_on_an_imported_gadget_snapshot(tiny_run, tmp_path):
    # The low run written as a Gadget-2 file (positions Mpc/h, velocities u = v / sqrt(a) at
    # a = 1, ids from 1, tests/_writers.py), imported with `bullseye import`, then run with
    # the native high snapshot: the low model's statistics equal the reference's exactly,
    # since every float32 value survives the round trip unchanged.
    from _writers import gadget2_blocks, gadget2_header, write_gadget2
    from bullseye import read_snapshot
    from bullseye.cli import main

    reference, _ = tiny_run
    snap = read_snapshot(reference / "snapshots/low_r0.h5", load_initial_conditions=False)
    assert snap.scale_factor == 1.0
    n = len(snap.id)
    head = gadget2_header(
        [0, n, 0, 0, 0, 0],
        [0, n, 0, 0, 0, 0],
        [0, 1.0, 0, 0, 0, 0],
        snap.scale_factor,
        snap.box_size,
        snap.omega_m,
        snap.omega_lambda,
        snap.h,
        1,
    )
    gadget = tmp_path / "low_000"
    write_gadget2(gadget, head, gadget2_blocks(snap.position, snap.velocity, snap.id + 1))
    imported = tmp_path / "low.h5"
    assert main(["import", str(gadget), "--output", str(imported), "--length-unit", "Mpc/h"]) == 0
    out = tmp_path / "run"
    high = reference / "snapshots/high_r0.h5"
    argv = ["run", "--preset", "tiny", "--snapshots", f"high={high}", f"low={imported}"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    got, want = statistics_outputs(out), statistics_outputs(reference)
    assert set(got) == set(want) and got == want
    # A high model without initial conditions cannot be tagged: no biased model then.
    tasks = pipeline.plan(cfg.with_overrides(TINY, snapshots=[f"high={imported}"]))
    assert not any(t.kind == "bias" for t in tasks.values())
    assert {t.params["model"] for t in tasks.values() if t.kind == "slices"} == {"high"}
    # The same in [[models]] form; a comparison that names the missing model is an error.
    models = [{"name": "gadget", "snapshots": str(imported)}]
    models.append({"name": "gadget_biased", "tag": {"of": "gadget"}})
    compare = {"statistic": "delta_phi", "model_a": "gadget", "model_b": "gadget_biased"}
    config = cfg.from_dict({"models": models}, base=TINY)
    assert {t.params["model"] for t in pipeline.plan(config).values() if "model" in t.params} == {
        "gadget"
    }
    config = cfg.from_dict({"models": models, "comparisons": [compare]}, base=TINY)
    with pytest.raises(BullseyeError, match="'gadget_biased' has no particles to compare"):
        pipeline.plan(config)


def test_bias_task_with_a_target_bias_tags_at_the_nu_that_gives_it(tiny_run, tmp_path):
    # statistics.target_bias replaces nu by the root of b(nu) = target on each realization.
    from bullseye.fields.bias import measure_bias, tag_particles
    from bullseye.snapshots.format import read_snapshot

    reference, _ = tiny_run
    snapshot_path = str(reference / "snapshots/high_r0.h5")
    params = {"nu": 1.0, "target_bias": 1.6, "kernel": "cic", "radius": None}
    task = Task("bias", "bias/high_biased/r0", "bias/high_biased_r0.npz", params, key="k")
    record = rundir.execute_task(tmp_path, task, [snapshot_path])
    measured = record["result"]
    assert measured["nu"] != 1.0
    # Brent's root to 1e-3 in nu; b changes by ~0.3 per unit nu here, so b is within 0.01.
    assert measured["b_sigma8"] == pytest.approx(1.6, abs=0.01)
    snapshot = read_snapshot(snapshot_path)
    tags = tag_particles(snapshot, nu=measured["nu"], kernel="cic")  # the task's kernel
    with np.load(tmp_path / "bias/high_biased_r0.npz") as f:
        assert np.array_equal(f["tags"], tags)
    k_max = measured["k_max_h_mpc"]
    assert measure_bias(snapshot, tags, k_max=k_max)["b_sigma8"] == measured["b_sigma8"]


def test_target_bias_is_validated():
    with pytest.raises(BullseyeError, match="statistics.target_bias"):
        cfg.from_dict({"statistics": {"target_bias": 0.5}})


# --- a study is a list of models (issue 12) ------------------------------------------------

EXAMPLES = Path(__file__).parents[2] / "examples"


def test_omega_grid_example_plans_seven_simulations_and_21_taggings_per_realization():
    grid = cfg.load(EXAMPLES / "omega_grid.toml")
    assert len(grid.models) == 28 and grid.realizations == 3
    simulated = [m for m in grid.models if m.source == "simulate"]
    assert [m.omega_m for m in simulated] == [0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0]
    assert all(m.omega_lambda == 0 for m in simulated)  # open
    for config, realizations in ((grid, 3), (cfg.with_overrides(grid, realizations=1), 1)):
        tasks = pipeline.plan(config)  # planned, not run
        kinds = [t.kind for t in tasks.values()]
        assert kinds.count("simulate") == 7 * realizations
        assert kinds.count("bias") == 21 * realizations
        assert kinds.count("points") == 28
        assert kinds.count("slices") == 28 * realizations
        assert kinds.count("statistics") == 28 * realizations * 6
        # One seed group: every model's realization r starts from the same phases.
        seeds = {
            (t.params["simulation"]["seed"], t.name.rsplit("/", 1)[1])
            for t in tasks.values()
            if t.kind == "simulate"
        }
        assert len(seeds) == realizations and len({s for s, _ in seeds}) == realizations
        bias = tasks["bias/om030_nu15/r0"]
        assert bias.inputs == ("simulate/om030/r0",) and bias.params["nu"] == 1.5
        assert len({t.key for t in tasks.values()}) == len(tasks)
        for a in grid.models:  # tagged subsets and common phases: every pair is paired
            assert all(models.paired(a, b) for b in grid.models)


def test_two_tagged_copies_of_one_run_are_two_bias_tasks_on_its_snapshot():
    config = cfg.from_dict(
        {
            "models": [
                {"name": "high", "omega_m": 1.0},
                {"name": "high_b15", "tag": {"of": "high", "target_bias": 1.5}},
                {"name": "high_b18", "tag": {"of": "high", "target_bias": 1.8}},
            ]
        },
        base=TINY,
    )
    tasks = pipeline.plan(config)
    b15, b18 = tasks["bias/high_b15/r0"], tasks["bias/high_b18/r0"]
    assert b15.inputs == b18.inputs == ("simulate/high/r0",)
    assert b15.key != b18.key and b15.output == "bias/high_b15_r0.npz"
    assert tasks["slices/high_b18/r0"].inputs == ("simulate/high/r0", "bias/high_b18/r0")
    assert [t.kind for t in tasks.values()].count("simulate") == 1


@pytest.mark.slow
def test_four_model_example_runs_end_to_end_and_leaves_the_papers_three_alone(tiny_run, tmp_path):
    # The docs' example (docs/config.md = examples/four_models.toml) at the tiny preset's size.
    import tomllib

    from bullseye.snapshots.format import read_snapshot
    from bullseye.study import tables

    data = tomllib.loads((EXAMPLES / "four_models.toml").read_text())
    data["preset"] = "tiny"
    config = cfg.from_dict(data, base_dir=EXAMPLES)
    out = tmp_path / "four"
    manifest = pipeline.run(config, out, quiet=True)
    assert cfg.load(out / "config.toml") == config
    assert manifest["stages"]["simulate"]["ran"] == 3 and manifest["stages"]["bias"]["ran"] == 1
    results = tables.read_csv(out / "slice_results.csv")
    assert {r["model"] for r in results} == {"high", "high_biased", "low", "low_flat"}
    # Open and flat low models share their initial phases (seed group "low"): the same
    # linear field, different particles at a = 1 (the growth differs).
    low = read_snapshot(out / "snapshots/low_r0.h5")
    flat = read_snapshot(out / "snapshots/low_flat_r0.h5")
    assert manifest["seeds"]["simulate/low/r0"] == manifest["seeds"]["simulate/low_flat/r0"]
    assert np.array_equal(low.delta_linear, flat.delta_linear)
    assert (low.omega_lambda, flat.omega_lambda) == (0.0, 0.66)
    assert not np.array_equal(low.position, flat.position)
    # Adding a model changes no other: the paper's three come out as in the tiny preset.
    reference, _ = tiny_run
    got, want = statistics_outputs(out), statistics_outputs(reference)
    assert {k: v for k, v in got.items() if "low_flat" not in k} == want
    rows = tables.read_csv(out / "tables/wilcoxon.csv")
    assert any({r["model_a"], r["model_b"]} == {"low", "low_flat"} for r in rows)
    assert (out / "report.html").exists()


def test_the_tiny_run_states_the_bias_verdict_of_its_own_setting(tiny_run):
    """One realization: the paper-style numbers, carried to b = 1.8, and no verdict."""
    from bullseye.study import tables

    out, _ = tiny_run
    (v,) = [r for r in tables.read_csv(out / "tables/bias_verdicts.csv") if r["scope"] == "kernel"]
    assert v["verdict"] == "no verdict (one realization)" and v["kernel"] == "cic"
    (b,) = [float(r["b_sigma8"]) for r in tables.read_csv(out / "tables/bias.csv")]
    shift = [
        float(r["shift"])
        for r in tables.read_csv(out / "tables/bias_sensitivity.csv")
        if r["comparison"] == "biased_minus_unbiased"
        and r["statistic"] == "void_ratio"
        and float(r["phi"]) == 0.1
    ]
    # one tagged point: the line through (1, 0) and (b, shift), carried to b = 1.8
    assert float(v["shift_at_b"]) == pytest.approx(shift[0] * 0.8 / (b - 1), rel=1e-9)
    assert v["extrapolated"] == ("true" if b < 1.8 else "false")
    slope = float(v["slope"])
    assert float(v["delta_omega_m"]) == pytest.approx(float(v["shift_at_b"]) / slope, rel=1e-9)
    assert (out / "figures/bias_sensitivity.png").stat().st_size > 0
    assert "Does bias change the answer?" in (out / "report.html").read_text()


def test_rerun_with_nothing_to_do_keeps_the_tables_figures_and_report(tiny_run, tmp_path):
    """Issue 24: the tables, figures and report are a task with a key (study.collect): a
    rerun with the same key and every output present rewrites none of them, while a lost
    figure (or a changed key) remakes them all, to the same bytes."""
    import shutil

    from bullseye.study import collect

    reference, first = tiny_run
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    report = (out / "report.html").read_bytes()
    figures = sorted((out / "figures").glob("*.png"))
    stamps = {p: p.stat().st_mtime_ns for p in [out / "report.html", *figures]}
    record = json.loads((out / collect.COLLECT_RECORD).read_text())
    assert record["key"] == collect.collect_key(TINY, pipeline.plan(TINY))
    again = pipeline.run(TINY, out, quiet=True)
    assert again["stages"]["tables, figures"] == {"seconds": 0.0, "up_to_date": True}
    assert not first["stages"]["tables, figures"]["up_to_date"]
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps  # nothing rewritten
    # The manifest still lists every collected output with what it was made from.
    collected = {k: v for k, v in first["outputs"].items() if "task" not in v}
    assert collected and {k: again["outputs"][k] for k in collected} == collected
    figures[0].unlink()
    # ``ahead`` comes after the tasks and before the figures (the estimate samples beside
    # them), ``then`` after the report
    order = []
    hooks = {
        hook: lambda d, hook=hook: order.append((hook, figures[0].exists()))
        for hook in ("ahead", "then")
    }
    remade = pipeline.run(TINY, out, quiet=True, **hooks)
    assert order == [("ahead", False), ("then", True)]
    assert not remade["stages"]["tables, figures"]["up_to_date"]
    assert all(v["ran"] == 0 for k, v in remade["stages"].items() if k in pipeline.STAGES)
    assert figures[0].exists() and science_outputs(out) == science_outputs(reference)
    assert (out / "report.html").stat().st_mtime_ns != stamps[out / "report.html"]
    assert (out / "report.html").read_bytes().count(b"<img") == report.count(b"<img")
    # The key follows what the report shows (the study's name) and every task's key.
    renamed = dataclasses.replace(TINY, name="renamed")
    other = dataclasses.replace(TINY, seed=TINY.seed + 1)
    keys = {collect.collect_key(c, pipeline.plan(c)) for c in (TINY, renamed, other)}
    assert len(keys) == 3
