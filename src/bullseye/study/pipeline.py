"""Running a study: its tasks stage by stage, then its tables, figures and report.

A run directory (docs/outputs.md) holds the resolved ``config.toml``, a
``manifest.json``, ``run.log``, the tasks' outputs (``snapshots/``, ``bias/``,
``slices/``, ``statistics/``, ``figures/data/``), the per-slice table
``slice_results.csv``, and ``tables/``, ``figures/``, ``report.html``.

The tasks and their keys come from :func:`bullseye.study.tasks.plan`, their bodies
from :mod:`bullseye.study.stages`; records, resuming and the manifest are
:mod:`bullseye.study.rundir`'s, the tables and figures :mod:`bullseye.study.collect`'s.
Stages run in order (simulate, bias, points, slices, statistics, multipoles), each stage's tasks
in parallel through an :mod:`bullseye.study.executor`; the tables, figures and
report are then rebuilt from the task outputs in this process (they take seconds).

With ``remake_intermediates=False`` a task that is not done is skipped when every task
that reads it is done: snapshots, tags and slices deleted (to save disk) once the
statistics are measured stay deleted, and the run resumes without remaking them. Task
keys chain through their inputs' keys, not their files, so a statistics record stays
valid without its slices. The tables and figures read slices, so a run that collects
them remakes every intermediate.
"""

import json
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from .._errors import BullseyeError
from .._io import atomic_path
from . import config as config_module
from . import rundir
from .collect import (
    collect_key,
    collect_outputs,
    collected_record,
    remove_collected_record,
    write_collected_record,
)
from .kernels import compile_note, start_compile_ahead, wait_for_kernels
from .rundir import check_out_dir
from .tasks import STAGES, plan, producer

__all__ = ["STAGES", "check_out_dir", "collect_outputs", "plan", "run"]

log = rundir.log


def _say(message, quiet):
    log.info(message)
    if not quiet:
        print(message, file=sys.stderr, flush=True)


#: Stages newer than run directories whose intermediates were deleted: a task of theirs is
#: needed only where its inputs are at hand (done, or remade anyway), so that such a
#: directory is not re-simulated for them (the Kaiser beta reads the old cache there).
LATE_STAGES = ("multipoles",)


def needed_tasks(out_dir, tasks, done=None):
    """Names of the unfinished tasks that must run for every final output to exist.

    A task is needed when it is not done and either nothing reads it (a final output:
    statistics, point maps) or a task that is needed reads it; a task of the
    :data:`LATE_STAGES` only when its inputs are done or needed. Walked in reverse stage
    order, so a consumer is decided before its inputs. ``done`` (name -> bool) is the
    tasks' :func:`~bullseye.study.rundir.is_done`, checked here when not given.
    """
    if done is None:
        done = {name: rundir.is_done(out_dir, t) for name, t in tasks.items()}
    readers = {name: [] for name in tasks}
    for name, t in tasks.items():
        for reference in t.inputs:
            readers[producer(reference)[0]].append(name)
    needed = set()
    for stage in reversed(STAGES):
        for name, t in tasks.items():
            if t.kind != stage or done[name] or stage in LATE_STAGES:
                continue
            if not readers[name] or any(r in needed for r in readers[name]):
                needed.add(name)
    for name, t in tasks.items():  # read by nothing: their inputs decide
        if t.kind in LATE_STAGES and not done[name]:
            inputs = [producer(reference)[0] for reference in t.inputs]
            if all(done[i] or i in needed for i in inputs):
                needed.add(name)
    return needed


def _run_stages(out_dir, tasks, executor, functions, quiet, remake_intermediates=True):
    """Run every unfinished task, stage by stage; returns (per-stage timings, records).

    Without ``remake_intermediates``, only the :func:`needed_tasks`. With the real task
    functions and uncompiled kernels, the later stages' kernels compile in a second
    process while the simulations run (:func:`bullseye.study.kernels.start_compile_ahead`).
    """
    ahead = None
    if functions is None:
        pending = {t.kind for t in tasks.values() if not rundir.is_done(out_dir, t)}
        ahead = start_compile_ahead(out_dir / "config.toml", pending)
        if ahead is not None:
            _say("numba: the later stages' kernels compile meanwhile in a second process", quiet)
    try:
        return _run_each_stage(
            out_dir, tasks, executor, functions, quiet, remake_intermediates, ahead
        )
    finally:
        if ahead is not None and ahead.poll() is None:
            ahead.kill()  # a failed or interrupted run; numba renames its cache files whole
        if ahead is not None:
            ahead.wait()


