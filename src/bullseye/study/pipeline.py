"""The one place that maps a :class:`~bullseye.study.config.RunConfig` to tasks and runs them.

A run directory (docs/outputs.md) holds the resolved ``config.toml``, a
``manifest.json``, ``run.log``, the tasks' outputs (``snapshots/``, ``bias/``,
``slices/``, ``statistics/``, ``figures/data/``), the per-slice table
``slice_results.csv``, and ``tables/``, ``figures/``, ``report.html``.

Tasks and resuming
------------------
Each :class:`Task` has a key: the sha256 of its kind, its own parameters, the
keys of its inputs and the bullseye version (an imported snapshot's key is the
hash of its bytes). A finished task's output is written atomically and then a
small ``<output>.done`` JSON record of its key. On a rerun a task whose record
matches its key is skipped, so a run killed at any point (kill -9) and started
again redoes only unfinished work, and ends with the same results: every task
is deterministic given its parameters.

A task may write several files (the slices task: one per space and line of
sight of a snapshot, from one read and one real-space mesh). Each is written
atomically, then the task's output, a small JSON index of them, then the
record; a task is done only when its record matches and all its files exist.
Another task reads one of them by naming it ``"task name:part"`` in its inputs.

Stages run in order (simulate, bias, points, slices, statistics), each stage's
tasks in parallel through an :mod:`bullseye.study.executor`; the tables, figures and
report are then rebuilt from the task outputs in this process (they take seconds).
"""

import contextlib
import hashlib
import json
import logging
import os
import platform
import re
import resource
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

import numpy as np

from .._errors import BullseyeError, os_error_message, system_error
from .._io import atomic_path
from .._version import __version__
from . import config as config_module

STAGES = ("simulate", "bias", "points", "slices", "statistics")

#: Number density of L* galaxies for the point maps (paper Fig. 2; SCIENCE.md sec. 7):
#: mean separation 3 Mpc/h, n = 0.037 h^3 / Mpc^3.
LSTAR_DENSITY = 0.037

log = logging.getLogger("bullseye.run")


@dataclass
class Task:
    """One unit of work: its kind, parameters, inputs and output file.

    ``output`` is relative to the run directory, except for imported snapshots
    (kind ``external``), whose output is the user's file itself. ``inputs`` are
    task names, or ``"task name:part"`` for one of the ``files`` of a task that
    writes several. ``files`` maps part -> file (relative to the run directory)
    for such a task; its ``output`` is then the JSON index of them, written last.
    """

    kind: str
    name: str
    output: str
    params: dict = field(default_factory=dict)
    inputs: tuple = ()
    key: str = ""
    files: dict = field(default_factory=dict)


def producer(reference):
    """``(task name, part or None)`` of an input reference (see :class:`Task`)."""
    name, _, part = reference.partition(":")
    return name, part or None


def input_file(tasks, reference):
    """The file an input reference names: relative to the run directory, or the user's."""
    name, part = producer(reference)
    task = tasks[name]
    return task.output if part is None else task.files[part]


