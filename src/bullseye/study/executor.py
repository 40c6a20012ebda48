"""One executor interface for the pipeline's tasks: this process, local processes, or Dask.

The pipeline hands a stage's independent tasks to :meth:`Executor.map_unordered`
and gets ``(index, result)`` pairs back as they finish. Tasks are plain
module-level functions whose arguments and results are small (paths, dicts):
the data travel through files in the run directory, so a Dask cluster needs
that directory on a file system its workers share.

- :class:`InlineExecutor` (``--workers 1``): one task after another in this process.
- :class:`ProcessExecutor` (``--workers N``): N local processes (``spawn``, so no
  thread pool is forked), each given ``cores // N`` threads. A worker killed
  mid-task (out of memory, ``kill -9``) breaks the pool; the pool is rebuilt
  and the unfinished tasks are run again, up to ``retries`` times.
- :class:`DaskExecutor` (``--scheduler ADDRESS`` or ``--dask-local N``): a
  ``distributed`` client. The scheduler re-runs the tasks of a worker that dies.

Workers end with the run: a local pool's worker, and a ``--dask-local`` worker, kills
itself when the process that started it dies (even by ``kill -9``), so no orphan goes
on writing into the run directory (:data:`_END_WITH_PARENT`, :func:`_watch_process`). A
remote Dask worker cannot be tied to this process; the run's own process alone writes the ``.done``
records (:func:`bullseye.study.rundir.write_record`), so an orphan's output is never
taken as finished. ``--dask-local`` talks TLS with certificates made for the run
(``distributed``'s ``Security.temporary()``), so that other users of a shared host
cannot submit work to its scheduler.

Results do not depend on the executor: every task is deterministic given its
arguments, and the numerical kernels are bit-identical for any thread count.

Errors: a task's :class:`OSError` (a full disk, a lost mount; also h5py's
RuntimeError reports of one) becomes a one-line :class:`BullseyeError` naming its
file in the process that ran the task, so that the same one line comes back from
any executor. When a task fails, the others
already started finish before the error is raised (a local pool cancels those
not started; Dask lets every submitted task finish): none is left writing, each
has renamed its complete output or removed its temporary file, and a rerun
resumes from what they finished.
"""

import concurrent.futures
import logging
import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures.process import BrokenProcessPool

from .._errors import BullseyeError, hide_hdf5_teardown_reports, os_error_message, system_error
from .._io import process_alive


def _set_threads(threads):
    """Give this process's numba kernels and FFTs ``threads`` threads."""
    from .. import _fft

    _fft.set_workers(threads)
    os.environ["BULLSEYE_THREADS"] = str(threads)
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        return
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))


#: Linux's prctl option that sends a signal to a process when its parent dies.
_PR_SET_PDEATHSIG = 1

#: How often (s) a worker's watchdog checks that its parent is alive.
WATCHDOG_SECONDS = 0.5


def _watch_process(pid):
    """Kill this process once process ``pid`` (the run's) has ended; at once if it had
    ended before the watch began."""
    while process_alive(pid):
        time.sleep(WATCHDOG_SECONDS)
    os.kill(os.getpid(), signal.SIGKILL)


#: A local pool worker's initializer, run by ``exec`` (a builtin, so unpickling it imports
#: nothing): it runs before the worker first imports bullseye, which takes seconds on a
#: busy machine, seconds in which the parent may die. Linux's ``PR_SET_PDEATHSIG``
#: SIGKILLs the worker when its parent dies (mid-task: no further write). The signal is
#: tied to the thread that started the worker, the pool's caller, which lives as long as
#: the pool does. The parent may have died before the call, which the signal does not
#: catch: then ``getppid`` names the reaper, not the parent, and the worker ends here.
#: Where the signal is not available, a daemon thread checks ``getppid`` instead
#: (a ``getppid`` loop written out: this runs before bullseye is importable).
_END_WITH_PARENT = """
import ctypes, os, signal, sys, threading, time
parent, armed = {parent_pid}, False
if sys.platform.startswith("linux"):
    try:
        armed = ctypes.CDLL(None).prctl({option}, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        pass
if os.getppid() != parent:
    os.kill(os.getpid(), signal.SIGKILL)
if not armed:
    def watch():
        while os.getppid() == parent:
            time.sleep({seconds})
        os.kill(os.getpid(), signal.SIGKILL)
    threading.Thread(target=watch, daemon=True).start()
"""


