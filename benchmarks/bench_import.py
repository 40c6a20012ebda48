"""Benchmark `bullseye import` on a synthetic multi-file Gadget-2 snapshot: peak memory and time.

Writes an n^3-particle snapshot split over several format-1 files (kpc/h,
uint32 ids), imports it in a fresh subprocess, and reports that process's peak
resident memory against the size of the particle data (32 bytes a particle in
bullseye's format) and against an idle process that only imports bullseye.
The time floor, measured in the same run, is a plain copy of the same bytes:
reading every file with numpy and writing an HDF5 file of the output's size.

    python benchmarks/bench_import.py [--n-side 128] [--files 8] [--dir /tmp]
"""

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _writers import gadget2_blocks, gadget2_header, write_gadget2  # noqa: E402

CHILD = """
import sys, time
import bullseye.snapshots.importers

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1])

# Reset the peak-RSS mark (Linux: clear_refs 5) so that memory freed after
# importing bullseye (numba compilation) does not count.
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
base = status("VmRSS:")
t = time.perf_counter()
ic = sys.argv[3] if len(sys.argv) > 3 else None
bullseye.snapshots.importers.import_snapshot(
    sys.argv[1], sys.argv[2], initial_conditions=ic, load=False
)
seconds = time.perf_counter() - t
print(seconds, base, status("VmHWM:"))
"""


def child(*args):
    """(seconds, MiB after importing bullseye, peak MiB) of an import in a fresh process."""
    out = subprocess.run([sys.executable, "-c", CHILD, *args], capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(out.stderr)
    seconds, base_kib, peak_kib = out.stdout.split()
    return float(seconds), int(base_kib) / 1024, int(peak_kib) / 1024


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-side", type=int, default=128)
    parser.add_argument("--files", type=int, default=8)
    parser.add_argument("--dir", default=None)
    parser.add_argument(
        "--with-ic", action="store_true", help="also rebuild delta_linear from an IC set"
    )
    args = parser.parse_args()
    n = args.n_side**3
    box = 1000.0 * args.n_side * 2  # 2 Mpc/h per particle spacing, in kpc/h
    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        tmp = Path(tmp)
        rng = np.random.default_rng(0)
        for i, part in enumerate(np.array_split(np.arange(n, dtype=np.uint64), args.files)):
            m = len(part)
            pos = rng.uniform(0, box, (m, 3)).astype(np.float32)
            vel = rng.normal(0, 300, (m, 3)).astype(np.float32)
            head = gadget2_header(
                [0, m, 0, 0, 0, 0],
                [0, n, 0, 0, 0, 0],
                [0, 1, 0, 0, 0, 0],
                1.0,
                box,
                0.3,
                0.7,
                0.7,
                args.files,
            )
            write_gadget2(tmp / f"snap_000.{i}", head, gadget2_blocks(pos, vel, part + 1))
            del pos, vel
        if args.with_ic:
            side, cell = args.n_side, box / args.n_side
            for i, part in enumerate(np.array_split(np.arange(n, dtype=np.uint64), args.files)):
                m = len(part)
                q = np.stack(np.unravel_index(part, (side,) * 3), 1) * cell
                pos = (q + rng.normal(0, 0.1 * cell, (m, 3))).astype(np.float32) % np.float32(box)
                head = gadget2_header(
                    [0, m, 0, 0, 0, 0],
                    [0, n, 0, 0, 0, 0],
                    [0, 1, 0, 0, 0, 0],
                    0.02,
                    box,
                    0.3,
                    0.7,
                    0.7,
                    args.files,
                )
                write_gadget2(tmp / f"ics.{i}", head, gadget2_blocks(pos, 0 * pos, part + 1))
                del pos, q
        data_mib = n * 32 / 2**20

        t = time.perf_counter()
        for i in range(args.files):
            np.fromfile(tmp / f"snap_000.{i}", dtype=np.uint8)
        with h5py.File(tmp / "floor.h5", "w") as f:
            f.create_dataset("x", data=np.zeros(n * 8, np.float32))
        floor = time.perf_counter() - t

        extra = [str(tmp / "ics")] if args.with_ic else []
        seconds, idle_rss, rss = child(str(tmp / "snap_000"), str(tmp / "out.h5"), *extra)
    print(
        f"{'with IC delta_linear: ' if args.with_ic else ''}"
        f"{args.n_side}^3 particles in {args.files} Gadget-2 files, "
        f"particle data {data_mib:.0f} MiB"
    )
    print(
        f"import: {seconds:.2f} s "
        f"(floor: read + write the bytes {floor:.2f} s, ratio {seconds / floor:.1f})"
    )
    print(
        f"peak RSS {rss:.0f} MiB; after importing bullseye {idle_rss:.0f} MiB; "
        f"import's own {rss - idle_rss:.0f} MiB = {(rss - idle_rss) / data_mib:.2f} x particle data"
    )


if __name__ == "__main__":
    main()