def _hash_json(obj):
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def file_hash(path, chunk=1 << 24):
    """sha256 (hex) of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def _cosmology_params(config, run):
    s = config.simulation
    if run == "high":
        omega_m, omega_lambda = s.omega_m_high, 0.0
    else:
        omega_m = s.omega_m_low
        omega_lambda = 1.0 - omega_m if s.flat_low else 0.0
    return {
        "omega_m": omega_m,
        "omega_lambda": omega_lambda,
        "sigma8": s.sigma8,
        "gamma": s.gamma,
    }


def _has_initial_conditions(path):
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return "ic/delta_linear" in f
    except OSError as exc:
        raise BullseyeError(f"{path}: not an HDF5 snapshot ({exc})") from None


def plan(config):
    """All tasks of a study, in stage order, with their keys.

    Returns
    -------
    dict
        Task name -> :class:`Task`.
    """
    tasks = {}

    def add(task):
        task.key = _hash_json(
            {
                "kind": task.kind,
                "params": task.params,
                "inputs": [_input_key(tasks, ref) for ref in task.inputs],
                "version": __version__,
            }
        )
        tasks[task.name] = task

    # Snapshots: simulated, or the user's files.
    sources = {}  # model label -> list of (realization, snapshot task name)
    if config.snapshots:
        for label, paths in config.snapshots:
            for r, path in enumerate(paths):
                name = f"snapshot/{label}/r{r}"
                tasks[name] = Task("external", name, path, {"path": path}, key=file_hash(path))
                sources.setdefault(label, []).append((r, name))
    else:
        s = config.simulation
        for r in range(config.realizations):
            for run in config_module.SIMULATED_RUNS:
                params = {
                    "cosmology": _cosmology_params(config, run),
                    "simulation": {
                        "n_side": s.n_side,
                        "box_size": s.box_size,
                        "seed": config.seed_for(run, r),
                        "a_start": s.a_start,
                        "steps": s.steps,
                        "mesh_factor": s.mesh_factor,
                        "lpt_order": s.lpt_order,
                    },
                }
                name = f"simulate/{run}/r{r}"
                add(Task("simulate", name, f"snapshots/{run}_r{r}.h5", params))
                sources.setdefault(run, []).append((r, name))

    # Bias tagging of the high runs (the biased model is a subset of them).
    biased = []
    for r, snap in sources.get("high", []):
        if tasks[snap].kind == "external" and not _has_initial_conditions(tasks[snap].output):
            continue
        name = f"bias/high/r{r}"
        params = {
            "nu": config.statistics.nu,
            "target_bias": config.statistics.target_bias,
            "realization": r,
        }
        add(Task("bias", name, f"bias/high_r{r}.npz", params, (snap,)))
        biased.append((r, snap, name))
    if config.snapshots and sources.get("high") and len(biased) < len(sources["high"]):
        log.warning("high snapshots without ic/delta_linear: no high_biased model")
        biased = []

    models = {label: [(r, snap, None) for r, snap in runs] for label, runs in sources.items()}
    if biased:
        models = _ordered_models(models, biased)

    # Point maps for Fig. 2: realization 0, redshift space along x, the first plane.
    for model, runs in models.items():
        r, snap, bias = runs[0]
        inputs = (snap,) if bias is None else (snap, bias)
        params = {
            "axis": "x",
            "cell_size": config.slices.cell_size,
            "number_density": LSTAR_DENSITY,
            "seed": 0,
        }
        add(Task("points", f"points/{model}", f"figures/data/points_{model}.npz", params, inputs))

    # Slice sets: one task per model and realization reads its snapshot (and tags) once
    # and writes the sets of every space and line of sight, sharing the real-space mesh
    # (slices.slice_ensembles). Their statistics: one task per set.
    sl, st = config.slices, config.statistics
    for model, runs in models.items():
        for r, snap, bias in runs:
            inputs = (snap,) if bias is None else (snap, bias)
            params = {
                "model": model,
                "realization": r,
                "spaces": list(sl.spaces),
                "axes": list(sl.axes),
                "stride": sl.stride,
                "thickness": sl.thickness,
                "cell_size": sl.cell_size,
                "smoothing_fraction": sl.smoothing_fraction,
            }
            files = {
                f"{space}/{axis}": f"slices/{model}_{space}_{axis}_r{r}.h5"
                for space in sl.spaces
                for axis in sl.axes
            }
            slices = f"slices/{model}/r{r}"
            add(Task("slices", slices, f"slices/{model}_r{r}.json", params, inputs, files=files))
            for space in sl.spaces:
                for axis in sl.axes:
                    stem = f"{model}_{space}_{axis}_r{r}"
                    params = {
                        "model": model,
                        "realization": r,
                        "space": space,
                        "axis": axis,
                        "filling_factors": list(st.filling_factors),
                        "path_stride": st.path_stride,
                    }
                    name = f"statistics/{model}/{space}/{axis}/r{r}"
                    part = f"{slices}:{space}/{axis}"
                    add(Task("statistics", name, f"statistics/{stem}.npz", params, (part,)))
    return tasks


def _input_key(tasks, reference):
    name, part = producer(reference)
    return tasks[name].key if part is None else f"{tasks[name].key}:{part}"


def _ordered_models(models, biased):
    """Insert ``high_biased`` right after ``high``, keeping the config's label order."""
    ordered = {}
    for label, runs in models.items():
        ordered[label] = runs
        if label == "high":
            ordered["high_biased"] = [(r, snap, bias) for r, snap, bias in biased]
    return ordered


# --- running one task (in a worker) ------------------------------------------------


def _record_path(output):
    return Path(f"{output}.done")


