"""Benchmark: 2LPT initial conditions against their floor (noise + FFTs).

``initial_conditions`` at n^3 draws n^3 normals and does 2 forward and 13
inverse single-precision real 3-D FFTs (delta, 6 Hessian terms, 3 + 3
displacement components). The floor is exactly that work measured in the same
run; the rest is element-wise multiplication and copies. Peak memory is the
resident-set high-water mark of a fresh process per size, minus its baseline
after imports.

Run: python benchmarks/bench_ic.py [n ...]   (default 128 256)
"""

import json
import os
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
import numpy as np
from bullseye import _fft
from bullseye.sim.cosmology import PAPER_HIGH
from bullseye.sim.ic import initial_conditions

n = int(sys.argv[1])
initial_conditions(8, 10.0, PAPER_HIGH, 0, 0.05)  # warm imports and caches
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
t0 = time.perf_counter()
ic = initial_conditions(n, n * 4.0 / 3.0, PAPER_HIGH, 1, 0.05)
t_ic = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - base
del ic
best = []
for _ in range(2):
    t0 = time.perf_counter()
    noise = np.random.Generator(np.random.PCG64(1)).standard_normal((n, n, n), dtype=np.float32)
    k = _fft.rfftn(noise)
    for _ in range(13):
        _fft.irfftn(k, noise.shape)
    _fft.rfftn(noise)
    best.append(time.perf_counter() - t0)
print(json.dumps({"n": n, "ic_s": t_ic, "floor_s": min(best), "peak_mb": peak}))
"""


def main(sizes):
    rows = []
    for n in sizes:
        out = subprocess.run(
            [sys.executable, "-c", CHILD, str(n)], capture_output=True, text=True, check=True
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(
        "| n^3 | initial_conditions (s) | floor: noise + 15 FFTs (s) | ratio | peak memory (MB) |"
    )
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['n']}^3 | {r['ic_s']:.2f} | {r['floor_s']:.2f} | "
            f"{r['ic_s'] / r['floor_s']:.2f} | {r['peak_mb']:.0f} |"
        )
    return rows


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [128, 256])
    print(f"load average after the run: {os.getloadavg()[0]:.2f} (other work shares the cores)")
