import os
import signal

import pytest

from bullseye import BullseyeError
from bullseye.study.executor import InlineExecutor, ProcessExecutor, make_executor


def square_with_pid(x):
    return x * x, os.getpid()


def fail_on_three(x):
    if x == 3:
        raise BullseyeError("three is not allowed")
    return x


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
        assert all(a.startswith("tcp://127.0.0.1:") for a in ex.client.scheduler_info()["workers"])
        results = dict(ex.map_unordered(die_once, [(marker, i) for i in range(4)]))
        assert results == {i: i + 1 for i in range(4)}
        with pytest.raises(BullseyeError, match="three"):
            list(ex.map_unordered(fail_on_three, [(i,) for i in range(5)]))
    assert os.path.exists(marker)
