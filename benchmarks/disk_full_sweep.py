"""Full-disk sweep: exit statuses of ``bullseye simulate`` on nearly full tmpfs mounts (issue 23).

Usage (as a user who may mount tmpfs, e.g. root in a container)::

    python benchmarks/disk_full_sweep.py [--runs 16] [--n-side 32] [--free 4 8 16 26 64 220]

For each amount of free space (KiB) it mounts a fresh tmpfs, fills it to leave that much
free, runs ``bullseye simulate`` into it ``--runs`` times (each a new process, so HDF5's
teardown runs every time) and counts the exit statuses. Every run must end with status 2
and one line naming the file: 139 (SIGSEGV) was the crash in the interpreter's teardown
after HDF5 failed to close a file, which ``bullseye.cli.main`` now skips through
``os._exit`` (docs/outputs.md, "The exit rule"). Too rare to wait for in the tests (12 of 16
runs at 4-26 KiB free), hence this script. Prints one Markdown row per amount.
"""

import argparse
import collections
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def fill_to(mount, free_kib):
    """Fill ``mount`` with a file so that about ``free_kib`` KiB stay free."""
    stat = os.statvfs(mount)
    spare = stat.f_bavail * stat.f_frsize - free_kib * 1024
    if spare > 0:
        with open(Path(mount) / "filler", "wb") as f:
            f.write(bytes(spare))


def sweep(free_kib, runs, n_side):
    """Exit status -> count, and the stderr lines seen, for one amount of free space."""
    mount = Path(tempfile.mkdtemp(prefix="bullseye-full-"))
    statuses, lines = collections.Counter(), collections.Counter()
    try:
        # 4 MiB: a 32^3 snapshot (1.2 MB) does not fit in what is left once filled.
        subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mount)], check=True)
        fill_to(mount, free_kib)
        for i in range(runs):
            out = mount / f"box{i}.h5"
            done = subprocess.run(
                [sys.executable, "-m", "bullseye", "simulate", str(out), "--n-side",
                 str(n_side), "--steps", "2", "--quiet"],
                capture_output=True, text=True,
            )  # fmt: skip
            status = done.returncode if done.returncode >= 0 else 128 - done.returncode
            statuses[status] += 1
            lines[len(done.stderr.strip().splitlines())] += 1
            out.unlink(missing_ok=True)
    finally:
        subprocess.run(["umount", str(mount)], check=False)
        shutil.rmtree(mount, ignore_errors=True)
    return statuses, lines


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--n-side", type=int, default=32)
    parser.add_argument("--free", type=int, nargs="+", default=[4, 8, 16, 26, 64, 220])
    args = parser.parse_args()
    print("| free (KiB) | runs | exit statuses | stderr lines |\n|---|---|---|---|")
    ok = True
    for free in args.free:
        statuses, lines = sweep(free, args.runs, args.n_side)
        ok &= set(statuses) <= {0, 2} and set(lines) <= {0, 1}
        print(
            f"| {free} | {args.runs} | "
            + ", ".join(f"{k}: {v}" for k, v in sorted(statuses.items()))
            + " | "
            + ", ".join(f"{k}: {v}" for k, v in sorted(lines.items()))
            + " |",
            flush=True,
        )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
