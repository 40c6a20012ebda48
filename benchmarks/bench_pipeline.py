"""Wall time and peak memory of ``bullseye run`` by stage.

Usage::

    python benchmarks/bench_pipeline.py --preset paper --out /tmp/bench-paper [--realizations N]

Runs the pipeline in this process (the default ``--workers 1``: one process,
numba and FFTs on every core) and samples this process's resident memory
(``VmRSS``) every 50 ms, attributing each sample to the stage running then
(the pipeline logs a line as each stage starts). Prints one Markdown row per
stage: seconds, tasks, peak RSS (MiB).

Floor, measured in the same run: the FFTs the PM solver cannot avoid, one
forward and three inverse real FFTs of the n_side^3 float32 mesh per force
evaluation (steps + 1 per run), times the number of runs.

A rerun into the same ``--out`` resumes; use a fresh directory to time it all.
"""

import argparse
import logging
import threading
import time
from pathlib import Path

import numpy as np

from bullseye._fft import irfftn, rfftn
from bullseye.study import config as cfg
from bullseye.study import pipeline


def rss_mib():
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


class StageMemory(logging.Handler):
    """Peak RSS per stage, from a sampling thread and the pipeline's stage log lines."""

    def __init__(self):
        super().__init__()
        self.stage = "start"
        self.peak = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def emit(self, record):
        message = record.getMessage()
        head = message.split(":", 1)[0]
        if head in (*pipeline.STAGES, "tables, figures"):
            self.stage = head
        elif message.startswith("done in"):
            self.stage = "done"

    def _sample(self):
        while not self._stop.is_set():
            value = rss_mib()
            self.peak[self.stage] = max(self.peak.get(self.stage, 0.0), value)
            time.sleep(0.05)

    def __enter__(self):
        logging.getLogger("bullseye.run").addHandler(self)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        logging.getLogger("bullseye.run").removeHandler(self)


def fft_floor(n_side, evaluations, repeat=2):
    """Seconds of (1 rfftn + 3 irfftn) of an n^3 float32 mesh, times ``evaluations``."""
    mesh = np.random.default_rng(0).normal(size=(n_side,) * 3).astype(np.float32)
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        field_k = rfftn(mesh)
        for _ in range(3):
            irfftn(field_k, mesh.shape)
        best = min(best, time.perf_counter() - t)
    return best * evaluations, best


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--realizations", type=int)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    config = cfg.with_overrides(cfg.preset(args.preset), realizations=args.realizations)
    s = config.simulation
    runs = 2 * config.realizations
    floor, per_evaluation = fft_floor(s.n_side, runs * (s.steps + 1))
    with StageMemory() as memory:
        t = time.perf_counter()
        manifest = pipeline.run(config, args.out, quiet=False)
        wall = time.perf_counter() - t
    print(
        f"\n{args.preset}: {s.n_side}^3 in {s.box_size} Mpc/h, {config.realizations} realizations"
    )
    print("| stage | seconds | tasks run | peak RSS (MiB) |")
    print("| --- | --- | --- | --- |")
    for stage, info in manifest["stages"].items():
        key = stage if stage in memory.peak else "done"
        ran = info.get("ran", "")
        peak = memory.peak.get(key, float("nan"))
        print(f"| {stage} | {info['seconds']:.1f} | {ran} | {peak:.0f} |")
    print(f"| whole run | {wall:.1f} | | {max(memory.peak.values()):.0f} |")
    print(
        f"\nFFT floor of the simulate stage: {floor:.1f} s ({runs} runs x {s.steps + 1} force "
        f"evaluations x {per_evaluation:.3f} s); simulate / floor = "
        f"{manifest['stages'].get('simulate', {}).get('seconds', float('nan')) / floor:.1f}"
    )


if __name__ == "__main__":
    main()