def _read_record(path):
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None


def is_done(run_dir, task):
    """True when the task's output and files exist, with a ``.done`` record of its key."""
    if task.kind == "external":
        return True
    output = Path(run_dir) / task.output
    if not (output.exists() and all((Path(run_dir) / f).exists() for f in task.files.values())):
        return False
    record = _read_record(_record_path(output))
    return record is not None and record.get("key") == task.key


def savez(path, **arrays):
    """Write arrays as an uncompressed ``.npz`` whose bytes depend only on the arrays.

    ``np.savez`` stamps each member with the time of writing, so the same results
    written twice differ; here every member carries the zip epoch (1980-01-01).
    The file reads back with ``np.load``. ``path`` is used as given (no ``.npz``
    appended), so a temporary name from :func:`bullseye._io.atomic_path` works.
    """
    import zipfile

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, value in arrays.items():
            member = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with archive.open(member, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)


def _load_snapshot(path, initial_conditions=False):
    from ..snapshots.format import read_snapshot

    return read_snapshot(path, load_initial_conditions=initial_conditions)


def _tags(path):
    with np.load(path) as f:
        return f["tags"]


def _do_simulate(task, inputs, tmp):
    from ..sim.cosmology import Cosmology
    from ..sim.pm import SimulationConfig, simulate
    from ..snapshots.format import write_snapshot

    cosmology = Cosmology(**task.params["cosmology"])
    snapshot = simulate(cosmology, SimulationConfig(**task.params["simulation"]))
    write_snapshot(tmp, snapshot)
    return {"n_particles": int(snapshot.n_particles)}


def _do_bias(task, inputs, tmp):
    from ..fields.bias import find_nu_for_bias, measure_bias, tag_particles

    snapshot = _load_snapshot(inputs[0], initial_conditions=True)
    nu = task.params["nu"]
    if task.params.get("target_bias"):
        nu = find_nu_for_bias(snapshot, task.params["target_bias"])
    tags = np.asarray(tag_particles(snapshot, nu=nu), dtype=bool)
    # b from the power below k_max = 0.1 h/Mpc; a small box (tiny preset) has no mode
    # there, so its lowest shell (up to 1.5 k_fundamental) is used instead.
    k_max = max(0.1, 1.5 * 2 * np.pi / float(snapshot.box_size))
    measured = measure_bias(snapshot, tags, nu=nu, k_max=k_max)
    measured = {k: float(v) for k, v in measured.items()}
    measured["k_max_h_mpc"] = k_max
    savez(tmp, tags=tags, id=snapshot.id, measured=np.array(json.dumps(measured)))
    return measured


def _do_points(task, inputs, tmp):
    from ..fields.mesh import mesh_size
    from ..fields.rsd import axis_index, redshift_space

    snapshot = _load_snapshot(inputs[0])
    axis = task.params["axis"]
    if axis_index(axis) == 2:
        raise ValueError("the point map is a plane of constant z: line of sight x or y")
    box = float(snapshot.box_size)
    cell = box / mesh_size(snapshot, task.params["cell_size"])
    # The slice is the plane of constant z of the first mesh layer. Redshift space moves
    # only the line-of-sight coordinate, so the slab's particles (and tags) are picked by
    # their real z, and only those ~1/n of them are mapped.
    chosen = np.asarray(snapshot.position[:, 2], dtype=np.float64) < cell
    if len(inputs) > 1:
        chosen &= _tags(inputs[1])
    position = redshift_space(
        snapshot.position[chosen],
        snapshot.velocity[chosen],
        axis,
        snapshot.scale_factor,
        snapshot.cosmology(),
        snapshot.box_size,
    )
    slab = np.asarray(position, dtype=np.float64)[:, :2]
    wanted = int(round(task.params["number_density"] * box * box * cell))
    rng = np.random.default_rng(task.params["seed"])
    if len(slab) > wanted:
        slab = slab[np.sort(rng.choice(len(slab), wanted, replace=False))]
    savez(
        tmp,
        position=slab.astype(np.float32),
        box_size=np.float64(box),
        cell_size=np.float64(cell),
        line_of_sight=np.array(axis),
    )
    return {"n_points": len(slab), "wanted": wanted}


