"""The numba kernels of a run and the line saying that they compile once (study/kernels.py)."""

import os
import subprocess
import sys

from bullseye.study import kernels, pipeline


def test_every_listed_kernel_is_a_cached_numba_entry_point():
    for stage, names in kernels.STAGE_KERNELS.items():
        assert stage in (*pipeline.STAGES, "estimate"), stage
        for name in names:
            dispatcher = kernels._dispatcher(name)
            assert type(dispatcher._cache).__name__ == "FunctionCache", name  # cache=True
            # an inline="always" function has no machine code of its own to cache
            assert dispatcher.targetoptions.get("inline", "never") != "always", name


def test_an_empty_cache_is_announced_once_per_kernel(tmp_path):
    probe = (
        "from bullseye.study import kernels\n"
        "print(len(kernels.cold_kernels(kernels.STAGE_KERNELS)))\n"
        "print(kernels.compile_note(['simulate', 'statistics']))\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty")}
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    count, note = out.stdout.splitlines()
    unique = {k for names in kernels.STAGE_KERNELS.values() for k in names}
    assert int(count) == len(unique)
    n = len(kernels.STAGE_KERNELS["simulate"]) + len(kernels.STAGE_KERNELS["statistics"])
    assert note == (
        f"numba: compiling {n} kernels (simulate, statistics) on first use; this happens "
        f"once: they are cached in {tmp_path / 'empty'} for every later run"
    )


def test_after_a_run_its_kernels_are_cached_and_nothing_is_announced(tiny_run):
    # The tiny run (real tasks, this process's numba cache) called every kernel its stages
    # list: none may stay cold, or every later run would repeat the line. The estimate's
    # kernels are not the study's.
    assert kernels.cold_kernels(pipeline.STAGES) == []
    assert kernels.compile_note(pipeline.STAGES) is None


def _signatures(names):
    return {name: list(kernels._dispatcher(name).signatures) for name in names}


def test_compiling_ahead_gives_the_kernels_the_types_of_the_run(tiny_run):
    # The tiny run's tasks compiled (or loaded) their kernels in this process; compiling
    # ahead on the synthetic box must find every one of them already there: a new
    # specialisation would be compiled in the second process for nothing.
    names = [k for s in ("bias", "slices", "statistics") for k in kernels.STAGE_KERNELS[s]]
    names.append(kernels.KICK)
    before = _signatures(names)
    assert all(before.values()), before
    done = kernels.compile_ahead(tiny_run[0] / "config.toml")
    assert done == ["kick", "bias", "slices", "statistics", "multipoles"]  # none failed
    assert _signatures(names) == before
    # the estimate's kernels, which the study does not call, compiled for this box
    assert all(_signatures(kernels.STAGE_KERNELS["estimate"]).values())


def test_compiling_ahead_starts_only_with_work_and_time_for_it(tiny_run, tmp_path):
    # Against an empty cache: a process while simulations run; none without a simulation
    # to compile it during. (What it compiles: the test above, in this process.)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    probe = (
        f"config = {str(tiny_run[0] / 'config.toml')!r}\n"
        "from bullseye.study import kernels\n"
        "print(kernels.start_compile_ahead(config, {'statistics', 'slices'}))\n"
        "process = kernels.start_compile_ahead(config, {'simulate', 'statistics'})\n"
        "process.kill()\n"
        "print(process.wait())\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == ["None", "-9"]


class _Running:
    """A stand-in compile-ahead process that ends after ``polls`` polls."""

    def __init__(self, polls):
        self.polls, self.waited = polls, False

    def poll(self):
        self.polls -= 1
        return None if self.polls > 0 else 0

    def wait(self):
        self.waited = True
        return 0


def test_a_stage_waits_for_its_own_kernels_and_not_for_the_rest(tiny_run, tmp_path):
    # the stages listed are the study's after its simulations (the halos and tracers,
    # whose kernels are not compiled ahead, wait for the process to end)
    assert set(kernels.STAGE_NEEDS) <= set(pipeline.STAGES) - {"simulate", "halos", "tracers"}
    # cached here (the tiny run called them): statistics runs while the process goes on
    running = _Running(10**6)
    kernels.wait_for_kernels(running, "statistics", poll=0)
    assert running.polls == 10**6 - 1 and not running.waited
    # a stage the table does not know waits for the process to end
    kernels.wait_for_kernels(running, "unknown")
    assert running.waited
    # against an empty cache a stage waits as long as the process runs
    probe = (
        "from bullseye.study import kernels\n"
        "from test_kernels import _Running\n"
        "running = _Running(5)\n"
        "kernels.wait_for_kernels(running, 'slices', poll=0)\n"
        "print(running.polls, running.waited)\n"
    )
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": str(tmp_path / "empty"),
        "PYTHONPATH": os.pathsep.join(
            [os.path.dirname(__file__), os.environ.get("PYTHONPATH", "")]
        ),
    }
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["0", "False"]
