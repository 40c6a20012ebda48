"""Wall time of ``bullseye estimate`` on a run directory against the floor of reading it.

Usage::

    python benchmarks/estimate_speed.py RUN_DIR [--calibration FILE.h5] [--models A,B]

RUN_DIR is a finished ``bullseye run`` directory (the quick preset by default). Times
:func:`bullseye.inference.estimate.estimate` of the models given (default the quick
preset's flat ones, ``high,high_biased``: its ``low`` model is open, which a flat
calibration refuses), every statistic set, figures off, the CSV into a temporary
directory, against the floor it cannot go below: reading the run's per-realization
summaries (:func:`bullseye.inference.summaries.study_summaries`, the Kaiser betas cached
by the first call). Prints both (best of ``--repeat``, seconds) and their ratio. The
issue's budget is 10 s with the shipped calibration.
"""

import argparse
import tempfile
import time
from pathlib import Path

from bullseye.inference.estimate import estimate
from bullseye.inference.summaries import study_summaries
from bullseye.study import config as config_module


def best_of(repeat, function):
    """Shortest wall time (s) of ``repeat`` calls of ``function``."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--calibration", default=None, help="default: the shipped one")
    parser.add_argument("--models", default="high,high_biased", help="comma-separated")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    config = config_module.load(args.run_dir / "config.toml")
    models = args.models.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        output = Path(tmp) / "estimate.csv"

        def run_estimate():
            return estimate(
                args.run_dir, calibration=args.calibration, output=output, figures=False
            )

        rows = len(run_estimate().rows)  # also caches the Kaiser betas
        full = best_of(args.repeat, run_estimate)
    floor = best_of(args.repeat, lambda: study_summaries(args.run_dir, config, models=models))
    print(f"estimate ({len(models)} models, {rows} rows): {full:.3f} s")
    print(f"floor (study_summaries, reading the run): {floor:.3f} s")
    print(f"ratio: {full / floor:.1f}")


if __name__ == "__main__":
    main()