def _run_each_stage(out_dir, tasks, executor, functions, quiet, remake_intermediates, ahead):
    """:func:`_run_stages` once the compile-ahead process (``ahead``, or None) is started;
    each stage after the simulations waits until it has compiled that stage's kernels
    (:func:`bullseye.study.kernels.wait_for_kernels`), so no kernel compiles twice."""
    timings, records = {}, {}
    needed = finished = None
    if not remake_intermediates:  # every record read once, not once per question
        finished = {name: rundir.is_done(out_dir, t) for name, t in tasks.items()}
        needed = needed_tasks(out_dir, tasks, finished)
    for stage in STAGES:
        if needed is None:
            todo = [t for t in tasks.values() if t.kind == stage and not rundir.is_done(out_dir, t)]
        else:
            todo = [t for t in tasks.values() if t.kind == stage and t.name in needed]
            skipped = sum(
                t.kind == stage and not finished[t.name] and t.name not in needed
                for t in tasks.values()
            )
            if skipped:
                _say(f"{stage}: {skipped} removed intermediates not remade (all read)", quiet)
        total = sum(t.kind == stage for t in tasks.values())
        for t in tasks.values():
            if t.kind == stage and t not in todo:
                records[t.name] = rundir.read_record(rundir.record_path(out_dir / t.output))
                # a removed intermediate has no record: the manifest lists it without one
        if not total:
            continue
        t0 = time.perf_counter()
        _say(f"{stage}: {len(todo)} of {total} tasks to run", quiet)
        if todo and ahead is not None and stage != "simulate":
            wait_for_kernels(ahead, stage)
        if todo and (note := compile_note([stage])) is not None:
            _say(note, quiet)  # why a first run's first task is slow
        items = [
            (str(out_dir), t, [rundir.input_path(out_dir, tasks, r) for r in t.inputs], functions)
            for t in todo
        ]
        for done, (i, record) in enumerate(executor.map_unordered(rundir.execute_task, items), 1):
            rundir.write_record(out_dir, todo[i], record)  # here, never in a worker
            records[todo[i].name] = record
            _say(
                f"  [{done}/{len(todo)}] {todo[i].name}: {record['seconds']:.1f} s, "
                f"peak {record['peak_rss_mib']:.0f} MiB",
                quiet,
            )
        timings[stage] = {
            "seconds": round(time.perf_counter() - t0, 2),
            "tasks": total,
            "ran": len(todo),
        }
    return timings, records


def _collect(out_dir, config, tasks, records, manifest, quiet):
    """The per-slice table, tables and figures (:func:`collect_outputs`), or None when an
    earlier run's record of them has this run's key and they all exist (:mod:`.collect`).

    Either way their entries go into the manifest; the collected dict also carries the key.
    """
    key = collect_key(config, tasks)
    previous = collected_record(out_dir, key)
    if previous is not None:
        _say("tables, figures: up to date (report.html kept)", quiet)
        manifest["outputs"].update(previous["outputs"])
        manifest["stages"]["tables, figures"] = {"seconds": 0.0, "up_to_date": True}
        return None
    _say("tables, figures: writing the per-slice table, tables, figures, report", quiet)
    t0 = time.perf_counter()
    remove_collected_record(out_dir)
    collected = collect_outputs(out_dir, config, tasks, records)
    manifest["outputs"].update(collected["outputs"])
    seconds = round(time.perf_counter() - t0, 2)
    manifest["stages"]["tables, figures"] = {"seconds": seconds, "up_to_date": False}
    return {**collected, "key": key}


