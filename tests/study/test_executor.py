import errno
import os
import signal
import subprocess
import sys
import time

import pytest

from bullseye import BullseyeError
from bullseye.study.executor import InlineExecutor, ProcessExecutor, make_executor


def square_with_pid(x):
    return x * x, os.getpid()


def fail_on_three(x):
    if x == 3:
        raise BullseyeError("three is not allowed")
    return x


def disk_full(x):
    """An ENOSPC as Python's own writers raise it (naming the file) or h5py's (naming none,
    with the HDF5 error stack, several lines, as its text)."""
    if x == 1:
        raise OSError(errno.ENOSPC, "No space left on device", "/data/run/out_1.npz")
    if x == 2:
        raise OSError(errno.ENOSPC, "Can't close file (file write failed:\n, errno = 28, ...)")
    return x


def slow_unless_first(directory, x):
    """Task 0 fails at once; the others take 0.5 s, leaving a file when they start and end."""
    if x == 0:
        time.sleep(0.1)  # the others have started by now
        raise BullseyeError("task 0 failed")
    open(os.path.join(directory, f"started_{x}"), "w").close()
    time.sleep(0.5)
    open(os.path.join(directory, f"finished_{x}"), "w").close()
    return x


def markers(directory, kind):
    return {name.split("_")[1] for name in os.listdir(directory) if name.startswith(kind)}


