"""Wall time of ``bullseye estimate RUN_DIR`` with its figures, against a floor in the same run.

Usage::

    python benchmarks/estimate_speed.py RUN_DIR [--calibration FILE.h5] [--repeat 3] [--pdf]
        [--galaxy]

RUN_DIR is a finished ``bullseye run`` directory (the quick preset: its three models are
all estimated by the shipped calibration). Each repeat runs, one after the other:

- the floor: a fresh Python that imports matplotlib and saves one empty figure (what any
  command that writes a PNG pays before its own work);
- ``python -m bullseye estimate --legacy RUN_DIR`` as a user types it (the 0.8 grid
  calibration, issue 24's target; ``--galaxy`` times the command's default, the galaxy
  calibration, instead, without ``--legacy``): every model and statistic
  set, the posterior and calibration figures (PNG, the command's default; PDF too with
  ``--pdf``; beside the CSV, which goes into a temporary directory) and the report's
  section (RUN_DIR/report.html is rewritten, as the command does).

Interleaving them puts both under the same load, so on a shared machine their ratio is
the number to compare. Both run with Python's bytecode cache on, as an installed package
(or any checkout after its first command) has it: ``PYTHONDONTWRITEBYTECODE`` is dropped
for them, so the warm-up run writes bullseye's ``__pycache__`` (git ignores it; compiling
its modules from source costs about 0.1-0.2 s a command, which matplotlib's cached
bytecode does not pay in the floor). Prints the best wall time of each (seconds), their
ratio, and the CPU seconds of the best (the children's user + system). The target of issue 24 is
under 2 s for the estimate on a quiet machine (docs/benchmarks.md).
"""

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FLOOR = (
    "import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt; "
    "fig = plt.figure(); fig.savefig({path!r})"
)


def timed(command, env):
    """(wall seconds, CPU seconds) of one command, its output discarded."""

    def cpu():
        usage = resource.getrusage(resource.RUSAGE_CHILDREN)
        return usage.ru_utime + usage.ru_stime

    cpu0, start = cpu(), time.perf_counter()
    subprocess.run(command, env=env, check=True, capture_output=True)
    return time.perf_counter() - start, cpu() - cpu0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--calibration", default=None, help="default: the shipped one")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--pdf", action="store_true", help="time `bullseye estimate --pdf`")
    parser.add_argument("--galaxy", action="store_true", help="the galaxy calibration's estimate")
    args = parser.parse_args()
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    src = Path(__file__).resolve().parents[1] / "src"
    env["PYTHONPATH"] = os.pathsep.join([str(src), env.get("PYTHONPATH", "")])
    with tempfile.TemporaryDirectory() as tmp:
        floor = [sys.executable, "-c", FLOOR.format(path=str(Path(tmp) / "empty.png"))]
        command = [sys.executable, "-m", "bullseye", "estimate", str(args.run_dir), "--quiet"]
        if not args.galaxy:
            command += ["--legacy"]
        command += ["--output", str(Path(tmp) / "estimate.csv")]
        if args.calibration:
            command += ["--calibration", args.calibration]
        if args.pdf:
            command += ["--pdf"]
        subprocess.run(command, env=env, check=True, capture_output=True)  # warm file caches
        floors, estimates = [], []
        for _ in range(args.repeat):
            floors.append(timed(floor, env))
            estimates.append(timed(command, env))
    best_floor, best = min(floors), min(estimates)
    print(
        f"floor (import matplotlib, save one empty figure): {best_floor[0]:.2f} s wall, "
        f"{best_floor[1]:.2f} s CPU"
    )
    print(f"bullseye estimate with figures: {best[0]:.2f} s wall, {best[1]:.2f} s CPU")
    print(f"ratio (wall): {best[0] / best_floor[0]:.1f}")


if __name__ == "__main__":
    main()
