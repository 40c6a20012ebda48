"""The run directory: task records, resuming, stale temporaries, the manifest (docs/outputs.md).

A finished task's output is written atomically and then a small ``<output>.done``
JSON record of its key. On a rerun a task whose record matches its key is skipped,
so a run killed at any point (kill -9) and started again redoes only unfinished
work, and ends with the same results: every task is deterministic given its
parameters.

A task may write several files (the slices task: one per space and line of sight
of a snapshot). Each is written atomically, then the task's output, a small JSON
index of them, then the record; a task is done only when its record matches and
all its files exist.
"""

import contextlib
import errno
import json
import logging
import os
import platform
import resource
import sys
import time
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path

from .._errors import BullseyeError, os_error_message, system_error
from .._io import atomic_path, host_name, temporary_is_stale, temporary_name
from .._version import __version__
from .stages import TASK_FUNCTIONS
from .tasks import input_file, producer

log = logging.getLogger("bullseye.run")


def record_path(output):
    """The ``.done`` record beside a task's output."""
    return Path(f"{output}.done")


def read_record(path):
    """A record as a dict, or None when missing or damaged."""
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
    record = read_record(record_path(output))
    return record is not None and record.get("key") == task.key


def input_path(run_dir, tasks, reference):
    """The path a task reads for an input reference: in the run directory, or the user's."""
    path = input_file(tasks, reference)
    return path if tasks[producer(reference)[0]].kind == "external" else str(Path(run_dir) / path)


def execute_task(run_dir, task, input_paths, functions=None):
    """Run one task: write its output atomically; return its record, not written here.

    A task function is called as ``fn(task, input_paths, out)``: ``out`` is the
    temporary path of its output, or for a task with ``files`` the dict part ->
    path of them, each of which it writes atomically; the index of those files
    is then written here. Runs in a worker; returns the record (a small JSON-able
    dict, with the host and pid that ran the task), which the run's own process
    writes (:func:`write_record`): a worker left running after its run died (a remote
    Dask worker gets no parent-death signal) may still write an output, but never
    the record that makes it count as finished (it removes the task's old record:
    that can only make a task be redone). ``functions`` replaces
    :data:`~bullseye.study.stages.TASK_FUNCTIONS` (for tests of the machinery). A
    system error (an :class:`OSError`, or h5py's RuntimeError report of one: a full
    disk) becomes a one-line
    :class:`BullseyeError` naming the task and the file; the temporary files are
    gone by then.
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
    record_path(output).unlink(missing_ok=True)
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
        "host": host_name(),
        "pid": os.getpid(),
    }
    return record


def write_record(run_dir, task, record):
    """Write a finished task's ``.done`` record (the run's own process only, atomically).

    The worker has checked that the task wrote its output and files; :func:`is_done`
    checks again that they exist whenever the record is read. (Not here: on a file system
    shared with remote Dask workers, a file another host just renamed may not be visible
    here yet.)
    """
    with atomic_path(record_path(Path(run_dir) / task.output)) as tmp:
        Path(tmp).write_text(json.dumps(record, indent=1, sort_keys=True))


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


def make_out_dir(out_dir):
    """Create ``out_dir`` and prove it writable by writing in it (one-line error if not)."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / temporary_name("write-test")
        probe.write_bytes(b"")  # permission bits can lie (root, read-only mounts, /proc)
        probe.unlink()
    except OSError as exc:
        raise BullseyeError(f"--out: cannot write in {out_dir} ({exc.strerror})") from None


#: The run directory's lock file (:func:`locked`).
LOCK_NAME = ".lock"

_held = {}  # resolved run directory -> [open lock file, depth]: POSIX locks are per process