def die_once(marker, x):
    """Kill this worker process (SIGKILL, as the OOM killer would) on the first call."""
    if not os.path.exists(marker):
        with open(marker, "w") as f:
            f.write(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return x + 1


def thread_count():
    import numba

    from bullseye import _fft

    return numba.get_num_threads(), _fft.workers()


def test_inline_runs_in_order_in_this_process():
    results = list(InlineExecutor().map_unordered(square_with_pid, [(i,) for i in range(4)]))
    assert [i for i, _ in results] == [0, 1, 2, 3]
    assert all(r == (i * i, os.getpid()) for i, r in results)


def test_process_pool_gives_every_result_once_from_other_processes():
    with ProcessExecutor(2, threads=1) as ex:
        results = dict(ex.map_unordered(square_with_pid, [(i,) for i in range(6)]))
        assert ex.description == "2 local processes x 1 threads"
        assert dict(ex.map_unordered(thread_count, [()])) == {0: (1, 1)}
    assert sorted(results) == list(range(6))
    assert all(results[i][0] == i * i for i in range(6))
    assert all(pid != os.getpid() for _, pid in results.values())


def test_user_errors_propagate_as_bullseye_errors():
    with ProcessExecutor(2, threads=1) as ex, pytest.raises(BullseyeError, match="three"):
        list(ex.map_unordered(fail_on_three, [(i,) for i in range(5)]))


@pytest.mark.parametrize("executor", [InlineExecutor, lambda: ProcessExecutor(2, threads=1)])
def test_os_errors_of_tasks_come_back_as_one_line_naming_the_file(executor):
    with executor() as ex:
        with pytest.raises(BullseyeError) as named:
            list(ex.map_unordered(disk_full, [(1,)]))
        with pytest.raises(BullseyeError) as h5py_like:
            list(ex.map_unordered(disk_full, [(2,)]))
    assert str(named.value) == "/data/run/out_1.npz: No space left on device"
    assert str(h5py_like.value) == "No space left on device"  # the pipeline names its file


def test_a_failed_task_lets_the_running_ones_finish_before_the_error(tmp_path):
    # Nothing of a failed stage may still be writing when the error reaches the caller (it
    # may exit, or close the pool and kill its workers): every task started has finished.
    with ProcessExecutor(1, threads=1) as ex:
        with pytest.raises(BullseyeError, match="task 0 failed"):
            list(ex.map_unordered(slow_unless_first, [(str(tmp_path), i) for i in range(8)]))
        started, finished = markers(tmp_path, "started"), markers(tmp_path, "finished")
    assert started and started == finished
    # The pool hands its worker two tasks ahead (refilled as task 0 ends); the rest were
    # cancelled, not run.
    assert len(started) <= 3


def test_killed_local_worker_is_replaced_and_its_task_redone(tmp_path):
    marker = str(tmp_path / "died")
    with ProcessExecutor(2, threads=1) as ex:
        results = dict(ex.map_unordered(die_once, [(marker, i) for i in range(4)]))
    assert os.path.exists(marker)
    assert results == {i: i + 1 for i in range(4)}


def test_make_executor_choices():
    assert isinstance(make_executor(), InlineExecutor)
    assert isinstance(make_executor(workers=3), ProcessExecutor)
    with pytest.raises(BullseyeError, match="not both"):
        make_executor(scheduler="tcp://127.0.0.1:1", dask_local=2)
    with pytest.raises(BullseyeError, match="at least 1"):
        make_executor(workers=0)


@pytest.mark.slow
def test_dask_local_cluster_redoes_a_killed_workers_task(tmp_path):
    pytest.importorskip("distributed")
    marker = str(tmp_path / "died")
    with make_executor(dask_local=2) as ex:
        assert "127.0.0.1" in ex.description
        # TLS (issue 23): a plain tcp:// connection from another local user is refused.
        assert ex.client.scheduler.address.startswith("tls://127.0.0.1:")
        assert all(a.startswith("tls://127.0.0.1:") for a in ex.client.scheduler_info()["workers"])
        results = dict(ex.map_unordered(die_once, [(marker, i) for i in range(4)]))
        assert results == {i: i + 1 for i in range(4)}
        with pytest.raises(BullseyeError, match="three"):
            list(ex.map_unordered(fail_on_three, [(i,) for i in range(5)]))
        with pytest.raises(BullseyeError, match="^/data/run/out_1.npz: No space left on device$"):
            list(ex.map_unordered(disk_full, [(0,), (1,)]))
        # Dask cannot stop a task a worker has started: every submitted one finishes first.
        with pytest.raises(BullseyeError, match="task 0 failed"):
            list(ex.map_unordered(slow_unless_first, [(str(tmp_path), i) for i in range(6)]))
        assert markers(tmp_path, "started") == markers(tmp_path, "finished") == set("12345")
    assert os.path.exists(marker)


def mark_then_sleep(marker, seconds):
    """Leave ``marker`` (holding this worker's pid), sleep, then leave ``marker.after``."""
    with open(marker, "w") as f:
        f.write(str(os.getpid()))
    time.sleep(seconds)
    open(f"{marker}.after", "w").close()


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie is dead, waiting for its reaper
        return f.read().rsplit(")", 1)[1].split()[0] != "Z"


# The parent: an executor with two workers, each given a task that marks its start, sleeps
# 4 s, then marks its end (the write an orphan would make after its run died).
_PARENT = """
import sys, time
from test_executor import mark_then_sleep
from bullseye.study.executor import make_executor
directory, kind = sys.argv[1], sys.argv[2]
options = {"workers": 2} if kind == "pool" else {"dask_local": 2}
with make_executor(**options) as ex:
    list(ex.map_unordered(mark_then_sleep, [(f"{directory}/task{i}", 4) for i in range(2)]))
"""


@pytest.mark.parametrize("kind", ["pool", pytest.param("dask", marks=pytest.mark.slow)])
def test_workers_end_when_their_parent_is_killed(tmp_path, kind):
    # Issue 23: after a kill -9 of the run, its workers lived on (reparented to init), and the
    # one mid-task went on writing into the run directory.
    if kind == "dask":
        pytest.importorskip("distributed")
    if not sys.platform.startswith("linux"):
        pytest.skip("reads /proc")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(__file__), *sys.path])}
    parent = subprocess.Popen(
        [sys.executable, "-c", _PARENT, str(tmp_path), kind], env=env, stderr=subprocess.DEVNULL
    )
    markers = [tmp_path / f"task{i}" for i in range(2)]
    deadline = time.monotonic() + 120
    while not all(m.exists() and m.read_text() for m in markers):
        assert parent.poll() is None and time.monotonic() < deadline, "the tasks never started"
        time.sleep(0.05)
    workers = [int(m.read_text()) for m in markers]
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    # Each worker was mid-task, 4 s from its last write. The parent-death signal ends a pool
    # worker at once; a Dask worker's watchdog looks every 0.5 s: 3 s is ample for both.
    deadline = time.monotonic() + 3
    while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(pid) for pid in workers), "a worker outlived its parent"
    time.sleep(4.5)  # past the end of the tasks: neither wrote its last file
    assert not list(tmp_path.glob("*.after"))