def _do_slices(task, inputs, files):
    from ..fields.slices import slice_ensembles, write_slices

    p = task.params
    snapshot = _load_snapshot(inputs[0])
    tags = _tags(inputs[1]) if len(inputs) > 1 else None
    # The same sets, bit for bit, as slice_ensemble per space and axis.
    sets = slice_ensembles(
        snapshot,
        p["spaces"],
        p["axes"],
        tags=tags,
        stride=p["stride"],
        thickness=p["thickness"],
        cell_size=p["cell_size"],
        smoothing_fraction=p["smoothing_fraction"],
    )
    n_slices = {}
    for (space, axis), sliceset in sets.items():
        write_slices(files[f"{space}/{axis}"], sliceset)  # atomically
        n_slices[f"{space}/{axis}"] = len(sliceset.slices)
    return {"n_slices": n_slices}


def _do_statistics(task, inputs, tmp):
    from .. import _fft
    from ..fields.slices import read_slices
    from ..stats.measure import measure_slices

    p = task.params
    sliceset = read_slices(inputs[0])
    # This process's share of the cores (the executor sets it for --workers N), so
    # N workers do not each start a thread per core; the result does not depend on it.
    columns = measure_slices(
        sliceset.slices,
        sliceset.line_of_sight_array_axis,
        p["filling_factors"],
        stride=p["path_stride"],
        threads=_fft.workers(),
    )
    columns = {k: np.asarray(v) for k, v in columns.items()}
    index = columns["slice"].astype(np.int64)
    columns["plane_index"] = np.asarray(sliceset.plane_index)[index]
    columns["correlation_length_mpc_h"] = np.asarray(sliceset.correlation_length)[index]
    columns["smoothing_length_mpc_h"] = np.asarray(sliceset.smoothing_length)[index]
    savez(tmp, **columns)
    return {"rows": len(index)}


TASK_FUNCTIONS = {
    "simulate": _do_simulate,
    "bias": _do_bias,
    "points": _do_points,
    "slices": _do_slices,
    "statistics": _do_statistics,
}


def execute_task(run_dir, task, input_paths, functions=None):
    """Run one task: write its output atomically, then its ``.done`` record.

    A task function is called as ``fn(task, input_paths, out)``: ``out`` is the
    temporary path of its output, or for a task with ``files`` the dict part ->
    path of them, each of which it writes atomically; the index of those files
    is then written here. Runs in a worker; returns the record (a small JSON-able
    dict). ``functions`` replaces :data:`TASK_FUNCTIONS` (for tests of the machinery).
    A system error (an :class:`OSError`, or h5py's RuntimeError report of one: a full
    disk) becomes a one-line :class:`BullseyeError` naming the task and the file; the
    temporary files are gone by then.
    """
    try:
        return _execute_task(run_dir, task, input_paths, functions)
    except (OSError, RuntimeError) as exc:
        error = system_error(exc)  # h5py reports some as RuntimeError
        if error is None:
            raise
        raise BullseyeError(_one_line_os_error(task, error, run_dir)) from None


def _one_line_os_error(task, exc, run_dir):
    """``task NAME: FILE: reason``; FILE is the task's output if the error names none.

    numpy's writer names no file, and h5py's errors quote only the temporary's name
    inside a multi-line HDF5 error stack (:func:`bullseye._io.atomic_path` names the
    file it writes, but a task may fail outside it).
    """
    return f"task {task.name}: {os_error_message(exc, Path(run_dir) / task.output)}"


