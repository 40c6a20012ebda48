"""A full disk during a run (issue 11): one line naming the file, exit status 2, no temporary
file left, and a rerun once there is space that resumes and ends with the uninterrupted run's
bytes. ENOSPC is injected into the writers (inside the worker for the process and Dask
executors), and met for real on a small tmpfs where this user may mount one."""

import errno
import json
import logging
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye._io import atomic_path
from bullseye.cli import main
from bullseye.study import config as cfg
from bullseye.study import pipeline, rundir, stages, tasks
from bullseye.study.executor import make_executor

TINY = cfg.preset("tiny")

#: Environment variable naming the stage from which the fake tasks find the disk full. Read in
#: the process that runs the task, so it reaches local and Dask workers (spawned after it is set).
DISK_FULL = "BULLSEYE_TEST_DISK_FULL"

NO_SPACE = "No space left on device"


def _no_space(*args, **kwargs):
    # As numpy's writer meets a full disk: errno 28 and no file name (the file is a zip member).
    raise OSError(errno.ENOSPC, NO_SPACE)


def _write(task, out):
    seed = int.from_bytes(bytes.fromhex(task.key[:8]), "little")
    data = np.random.default_rng(seed).normal(size=4096)
    if isinstance(out, dict):  # a task with several files writes each atomically
        for part, path in out.items():
            with atomic_path(path) as tmp:
                stages.savez(tmp, data=data, part=np.array(part))
    else:
        stages.savez(out, data=data)
    return {"first": float(data[0])}


def fake_task(task, inputs, out):
    """Deterministic fake output; from the stage named in $BULLSEYE_TEST_DISK_FULL on, the
    array writer fails with ENOSPC after the zip header is written (a half-written file)."""
    full_from = os.environ.get(DISK_FULL)
    if full_from and tasks.STAGES.index(task.kind) >= tasks.STAGES.index(full_from):
        with mock.patch.object(np.lib.format, "write_array", _no_space):
            return _write(task, out)
    return _write(task, out)


FAKE = dict.fromkeys(tasks.STAGES, fake_task)


def task_outputs(out):
    """name -> bytes of every task output (not records, logs or manifest)."""
    out = Path(out)
    return {
        str(p.relative_to(out)): p.read_bytes()
        for p in out.rglob("*")
        if p.is_file() and p.suffix in (".h5", ".npz")
    }


def temporaries(out):
    return list(Path(out).rglob(".*.tmp"))


@pytest.mark.parametrize("workers", [1, 2], ids=["inline", "processes"])
def test_full_disk_in_a_task_is_one_line_and_the_rerun_resumes(tmp_path, monkeypatch, workers):
    reference = tmp_path / "reference"
    pipeline.run(TINY, reference, quiet=True, functions=FAKE, collect=False)
    out = tmp_path / "run"
    monkeypatch.setenv(DISK_FULL, "slices")
    with make_executor(workers) as executor, pytest.raises(BullseyeError) as full:
        pipeline.run(TINY, out, executor=executor, quiet=True, functions=FAKE, collect=False)
    # The slices task's first file, named by atomic_path since numpy's error names none.
    message = str(full.value)
    pattern = rf"task slices/(\w+)/r0: {re.escape(str(out))}/slices/\1_real_x_r0\.h5: {NO_SPACE}"
    assert re.fullmatch(pattern, message), message
    assert message in (out / "run.log").read_text()
    assert not temporaries(out) and not list((out / "slices").iterdir())  # nothing half-written
    monkeypatch.delenv(DISK_FULL)
    manifest = pipeline.run(TINY, out, quiet=True, functions=FAKE, collect=False)
    # the stages with tasks (the tiny study has no halos or drawn tracers); the multipoles
    # stage comes after the slices: it had not started
    ran = {stage: manifest["stages"][stage]["ran"] for stage in tasks.STAGES
           if stage in manifest["stages"]}  # fmt: skip
    assert ran == {
        "simulate": 0, "bias": 0, "points": 0, "slices": 3, "statistics": 18, "multipoles": 3
    }  # fmt: skip
    assert task_outputs(out) == task_outputs(reference)


