"""The first ``bullseye run`` on a fresh machine, and a run with nothing left to do (issue 24).

Usage::

    python benchmarks/bench_first_run.py [--preset quick] [--dir /tmp] [--repeat 3]

Each run is ``python -m bullseye run --preset P --out DIR`` in a fresh process, as a user
types it; its stderr is kept to count the compile lines. Measured in one call, in order:

1. cold: a fresh run directory with an empty numba cache (``NUMBA_CACHE_DIR`` pointed at an
   empty temporary directory), as on a fresh clone;
2. warm, the floor of the first: a fresh run directory with the cache the cold run filled,
   so the same work without compiling;
3. nothing to do, ``--repeat`` times, into the warm run's directory; its floor is a process
   that imports what a rerun must (the study's config and pipeline) and exits.

Targets: cold under 30 s on 2 cores; nothing to do under 3 s.
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed(argv, env):
    """(wall seconds, stderr) of one run of ``argv``."""
    start = time.perf_counter()
    done = subprocess.run(argv, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode:
        raise SystemExit(done.stderr)
    return seconds, done.stderr


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--dir", default=None)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        tmp = Path(tmp)
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp / "numba-cache")}
        run = [sys.executable, "-m", "bullseye", "run", "--preset", args.preset, "--out"]
        cold, cold_err = timed([*run, str(tmp / "cold")], env)
        warm, _ = timed([*run, str(tmp / "warm")], env)
        again = [timed([*run, str(tmp / "warm")], env)[0] for _ in range(args.repeat)]
        floor_code = "import bullseye.study.config, bullseye.study.pipeline"
        floor = [timed([sys.executable, "-c", floor_code], env)[0] for _ in range(args.repeat)]
    print(f"preset {args.preset}, {os.cpu_count()} cores")
    print("| run | wall (s) | floor (s) | ratio |")
    print("| --- | --- | --- | --- |")
    print(f"| first run, empty numba cache | {cold:.1f} | {warm:.1f} (warm cache) | "
          f"{cold / warm:.2f} |")  # fmt: skip
    rerun, base = statistics.median(again), statistics.median(floor)
    print(f"| nothing to do (median of {args.repeat}) | {rerun:.2f} | {base:.2f} (imports) | "
          f"{rerun / base:.2f} |")  # fmt: skip
    print("compile lines of the first run:")
    for line in cold_err.splitlines():
        if line.startswith("numba:"):
            print(f"  {line}")


if __name__ == "__main__":
    main()