def _execute_task(run_dir, task, input_paths, functions):
    """:func:`execute_task` without the translation of system errors."""
    functions = functions or TASK_FUNCTIONS
    output = Path(run_dir) / task.output
    output.parent.mkdir(parents=True, exist_ok=True)
    # An earlier record (another key's) must not vouch for files rewritten from here on:
    # a run stopped midway then leaves no record, and the task is redone.
    _record_path(output).unlink(missing_ok=True)
    start = time.perf_counter()
    try:
        if task.files:
            files = {part: Path(run_dir) / path for part, path in task.files.items()}
            for path in files.values():
                path.parent.mkdir(parents=True, exist_ok=True)
            result = functions[task.kind](task, input_paths, {k: str(v) for k, v in files.items()})
            missing = [str(path) for path in files.values() if not path.exists()]
            if missing:
                raise RuntimeError(f"task {task.name} did not write {', '.join(missing)}")
            index = {"task": task.name, "files": task.files, "result": result}
            with atomic_path(output) as tmp:
                Path(tmp).write_text(json.dumps(index, indent=1, sort_keys=True))
        else:
            with atomic_path(output) as tmp:
                result = functions[task.kind](task, input_paths, tmp)
    except BullseyeError as exc:
        raise BullseyeError(f"task {task.name}: {exc}") from None
    record = {
        "task": task.name,
        "kind": task.kind,
        "key": task.key,
        "params": task.params,
        "made_from": list(input_paths),
        "result": result,
        "bullseye_version": __version__,
        "seconds": round(time.perf_counter() - start, 3),
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    with atomic_path(_record_path(output)) as tmp:
        Path(tmp).write_text(json.dumps(record, indent=1, sort_keys=True))
    return record


# --- the run ---------------------------------------------------------------------------


def check_out_dir(out_dir):
    """Raise a one-line error unless ``out_dir`` exists writable or can be created."""
    out_dir = Path(out_dir)
    if out_dir.exists():
        if not out_dir.is_dir():
            raise BullseyeError(f"--out: {out_dir} exists and is not a directory")
        if not os.access(out_dir, os.W_OK | os.X_OK):
            raise BullseyeError(f"--out: {out_dir} is not writable")
        return
    parent = out_dir.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise BullseyeError(f"--out: cannot create {out_dir} ({parent} is not writable)")


_TMP = re.compile(r"^\..+\.(\d+)\.tmp$")


def _remove_stale_temporaries(run_dir):
    """Delete temporary files left by killed writers (their process is gone)."""
    for path in Path(run_dir).rglob(".*.tmp"):
        match = _TMP.match(path.name)
        if not match:
            continue
        pid = int(match.group(1))
        try:
            os.kill(pid, 0)
            alive = True
        except ProcessLookupError:
            alive = False
        except PermissionError:
            alive = True
        if not alive:
            with contextlib.suppress(OSError):
                path.unlink()


def dependency_versions():
    """Versions of Python, bullseye and its dependencies (for the manifest)."""
    versions = {"python": platform.python_version(), "bullseye": __version__}
    for name in ("numpy", "scipy", "numba", "h5py", "matplotlib", "dask", "distributed"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


class _RunLog(logging.FileHandler):
    """``run.log``; on a full disk it drops the lines it cannot write.

    logging's default prints a traceback on stderr for each such line, burying the
    run's one-line error.
    """

    def handleError(self, record):
        if not isinstance(sys.exc_info()[1], OSError):
            super().handleError(record)

    def close(self):
        with contextlib.suppress(OSError):  # the flush of what the disk did not take
            super().close()


def _setup_log(run_dir):
    handler = _RunLog(Path(run_dir) / "run.log")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    return handler


def _say(message, quiet):
    log.info(message)
    if not quiet:
        print(message, file=sys.stderr, flush=True)


def run(config, out_dir, executor=None, quiet=False, functions=None, collect=True):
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
        Replacement task functions by kind (tests of the machinery).
    collect : bool
        Build the per-slice table, tables, figures and report at the end.

    Returns
    -------
    dict
        The manifest (also written to ``manifest.json``).
    """
    from .executor import InlineExecutor

    executor = executor or InlineExecutor()
    out_dir = Path(out_dir)
    check_out_dir(out_dir)
    tasks = plan(config)  # may raise for unreadable snapshot files: before writing anything
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / f".write-test.{os.getpid()}.tmp"
        probe.write_bytes(b"")  # permission bits can lie (root, read-only mounts, /proc)
        probe.unlink()
    except OSError as exc:
        raise BullseyeError(f"--out: cannot write in {out_dir} ({exc.strerror})") from None
    _remove_stale_temporaries(out_dir)
    handler = _setup_log(out_dir)
    started = datetime.now(UTC)
    try:
        with atomic_path(out_dir / "config.toml") as tmp:
            Path(tmp).write_text(config_module.to_toml(config))
        _say(
            f"bullseye run {config.name} (config {config.hash()[:12]}) in {out_dir} "
            f"on {executor.description}",
            quiet,
        )
        timings, records = {}, {}
        for stage in STAGES:
            todo = [t for t in tasks.values() if t.kind == stage and not is_done(out_dir, t)]
            total = sum(t.kind == stage for t in tasks.values())
            for t in tasks.values():
                if t.kind == stage and t not in todo:
                    records[t.name] = _read_record(_record_path(out_dir / t.output))
            if not total:
                continue
            t0 = time.perf_counter()
            _say(f"{stage}: {len(todo)} of {total} tasks to run", quiet)
            items = [
                (str(out_dir), t, [_input_path(out_dir, tasks, ref) for ref in t.inputs], functions)
                for t in todo
            ]
            for done, (i, record) in enumerate(executor.map_unordered(execute_task, items), 1):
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
        _remove_stale_temporaries(out_dir)  # of workers killed mid-write and replaced
        manifest = {
            "bullseye_version": __version__,
            "versions": dependency_versions(),
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "executor": executor.description,
            "config_hash": config.hash(),
            "config": config.to_dict(),
            "seeds": {
                name: t.params["simulation"]["seed"]
                for name, t in tasks.items()
                if t.kind == "simulate"
            },
            "started": started.isoformat(timespec="seconds"),
            "stages": timings,
            "outputs": _outputs(tasks, records),
        }
        collected = None
        if collect:
            _say("tables, figures: writing the per-slice table, tables, figures, report", quiet)
            t0 = time.perf_counter()
            collected = collect_outputs(out_dir, config, tasks, records)
            manifest["outputs"].update(collected["outputs"])
            manifest["stages"]["tables, figures"] = {"seconds": round(time.perf_counter() - t0, 2)}
        manifest["finished"] = datetime.now(UTC).isoformat(timespec="seconds")
        manifest["wall_seconds"] = round((datetime.now(UTC) - started).total_seconds(), 2)
        manifest["peak_rss_mib"] = {
            "this_process": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "largest_child": round(
                resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1
            ),
            # Measured by each task in the process that ran it (workers included), this run
            # or the earlier one that a resumed run found done.
            "largest_task_process": max(
                (r.get("peak_rss_mib") or 0.0 for r in records.values() if r), default=0.0
            ),
        }
        with atomic_path(out_dir / "manifest.json") as tmp:
            Path(tmp).write_text(json.dumps(manifest, indent=1, sort_keys=True))
        if collected is not None:
            from .report import write_report

            write_report(out_dir / "report.html", config, manifest, collected)
        report = out_dir / "report.html"
        summary = f"done in {manifest['wall_seconds']:.1f} s: " + (
            f"report {report}" if collect else f"outputs in {out_dir}"
        )
        _say(summary, quiet)
        return manifest
    except (BullseyeError, OSError, RuntimeError) as exc:
        # A task's error comes translated from its worker; a system error here is this
        # process's (config, per-slice table, tables, figures, manifest, report).
        if isinstance(exc, BullseyeError):
            message = str(exc)
        elif (error := system_error(exc)) is not None:
            message = os_error_message(error, out_dir)
        else:
            raise
        log.error(message)
        _remove_stale_temporaries(out_dir)  # of a worker that died writing (HDF5 may crash)
        raise BullseyeError(message) from None
    finally:
        log.removeHandler(handler)
        handler.close()


def _input_path(out_dir, tasks, reference):
    path = input_file(tasks, reference)
    return path if tasks[producer(reference)[0]].kind == "external" else str(Path(out_dir) / path)


def _outputs(tasks, records):
    """The manifest's outputs: each task's output and files, what made them, how long."""
    outputs = {}
    for name, t in tasks.items():
        record = records.get(name) or {}
        entry = {
            "task": name,
            "key": t.key,
            "made_from": [input_file(tasks, ref) for ref in t.inputs],
            "params": t.params,
            "seconds": record.get("seconds"),
            "result": record.get("result"),
        }
        outputs[t.output] = entry
        for part, path in t.files.items():
            outputs[path] = {**entry, "part": part}
    return outputs


# --- collecting: the per-slice table, tables, figures --------------------------------

#: Leading columns of ``slice_results.csv``; the statistics' own columns follow.
RESULT_KEYS = ("model", "space", "realization", "axis")


def slice_results(run_dir, tasks):
    """The per-slice results of all statistics tasks, as one table of columns.

    One row per model, space, realization, axis, slice and filling factor, with
    the columns of :func:`bullseye.stats.measure.measure_slices`, the slice's plane,
    r0 and lambda (Mpc/h), and the derived ``void_ratio``, ``structure_ratio``
    (line of sight / transverse mean path) and ``delta_phi`` (phi_L - phi_T).
    """
    parts = []
    for task in tasks.values():
        if task.kind != "statistics":
            continue
        with np.load(Path(run_dir) / task.output) as f:
            columns = {k: f[k] for k in f.files}
        n = len(columns["slice"])
        head = {k: np.full(n, task.params[k], dtype=object) for k in RESULT_KEYS}
        parts.append({**head, **columns})
    if not parts:
        raise BullseyeError("no slice statistics to collect")
    names = list(parts[0])
    results = {k: np.concatenate([p[k] for p in parts]) for k in names}
    for k in RESULT_KEYS:
        results[k] = results[k].astype(str if k != "realization" else np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        results["void_ratio"] = (
            results["void_mean_los_cells"] / results["void_mean_transverse_cells"]
        )
        results["structure_ratio"] = (
            results["structure_mean_los_cells"] / results["structure_mean_transverse_cells"]
        )
    results["delta_phi"] = results["spanning_phi_los"] - results["spanning_phi_transverse"]
    return results


def write_results_csv(path, results):
    """Write the per-slice table (columns dict) as CSV, atomically."""
    from .tables import write_csv

    columns = list(results)
    n = len(results["model"])
    rows = ({c: results[c][i].item() for c in columns} for i in range(n))
    write_csv(path, columns, rows)


def collect_outputs(run_dir, config, tasks, records):
    """Build ``slice_results.csv``, ``tables/``, ``figures/`` from the task outputs.

    Returns
    -------
    dict
        ``results`` (the per-slice columns), ``tables`` (name -> (columns, rows,
        caption)), ``figures`` (name -> (png path, pdf path, caption)) and
        ``outputs`` (path -> what it was made from, for the manifest).
    """
    from . import figures, tables

    run_dir = Path(run_dir)
    stats_outputs = [t.output for t in tasks.values() if t.kind == "statistics"]
    results = slice_results(run_dir, tasks)
    write_results_csv(run_dir / "slice_results.csv", results)
    outputs = {"slice_results.csv": {"made_from": stats_outputs}}

    phi = config.statistics.test_filling_factor
    measures = {
        t.params["realization"]: records[name]["result"]
        for name, t in tasks.items()
        if t.kind == "bias"
    }
    table_specs = {
        "wilcoxon": (
            tables.WILCOXON_COLUMNS,
            tables.paper_tests(results, phi),
            f"Tests between ensembles (paper Tables 1-3 and K-S checks); Table 1 at phi = {phi}",
        ),
        "path_ratio_medians": (
            tables.PATH_RATIO_COLUMNS,
            tables.path_ratio_medians(results),
            "Median ratio of mean path lengths, line of sight / transverse (paper Fig. 5)",
        ),
        "percolation": (
            tables.PERCOLATION_COLUMNS,
            tables.percolation(results),
            "Percolation: filling factors at which the largest cluster spans (paper sec. 2.2)",
        ),
    }
    if measures:
        table_specs["bias"] = (
            tables.BIAS_COLUMNS,
            tables.bias_rows(measures, config.statistics.nu),
            "Bias of the tagged particles (paper sec. 2: b = 1.8)",
        )
    (run_dir / "tables").mkdir(exist_ok=True)
    for name, (columns, rows, caption) in table_specs.items():
        for path in tables.write_table(run_dir / "tables", name, columns, rows, caption):
            outputs[str(path.relative_to(run_dir))] = {"made_from": ["slice_results.csv"]}

    slice_files = {
        (t.params["model"], *part.split("/"), t.params["realization"]): str(run_dir / path)
        for t in tasks.values()
        if t.kind == "slices"
        for part, path in t.files.items()
    }
    point_files = {
        name.split("/", 1)[1]: str(run_dir / t.output)
        for name, t in tasks.items()
        if t.kind == "points"
    }
    made = figures.make_figures(
        run_dir / "figures",
        results=results,
        path_rows=table_specs["path_ratio_medians"][1],
        slice_files=slice_files,
        point_files=point_files,
        filling_factor=0.15,
    )
    for png, pdf, _caption, sources in made.values():
        for path in (png, pdf):
            made_from = [str(Path(s).relative_to(run_dir)) for s in sources]
            outputs[str(Path(path).relative_to(run_dir))] = {
                "made_from": made_from or ["slice_results.csv"]
            }
    return {"results": results, "tables": table_specs, "figures": made, "outputs": outputs}