def test_full_disk_in_a_task_is_one_line_and_exit_2_on_the_command_line(
    tmp_path, monkeypatch, capsys
):
    for kind in tasks.STAGES:
        monkeypatch.setitem(stages.TASK_FUNCTIONS, kind, fake_task)
    monkeypatch.setenv(DISK_FULL, "statistics")
    out = tmp_path / "run"
    assert main(["run", "--preset", "tiny", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert re.fullmatch(
        rf"bullseye run: error: task statistics/\S+: {re.escape(str(out))}/statistics/\S+\.npz: "
        rf"{NO_SPACE}\n",
        err,
    ), err
    assert not temporaries(out) and not list((out / "statistics").iterdir())


def _hdf5_stack(message, call, path, number, reason):
    """h5py's text for a failed system call inside HDF5 (HDF5 2.0's words; a line break too)."""
    return (
        f"{message} (file {call} failed: time = Mon Jan  1 00:00:00 2024\n, filename = '{path}', "
        f"file descriptor = 3, errno = {number}, error message = '{reason}', buf = 0x1, "
        f"total {call} size = 96, bytes this sub-{call} = 96, offset = 4096)"
    )


# What h5py 3.16 (HDF5 2.0.0) raised closing a slice file on a tmpfs with 220-227 kB left (the
# data fits, the metadata does not): an OSError with errno but no file name, or a RuntimeError.
CLOSE_FAILURES = {
    "OSError": lambda path: OSError(
        errno.ENOSPC, _hdf5_stack("Can't close file", "write", path, 28, NO_SPACE)
    ),
    "RuntimeError": lambda path: RuntimeError(
        _hdf5_stack("Disable slist on flush dest failure failed", "write", path, 28, NO_SPACE)
    ),
}


@pytest.mark.parametrize("kind", CLOSE_FAILURES)
def test_h5py_failing_to_close_a_task_output_is_one_line_naming_it(tmp_path, kind):
    def close_fails(task, inputs, out):
        Path(out).write_bytes(b"\x89HDF\r\n\x1a\n")  # a file begun
        raise CLOSE_FAILURES[kind](out)  # HDF5 names the temporary, gone by now

    task = tasks.plan(TINY)["statistics/low/real/x/r0"]
    with pytest.raises(BullseyeError) as full:
        rundir.execute_task(tmp_path, task, [], functions={"statistics": close_fails})
    output = tmp_path / "statistics/low_real_x_r0.npz"
    assert str(full.value) == f"task statistics/low/real/x/r0: {output}: {NO_SPACE}"
    assert not temporaries(tmp_path) and not output.exists()
    assert not Path(f"{output}.done").exists()


def test_h5py_failing_to_read_an_input_names_the_input(tmp_path):
    # A lost network mount while a task reads its snapshot: h5py's RuntimeError names the input.
    def read_fails(task, inputs, out):
        raise RuntimeError(
            _hdf5_stack(
                "Unable to get group info", "read", inputs[0], 107, os.strerror(errno.ENOTCONN)
            )
        )

    task = tasks.plan(TINY)["statistics/low/real/x/r0"]
    with pytest.raises(BullseyeError) as lost:
        rundir.execute_task(tmp_path, task, ["/data/low.h5"], functions={"statistics": read_fails})
    assert str(lost.value) == (
        f"task statistics/low/real/x/r0: /data/low.h5: {os.strerror(errno.ENOTCONN)}"
    )


def test_other_runtime_errors_stay_tracebacks(tmp_path):
    def bug(task, inputs, out):
        raise RuntimeError("a programming error")

    task = tasks.plan(TINY)["statistics/low/real/x/r0"]
    with pytest.raises(RuntimeError, match="a programming error"):
        rundir.execute_task(tmp_path, task, [], functions={"statistics": bug})


#: Code that runs as h5py's Cython code appears in a traceback (file "h5py/_objects.pyx").
_IN_H5PY = compile(
    "def fail(exc):\n"
    "    raise exc\n"
    "class ObjectID:\n"
    "    def __init__(self, exc):\n"
    "        self.exc = exc\n"
    "    def __del__(self):\n"
    "        raise self.exc\n",
    "h5py/_objects.pyx",
    "exec",
)


def _in_h5py(name):
    namespace = {}
    exec(_IN_H5PY, namespace)
    return namespace[name]


def _raised_in_h5py(exc):
    """``exc`` with a traceback of one frame in h5py's code, as its deallocators print it."""
    try:
        _in_h5py("fail")(exc)
    except type(exc) as raised:
        return raised.with_traceback(raised.__traceback__.tb_next)


def test_h5py_deallocators_reports_after_a_failed_write_are_kept_off_stderr(monkeypatch):
    # After HDF5 fails to flush a file, each of its objects that Python frees fails again in
    # h5py's deallocator, which prints a traceback through both hooks (3 of them, 15 lines,
    # measured on the tmpfs); only those are dropped.
    from bullseye._errors import hide_hdf5_teardown_reports

    reported = []
    monkeypatch.setattr(sys, "excepthook", lambda kind, value, tb: reported.append(value))
    monkeypatch.setattr(sys, "unraisablehook", lambda unraisable: reported.append(unraisable))
    hide_hdf5_teardown_reports()
    hide_hdf5_teardown_reports()  # once per process: a second call wraps nothing more
    teardown = _raised_in_h5py(CLOSE_FAILURES["RuntimeError"]("/data/.x.h5.1.tmp"))
    sys.excepthook(RuntimeError, teardown, teardown.__traceback__)
    _in_h5py("ObjectID")(CLOSE_FAILURES["OSError"]("/data/.x.h5.1.tmp"))  # freed at once
    assert reported == []
    other = _raised_in_h5py(RuntimeError("a bug in h5py"))
    sys.excepthook(RuntimeError, other, other.__traceback__)
    try:
        raise CLOSE_FAILURES["OSError"]("/data/x.h5")  # raised here, not in h5py
    except OSError as exc:
        sys.excepthook(OSError, exc, exc.__traceback__)
    _in_h5py("ObjectID")(RuntimeError("another bug in h5py"))
    assert [type(e) for e in reported[:2]] == [RuntimeError, OSError]
    assert str(reported[2].exc_value) == "another bug in h5py"


class _FullDisk:
    """A file on a full disk: every write and flush fails with ENOSPC."""

    def write(self, *text):
        raise OSError(errno.ENOSPC, NO_SPACE)

    flush = close = write


def test_run_log_drops_the_lines_a_full_disk_refuses(tmp_path, capsys):
    # logging's default prints a traceback on stderr for each line it cannot write.
    handler = rundir._RunLog(tmp_path / "run.log")
    handler.stream.close()
    handler.stream = _FullDisk()
    handler.emit(logging.makeLogRecord({"msg": "simulate: 2 of 2 tasks to run"}))
    handler.close()
    assert capsys.readouterr().err == ""
    # A programming error in a log call is still reported.
    handler = rundir._RunLog(tmp_path / "run.log")
    handler.emit(logging.makeLogRecord({"msg": "%d tasks", "args": ("two",)}))
    handler.close()
    assert "--- Logging error ---" in capsys.readouterr().err


@pytest.fixture
def tiny_reference(tiny_run):
    """An uninterrupted run of the tiny preset (tests/conftest.py, shared: read only)."""
    return tiny_run[0]


def csv_tables(out):
    return {p.name: p.read_bytes() for p in (Path(out) / "tables").glob("*.csv")}


def test_full_disk_while_writing_the_tables_is_one_line_and_the_rerun_completes(
    tiny_reference, tmp_path, monkeypatch, capsys
):
    # Every task done; the disk fills as the first table is renamed into place (rename(2)
    # gives ENOSPC when the directory cannot grow).
    out = tmp_path / "run"
    shutil.copytree(tiny_reference, out)
    shutil.rmtree(out / "tables")
    for name in ("report.html", "manifest.json", "slice_results.csv"):
        (out / name).unlink()
    replace = os.replace

    def replace_unless_wilcoxon(src, dst):
        if Path(dst).name == "wilcoxon.csv":
            raise OSError(errno.ENOSPC, NO_SPACE)
        replace(src, dst)

    argv = ["run", "--preset", "tiny", "--out", str(out), "--quiet"]
    with monkeypatch.context() as patch:
        patch.setattr(os, "replace", replace_unless_wilcoxon)
        assert main(argv) == 2
    assert capsys.readouterr().err == (
        f"bullseye run: error: {out}/tables/wilcoxon.csv: {NO_SPACE}\n"
    )
    # What was written before is complete (the reference's bytes); the table itself is absent.
    written = {p.name: p.read_bytes() for p in (out / "tables").iterdir()}
    assert not temporaries(out) and "wilcoxon.csv" not in written
    assert written == {name: (tiny_reference / "tables" / name).read_bytes() for name in written}
    assert not (out / "report.html").exists() and not (out / "manifest.json").exists()
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert all(stage["ran"] == 0 for stage in manifest["stages"].values() if "ran" in stage)
    assert csv_tables(out) == csv_tables(tiny_reference) and len(csv_tables(out)) == 6
    assert (out / "slice_results.csv").read_bytes() == (
        tiny_reference / "slice_results.csv"
    ).read_bytes()


@pytest.fixture
def small_disk(tmp_path):
    """A 10 MiB tmpfs (mounting needs root, or is refused in a container: then skipped)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=10m", "tmpfs", str(disk)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "--lazy", str(disk)], check=False)


@pytest.mark.slow
def test_a_real_full_disk_is_one_line_and_the_rerun_gives_the_same_tables(
    tiny_reference, small_disk, capsys
):
    # 10 MiB holds the two snapshots (3.9 MB each), the tags and the point maps, not the 18
    # slice sets (230 kB each): h5py meets ENOSPC in a worker process, mid-run.
    out = small_disk / "run"
    argv = ["run", "--preset", "tiny", "--out", str(out), "--quiet"]
    assert main([*argv, "--workers", "2"]) == 2
    err = capsys.readouterr().err
    assert re.fullmatch(
        rf"bullseye run: error: task \S+: {re.escape(str(out))}/\S+: {NO_SPACE}\n", err
    ), err
    assert not temporaries(out)
    # bullseye simulate on what is left (< 1 MB): a 32^3 snapshot (1.2 MB) does not fit.
    snapshot = small_disk / "extra.h5"
    assert main(["simulate", str(snapshot), "--n-side", "32", "--quiet"]) == 2
    assert capsys.readouterr().err == f"bullseye simulate: error: {snapshot}: {NO_SPACE}\n"
    assert not snapshot.exists() and not temporaries(small_disk)
    subprocess.run(["mount", "-o", "remount,size=64m", str(small_disk)], check=True)
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["stages"]["simulate"]["ran"] == 0  # resumed: the snapshots were kept
    assert csv_tables(out) == csv_tables(tiny_reference) and len(csv_tables(out)) == 6
    assert not temporaries(out)


@pytest.mark.slow
def test_hdf5_meeting_a_full_disk_anywhere_in_a_file_is_one_line(small_disk):
    # bullseye simulate of 8^3 particles (a file of ~26 kB) with 0 kB up to a little more than
    # the file left on the disk. Below the file's size the data may fit and the metadata not:
    # HDF5 fails to close the file, and h5py's deallocators printed 12 more lines (measured
    # with h5py 3.16, HDF5 2.0.0). The file's size is measured first, so the sweep always
    # ends where the file fits.
    snapshot = small_disk / "x.h5"
    command = [sys.executable, "-m", "bullseye", "simulate", str(snapshot), "--n-side", "8"]
    subprocess.run([*command, "--quiet"], check=True, capture_output=True, timeout=300)
    size_kib = snapshot.stat().st_size // 1024
    outcomes = set()
    for free_kib in range(0, size_kib + 12, 4):
        for path in small_disk.iterdir():
            path.unlink()
        disk = os.statvfs(small_disk)
        (small_disk / "fill").write_bytes(bytes(disk.f_bavail * disk.f_frsize - free_kib * 1024))
        done = subprocess.run([*command, "--quiet"], capture_output=True, text=True, timeout=300)
        if done.returncode == 0:
            outcomes.add("written")
            continue
        outcomes.add("full")
        assert done.stderr == f"bullseye simulate: error: {snapshot}: {NO_SPACE}\n", free_kib
        assert sorted(p.name for p in small_disk.iterdir()) == ["fill"], free_kib
        # After its failed close HDF5 may crash as the process exits, once the line is out
        # (SIGSEGV in H5_term_library; h5py issue 914): a status of -11 instead of 2.
        assert done.returncode in (2, -signal.SIGSEGV), (free_kib, done.returncode)
    assert outcomes == {"written", "full"}


@pytest.mark.slow
def test_full_disk_on_dask_workers_is_one_line_and_the_rerun_resumes(tmp_path, monkeypatch, capfd):
    pytest.importorskip("distributed")
    reference = tmp_path / "reference"
    pipeline.run(TINY, reference, quiet=True, functions=FAKE, collect=False)
    out = tmp_path / "run"
    monkeypatch.setenv(DISK_FULL, "slices")
    with make_executor(dask_local=2) as executor, pytest.raises(BullseyeError) as full:
        pipeline.run(TINY, out, executor=executor, quiet=True, functions=FAKE, collect=False)
    pattern = rf"task slices/(\w+)/r0: {re.escape(str(out))}/slices/\1_real_x_r0\.h5: {NO_SPACE}"
    assert re.fullmatch(pattern, str(full.value)), str(full.value)
    # The workers share this stderr: their logs must not repeat the error as a traceback.
    assert "Compute Failed" not in capfd.readouterr().err
    assert not temporaries(out) and not list((out / "slices").iterdir())
    monkeypatch.delenv(DISK_FULL)
    manifest = pipeline.run(TINY, out, quiet=True, functions=FAKE, collect=False)
    assert manifest["stages"]["simulate"]["ran"] == 0 and manifest["stages"]["slices"]["ran"] == 3
    assert task_outputs(out) == task_outputs(reference)


# A command whose HDF5 file cannot be closed (a full disk), in a process of its own: h5py's
# close fails with HDF5's report of ENOSPC, and an exit handler stands for the crash that
# then comes in the interpreter's teardown (SIGSEGV, exit 139, in 12 of 16 real runs with
# 4-26 KiB free: too rare to wait for, so it is injected).
_CLOSE_FAILS_AT_EXIT = """
import atexit, os, signal, sys
import h5py
from bullseye.cli import main

def close_fails(self):
    raise RuntimeError(
        "Can't close file (file write failed: time = Fri Dec 25 03:00:00 2026, filename = "
        f"'{self.filename}', file descriptor = 3, errno = 28, error message = "
        "'No space left on device', buf = 0x1, total write size = 2048, bytes this sub-write "
        "= 2048, bytes actually written = 18446744073709551615, offset = 0)"
    )

h5py.File.close = close_fails
atexit.register(os.kill, os.getpid(), signal.SIGSEGV)
sys.argv = ["bullseye", *sys.argv[1:]]
sys.exit(main())
"""


def test_a_failed_hdf5_close_leaves_with_exit_2_not_a_teardown_crash(tmp_path):
    snapshot = tmp_path / "box.h5"
    argv = ["simulate", str(snapshot), "--n-side", "16", "--steps", "2", "--quiet"]
    done = subprocess.run(
        [sys.executable, "-c", _CLOSE_FAILS_AT_EXIT, *argv], capture_output=True, text=True
    )
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert done.stderr == f"bullseye simulate: error: {snapshot}: {NO_SPACE}\n"
    assert not snapshot.exists() and not temporaries(tmp_path)