@contextlib.contextmanager
def locked(run_dir):
    """Hold the run directory's lock: one run at a time writes in it (docs/outputs.md).

    The lock is a POSIX record lock (``fcntl.lockf``, which NFS passes to its lock
    manager, unlike ``flock``) on ``.lock`` in the run directory, and the file holds
    the holder's host, pid and start time. The kernel (or NFS's lock manager) drops it
    when the holder dies, even by ``kill -9``, so a lock is never left stale. A second
    run does not wait: it stops at once with one line naming the holder. Held again in
    the same process, it nests (POSIX locks belong to the process: a second lock's
    release would drop the first). On a file system without POSIX locks (ENOLCK) the
    run goes on unlocked, with a warning in ``run.log``.

    Raises
    ------
    BullseyeError
        When another process holds it.
    """
    import fcntl

    key = str(Path(run_dir).resolve())
    if key in _held:
        _held[key][1] += 1
        try:
            yield
        finally:
            _held[key][1] -= 1
        return
    path = Path(run_dir) / LOCK_NAME
    handle = open(path, "a+")  # noqa: SIM115 - kept open for as long as the lock is held
    try:
        fcntl.lockf(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno not in (errno.EACCES, errno.EAGAIN):
            # A file system without POSIX locks (ENOLCK: NFS without its lock manager):
            # run unlocked, as before 0.9, rather than not at all; say so in run.log.
            handle.close()
            log.warning("%s: no lock (%s); make sure no other run uses it", run_dir, exc)
            yield
            return
        handle.seek(0)
        holder = handle.read().strip() or "another process"
        handle.close()
        raise BullseyeError(
            f"{run_dir} is in use by {holder}; wait for it to finish, or give another --out"
        ) from None
    handle.seek(0)
    handle.truncate()
    handle.write(
        f"pid {os.getpid()} on {host_name()} "
        f"(since {datetime.now(UTC).isoformat(timespec='seconds')})\n"
    )
    handle.flush()
    _held[key] = [handle, 1]
    try:
        yield
    finally:
        del _held[key]
        handle.close()  # releases the lock


def remove_stale_temporaries(run_dir):
    """Delete temporary files left by killed writers of this host (:func:`temporary_is_stale`)."""
    for path in Path(run_dir).rglob(".*.tmp"):
        if temporary_is_stale(path):
            with contextlib.suppress(OSError):
                path.unlink()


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


def setup_log(run_dir):
    """Send the run's log lines to ``run.log``; returns the handler to remove at the end."""
    handler = _RunLog(Path(run_dir) / "run.log")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    return handler


def dependency_versions():
    """Versions of Python, bullseye and its dependencies (for the manifest)."""
    versions = {"python": platform.python_version(), "bullseye": __version__}
    for name in ("numpy", "scipy", "numba", "h5py", "matplotlib", "dask", "distributed"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def task_outputs(tasks, records):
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


def manifest(config, tasks, records, executor, started, stages):
    """The manifest of a run, before the tables and figures (docs/outputs.md)."""
    return {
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
        "stages": stages,
        "outputs": task_outputs(tasks, records),
    }


def finish_manifest(manifest, started, records):
    """Add the end time, wall time and peak memory to a manifest."""
    manifest["finished"] = datetime.now(UTC).isoformat(timespec="seconds")
    manifest["wall_seconds"] = round((datetime.now(UTC) - started).total_seconds(), 2)
    manifest["peak_rss_mib"] = {
        "this_process": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "largest_child": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1),
        # Measured by each task in the process that ran it (workers included), this run
        # or the earlier one that a resumed run found done.
        "largest_task_process": max(
            (r.get("peak_rss_mib") or 0.0 for r in records.values() if r), default=0.0
        ),
    }
    return manifest


def run_error(exc, out_dir):
    """The one line a failed run ends with, or None for an error that is a bug.

    A task's error comes translated from its worker (a :class:`BullseyeError`); a
    system error here is this process's (config, per-slice table, tables, figures,
    manifest, report). The line goes to ``run.log`` too, and the temporaries of a
    worker that died writing are removed (HDF5 may crash at exit after a failed close).
    """
    if isinstance(exc, BullseyeError):
        message = str(exc)
    elif (error := system_error(exc)) is not None:
        message = os_error_message(error, out_dir)
    else:
        return None
    log.error(message)
    remove_stale_temporaries(out_dir)
    return message