def _end_with_parent_code(parent_pid):
    """The source of :data:`_END_WITH_PARENT` for a pool started by ``parent_pid``."""
    return _END_WITH_PARENT.format(
        parent_pid=int(parent_pid), option=_PR_SET_PDEATHSIG, seconds=WATCHDOG_SECONDS
    )


def start_guarded_python(statement):
    """Run ``statement`` in a fresh Python that ends with this process (the pool workers'
    guard, before anything is imported: issue 23, nothing of a killed run is left running),
    importing this bullseye wherever it was imported from (a checkout without an install);
    its input and output discarded. Returns the :class:`subprocess.Popen`."""
    import subprocess
    import sys
    from pathlib import Path

    package_root = str(Path(__file__).resolve().parents[2])
    path = os.pathsep.join(p for p in (package_root, os.environ.get("PYTHONPATH")) if p)
    return subprocess.Popen(
        [sys.executable, "-c", _end_with_parent_code(os.getpid()) + statement],
        env={**os.environ, "PYTHONPATH": path},
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _call(fn, args, threads):
    """Run one task in a worker with its share of the cores; an OSError becomes one line."""
    if threads:
        _set_threads(threads)
    hide_hdf5_teardown_reports()
    try:
        return fn(*args)
    except (OSError, RuntimeError) as exc:
        error = system_error(exc)
        if error is None:
            raise
        # Here, not in the caller: the line travels back from any worker as it is.
        raise BullseyeError(os_error_message(error)) from None


class Executor:
    """Base class: runs independent tasks and yields their results as they finish."""

    #: Shown in the log and the manifest.
    description = "executor"

    def map_unordered(self, fn, items):
        """Run ``fn(*args)`` for each ``args`` tuple of ``items``.

        Yields ``(index, result)`` in order of completion. An exception raised
        by a task propagates once the tasks already started (on Dask: submitted)
        have finished; a :class:`BullseyeError` stays one, an :class:`OSError`
        becomes one.
        """
        raise NotImplementedError

    def close(self):
        """Release workers."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class InlineExecutor(Executor):
    """Run every task in this process, in order."""

    description = "this process"

    def map_unordered(self, fn, items):
        for i, args in enumerate(items):
            yield i, _call(fn, args, None)


class ProcessExecutor(Executor):
    """A pool of ``workers`` local processes.

    Parameters
    ----------
    workers : int
        Number of processes.
    threads : int or None
        Threads per process (numba and FFT); default ``cpu_count // workers``, at least 1.
    retries : int
        How many times the pool is rebuilt after a worker died, before giving up.
    """

    def __init__(self, workers, threads=None, retries=2):
        if workers < 1:
            raise BullseyeError(f"--workers: must be at least 1, got {workers}")
        self.workers = int(workers)
        self.threads = threads or max(1, (os.cpu_count() or 1) // self.workers)
        self.retries = retries
        self.description = f"{self.workers} local processes x {self.threads} threads"
        self._pool = None

    def _new_pool(self):
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=exec,  # _END_WITH_PARENT: before the worker imports bullseye
            initargs=(_end_with_parent_code(os.getpid()),),
        )
        return self._pool

    def map_unordered(self, fn, items):
        items = list(items)
        pending = set(range(len(items)))
        breaks = 0
        pool = self._pool or self._new_pool()
        while pending:
            futures = {pool.submit(_call, fn, items[i], self.threads): i for i in sorted(pending)}
            try:
                for future in concurrent.futures.as_completed(futures):
                    i = futures[future]
                    result = future.result()
                    pending.discard(i)
                    yield i, result
            except BrokenProcessPool:
                breaks += 1
                if breaks > self.retries:
                    raise BullseyeError(
                        f"a worker process died {breaks} times (out of memory?); "
                        "rerun with fewer --workers"
                    ) from None
                pool = self._new_pool()
            except Exception:
                for future in futures:
                    future.cancel()  # those not yet handed to a worker
                concurrent.futures.wait(futures)
                raise

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def _end_with_parent_plugin(distributed, parent_pid):
    """A Dask worker plugin: the worker ends when the run's process dies (a watchdog on
    its liveness, every :data:`WATCHDOG_SECONDS`).

    Only the watchdog: a worker is started from a thread of its nanny's, and
    ``PR_SET_PDEATHSIG`` fires when that thread ends, not the process. (Defined here,
    as ``distributed`` is optional; cloudpickle sends the class by value.)
    """

    class EndWithParent(distributed.WorkerPlugin):
        def setup(self, worker):
            # The run's process by its liveness, not as this worker's parent: where the
            # workers are started from (a nanny's thread, a forkserver) is Dask's choice.
            threading.Thread(target=_watch_process, args=(parent_pid,), daemon=True).start()

    return EndWithParent()


class DaskExecutor(Executor):
    """Tasks on a Dask distributed cluster.

    Parameters
    ----------
    scheduler : str or None
        Address of a running scheduler (``tcp://host:8786``).
    local_workers : int or None
        Start a ``LocalCluster`` of this many single-threaded worker processes
        on 127.0.0.1 instead (closed with the executor).
    threads : int or None
        Threads each task may use (numba, FFT); default ``cpu_count // local_workers``
        for a local cluster, 1 for a remote one.
    """

    def __init__(self, scheduler=None, local_workers=None, threads=None):
        try:
            import distributed
        except ImportError:
            raise BullseyeError(
                'Dask is not installed: pip install -e ".[dask]" (or drop --scheduler/--dask-local)'
            ) from None
        self._distributed = distributed
        self._cluster = None
        if (scheduler is None) == (local_workers is None):
            raise ValueError("give exactly one of scheduler and local_workers")
        if local_workers is not None:
            if local_workers < 1:
                raise BullseyeError(f"--dask-local: must be at least 1, got {local_workers}")
            self._cluster = distributed.LocalCluster(
                n_workers=int(local_workers),
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",  # any free port, loopback only
                # Loopback is open to every local user: TLS, with a certificate made for
                # this cluster and known only to its processes, keeps them out.
                security=distributed.Security.temporary(),
                protocol="tls://",
                # A task's error comes back through its future as one line; the worker's
                # own "Compute Failed" report of it (level ERROR) is a multi-line duplicate.
                silence_logs=logging.CRITICAL,
            )
            self.threads = threads or max(1, (os.cpu_count() or 1) // int(local_workers))
            self.description = f"Dask LocalCluster, {local_workers} workers on 127.0.0.1 (TLS)"
            self.client = distributed.Client(self._cluster)
            # The nannies live in this process, so a worker's parent is this process.
            plugin = _end_with_parent_plugin(distributed, os.getpid())
            self.client.register_plugin(plugin, name="end-with-parent")
        else:
            self.threads = threads or 1
            try:
                self.client = distributed.Client(scheduler, timeout="20s")
            except OSError as exc:
                raise BullseyeError(f"--scheduler: cannot reach {scheduler} ({exc})") from None
            self.description = f"Dask scheduler {scheduler}"

    def map_unordered(self, fn, items):
        items = list(items)
        futures = {}
        for i, args in enumerate(items):
            future = self.client.submit(_call, fn, args, self.threads, pure=False)
            futures[future] = i
        failed = None
        for future in self._distributed.as_completed(futures):
            if future.status != "finished":
                # Cancelling a task that a worker has started does not stop it, and the
                # cluster may be closed under it: wait for every submitted one instead.
                failed = failed or future
            elif failed is None:
                yield futures[future], future.result()
        if failed is not None:
            failed.result()  # raises the task's error here

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None


def make_executor(workers=1, scheduler=None, dask_local=None):
    """The executor the command line asks for (see the module docstring)."""
    if scheduler is not None and dask_local is not None:
        raise BullseyeError("give --scheduler or --dask-local, not both")
    if scheduler is not None or dask_local is not None:
        return DaskExecutor(scheduler=scheduler, local_workers=dask_local)
    if workers is None or workers == 1:
        return InlineExecutor()
    return ProcessExecutor(workers)
