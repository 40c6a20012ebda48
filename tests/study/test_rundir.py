"""The run directory's lock, its task records and its stale temporaries (issue 23)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bullseye import BullseyeError
from bullseye._io import host_name, temporary_is_stale, temporary_name
from bullseye.study import config as cfg
from bullseye.study import pipeline, rundir
from bullseye.study.executor import ProcessExecutor
from bullseye.study.tasks import Task

sys.path.insert(0, os.path.dirname(__file__))
from test_pipeline import FAKE, run_fake  # noqa: E402 - the fake tasks of the pipeline tests

TINY = cfg.preset("tiny")

_HOLDER = """
import sys, time
from bullseye.study import rundir
with rundir.locked(sys.argv[1]):
    print("locked", flush=True)
    time.sleep(120)
"""


def test_a_second_run_on_a_locked_directory_stops_in_one_line_naming_the_holder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLDER, str(out)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline() == "locked\n"
        with pytest.raises(BullseyeError) as refused:
            run_fake(out)
        message = str(refused.value)
        assert "\n" not in message
        assert f"in use by pid {holder.pid} on {host_name()}" in message
        assert not list(out.rglob("*.done"))  # it did none of the work
    finally:
        holder.kill()  # as kill -9 would: the kernel drops the lock with the process
        holder.wait()
    run_fake(out)
    assert len(list(out.rglob("*.done"))) == len(pipeline.plan(TINY))


def test_the_lock_nests_in_one_process_and_is_released_at_the_end(tmp_path):
    with rundir.locked(tmp_path), rundir.locked(tmp_path):
        pass
    with rundir.locked(tmp_path):  # the inner release did not drop the outer lock
        probe = subprocess.run(
            [sys.executable, "-c", _HOLDER.replace("time.sleep(120)", "pass"), str(tmp_path)],
            capture_output=True,
            text=True,
        )
        assert probe.returncode != 0 and "in use by pid" in probe.stderr
    assert (
        "locked"
        in subprocess.run(
            [sys.executable, "-c", _HOLDER.replace("time.sleep(120)", "pass"), str(tmp_path)],
            capture_output=True,
            text=True,
        ).stdout
    )


def _temporary(directory, name, mtime=None):
    path = Path(directory) / name
    path.write_bytes(b"half")
    if mtime is not None:
        os.utime(path, (mtime, mtime))
    return path


def _dead_pid():
    return int(
        subprocess.run(
            [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
        ).stdout
    )


def test_stale_temporaries_are_judged_per_host_and_a_reused_pid_is_seen(tmp_path):
    if not Path("/proc/self/stat").exists():
        pytest.skip("the start time of a process is read from /proc")
    me, long_ago = os.getpid(), 978307200.0  # 2001: before this process started
    # Its pid is alive (this process), but this process started after the file was last
    # written, so the writer that named it is gone: the pid was reused.
    reused = _temporary(tmp_path, f".a.h5.{host_name()}.{me}.0123abcd.tmp", long_ago)
    reused_old_name = _temporary(tmp_path, f".b.h5.{me}.tmp", long_ago)  # before 0.9
    live = _temporary(tmp_path, temporary_name("c.h5"))
    dead = _temporary(tmp_path, f".d.h5.{host_name()}.{_dead_pid()}.0123abcd.tmp")
    # Another host's: its processes cannot be seen from here, dead pid or not.
    foreign = _temporary(tmp_path, f".e.h5.otherhost.{_dead_pid()}.0123abcd.tmp", long_ago)
    not_ours = _temporary(tmp_path, ".f.h5.tmp")
    assert [temporary_is_stale(p) for p in (reused, reused_old_name, live, dead)] == [
        True,
        True,
        False,
        True,
    ]
    assert not temporary_is_stale(foreign) and not temporary_is_stale(not_ours)
    rundir.remove_stale_temporaries(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        p.name for p in (live, foreign, not_ours)
    )


def test_temporaries_carry_host_pid_and_a_token():
    first, second = temporary_name("x.h5"), temporary_name("x.h5")
    assert first.startswith(f".x.h5.{host_name()}.{os.getpid()}.") and first.endswith(".tmp")
    assert first != second  # two writers in one process never share a name


def _write_output(task, inputs, out):
    Path(out).write_text("made")
    return {"value": 1}


def test_a_task_run_outside_the_run_writes_no_record(tmp_path):
    # An orphan (a remote Dask worker whose run died) may finish a task: its output must
    # never count as finished, so the worker writes no record; the run's process does.
    task = Task("statistics", "statistics/x", "statistics/x.npz", {"a": 1}, key="k1")
    record = rundir.execute_task(tmp_path, task, [], functions={"statistics": _write_output})
    assert (tmp_path / "statistics/x.npz").read_text() == "made"
    assert not rundir.record_path(tmp_path / "statistics/x.npz").exists()
    assert not rundir.is_done(tmp_path, task)
    assert record["host"] == host_name() and record["pid"] == os.getpid()
    rundir.write_record(tmp_path, task, record)
    assert rundir.is_done(tmp_path, task)


def test_records_of_a_pool_run_name_the_workers_and_are_written_by_the_run(tmp_path):
    with ProcessExecutor(2, threads=1) as executor:
        pipeline.run(TINY, tmp_path, executor=executor, quiet=True, functions=FAKE, collect=False)
    records = [json.loads(p.read_text()) for p in tmp_path.rglob("*.done")]
    assert len(records) == len(pipeline.plan(TINY))
    assert {r["host"] for r in records} == {host_name()}
    assert os.getpid() not in {r["pid"] for r in records}  # ran in the workers
    assert f"pid {os.getpid()} on {host_name()}" in (tmp_path / rundir.LOCK_NAME).read_text()


def test_a_file_system_without_locks_runs_unlocked(tmp_path, monkeypatch):
    import errno
    import fcntl

    def no_locks(*args):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "lockf", no_locks)
    with rundir.locked(tmp_path):
        pass  # no error: as before 0.9