def _write_manifest_and_report(out_dir, config, manifest, collected, started, records):
    """Finish and write ``manifest.json``, then ``report.html`` when collected."""
    rundir.finish_manifest(manifest, started, records)
    with atomic_path(out_dir / "manifest.json") as tmp:
        Path(tmp).write_text(json.dumps(manifest, indent=1, sort_keys=True))
    if collected is not None:
        from .report import write_report

        write_report(out_dir / "report.html", config, manifest, collected)


def _check_run_arguments(out_dir, collect, remake_intermediates):
    """One-line errors for an unusable out_dir, or collecting without intermediates."""
    if collect and not remake_intermediates:
        raise BullseyeError("run: the tables and figures read slices; collect remakes them")
    check_out_dir(out_dir)


def run(
    config,
    out_dir,
    executor=None,
    quiet=False,
    functions=None,
    collect=True,
    remake_intermediates=True,
    then=None,
    ahead=None,
):
    """Run (or resume) a study into ``out_dir``.

    Parameters
    ----------
    config : RunConfig
        The validated study.
    out_dir : path
        Run directory; created if needed.
    executor : bullseye.study.executor.Executor or None
        Where the tasks run (default: this process).
    quiet : bool
        No progress lines on stderr (the log file gets them all the same).
    functions : dict or None
        Replacement task functions by kind (tests).
    collect : bool
        Build the per-slice table, tables, figures and report at the end.
    remake_intermediates : bool
        False: deleted intermediates all of whose readers are done stay deleted (module
        docstring); only without ``collect``.
    then : callable or None
        Called as ``then(out_dir)`` after the report, with the run directory still
        locked (the CLI's estimate into the report).
    ahead : callable or None
        Called as ``ahead(out_dir)`` once every task is done, before the tables, figures
        and report: work on the tasks' outputs that may run beside them (the CLI starts
        the estimate's sampling there; ``then`` waits for it).

    Returns
    -------
    dict
        The manifest (also written to ``manifest.json``).
    """
    from .executor import InlineExecutor

    executor = executor or InlineExecutor()
    out_dir = Path(out_dir)
    _check_run_arguments(out_dir, collect, remake_intermediates)
    tasks = plan(config)  # may raise for unreadable snapshot files: before writing anything
    rundir.make_out_dir(out_dir)
    with rundir.locked(out_dir):  # a second run on out_dir stops here, naming this one
        manifest = _run_locked(
            config, out_dir, tasks, executor, quiet, functions, collect, remake_intermediates,
            ahead,
        )  # fmt: skip
        if then is not None:
            then(out_dir)
        return manifest


def _run_locked(config, out_dir, tasks, executor, quiet, functions, collect, remake, ahead):
    """:func:`run` once its run directory exists and is locked."""
    rundir.remove_stale_temporaries(out_dir)
    handler = rundir.setup_log(out_dir)
    started = datetime.now(UTC)
    try:
        with atomic_path(out_dir / "config.toml") as tmp:
            Path(tmp).write_text(config_module.to_toml(config))
        _say(
            f"bullseye run {config.name} (config {config.hash()[:12]}) in {out_dir} "
            f"on {executor.description}",
            quiet,
        )
        timings, records = _run_stages(out_dir, tasks, executor, functions, quiet, remake)
        rundir.remove_stale_temporaries(out_dir)  # of workers killed mid-write and replaced
        manifest = rundir.manifest(config, tasks, records, executor, started, timings)
        if ahead is not None:
            ahead(out_dir)
        collected = _collect(out_dir, config, tasks, records, manifest, quiet) if collect else None
        _write_manifest_and_report(out_dir, config, manifest, collected, started, records)
        if collected is not None:  # last: a run stopped before this remakes them
            seconds = manifest["stages"]["tables, figures"]["seconds"]
            write_collected_record(out_dir, collected["key"], collected["outputs"], seconds)
        report = out_dir / "report.html"
        summary = f"done in {manifest['wall_seconds']:.1f} s: " + (
            f"report {report}" if collect else f"outputs in {out_dir}"
        )
        _say(summary, quiet)
        return manifest
    except (BullseyeError, OSError, RuntimeError) as exc:
        if (message := rundir.run_error(exc, out_dir)) is None:
            raise
        raise BullseyeError(message) from None
    finally:
        log.removeHandler(handler)
        handler.close()
