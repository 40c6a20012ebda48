"""Slices per second for the whole per-slice computation of ``bullseye measure``.

Per 256 x 256 slice: void and structure mean path lengths and counts along
both directions at 50 filling factors (0.01 .. 0.5), and both spanning filling
factors. The floor, measured in the same run, is one ``numpy.argsort`` of each
slice: the ordering that any exact threshold or percolation sweep needs.

Run: ``python benchmarks/bench_slice_stats.py [--slices 96] [--threads 1 2]``.
"""

import argparse
import os
import time

import numpy as np
from scipy import ndimage

from bullseye.fields.geometry import ArrayLines
from bullseye.stats.measure import measure_slices
from bullseye.stats.paths import _curve, _line_values
from bullseye.stats.percolation import _descending_order, _spanning_pair
from bullseye.stats.thresholds import filling_factor_thresholds


def make_slices(n_slices, n, seed=0):
    """Gaussian random slices smoothed on 1.75 cells (lambda = r0 / 2 for r0 ~ 3.5 cells)."""
    rng = np.random.default_rng(seed)
    return np.stack(
        [
            ndimage.gaussian_filter(rng.standard_normal((n, n)), 1.75, mode="wrap")
            for _ in range(n_slices)
        ]
    ).astype(np.float32)


def best_of(repeats, fn):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--slices", type=int, default=96)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    slices = make_slices(args.slices, args.size)
    phi = np.linspace(0.01, 0.5, 50)
    measure_slices(slices[:2], 1, phi, threads=1)  # compile / load the numba cache

    def floor():
        for s in slices:
            np.argsort(s.astype(np.float64), axis=None)

    floor_time = best_of(args.repeats, floor)
    print(f"cpus={os.cpu_count()} slices={args.slices} size={args.size} filling factors=50")
    print(f"floor (one argsort per slice): {args.slices / floor_time:8.1f} slices/s")
    # Where one slice's time goes (one thread): sort, 2 path curves, the spanning sweep.
    field = slices[0].astype(np.float64)
    order = _descending_order(field)
    thresholds = filling_factor_thresholds(field, phi)
    parts = {
        "argsort": lambda: np.argsort(field, axis=None),
        "packed-key order": lambda: _descending_order(field),
        "path curves (2 directions)": lambda: [
            _curve(_line_values(field, ArrayLines(a, 4)), thresholds) for a in (0, 1)
        ],
        "spanning sweep": lambda: _spanning_pair(field, False, order),
    }
    for name, fn in parts.items():
        fn()
        print(f"  per slice, {name}: {1e3 * best_of(5 * args.repeats, fn):.2f} ms")
    # CPU time, less sensitive than wall time to other work on a shared machine.
    cpu = []
    for _ in range(args.repeats):
        start = time.process_time()
        measure_slices(slices, 1, phi, threads=1)
        cpu.append(time.process_time() - start)
    print(f"measure_slices threads=1, CPU time: {1e3 * min(cpu) / args.slices:.2f} ms per slice")
    for threads in args.threads:
        t = best_of(
            args.repeats, lambda threads=threads: measure_slices(slices, 1, phi, threads=threads)
        )
        print(
            f"measure_slices threads={threads}: {args.slices / t:8.1f} slices/s "
            f"({t / floor_time:.1f} x floor); paper's 3456 slices in {3456 * t / args.slices:.1f} s"
        )


if __name__ == "__main__":
    main()
