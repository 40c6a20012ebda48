"""Soak test: ``bullseye run`` SIGKILLed at random times, resumed each time (issue 23).

Usage::

    python benchmarks/soak_kill.py --preset quick --kills 30 --workers 2 --out /tmp/soak
    python benchmarks/soak_kill.py --preset tiny --kills 5 --reference RUN_DIR

Runs ``bullseye run --preset P --workers W --out OUT --no-estimate --quiet`` again and
again, each time SIGKILLing the run's own process at a random time (seeded: ``--seed``)
drawn between ``--earliest`` and ``--latest`` seconds after its start, until ``--kills``
kills have landed (a run that finishes before its kill time counts as none: the run directory
is removed, since a finished run leaves nothing to resume, and the window shrinks to 0.9 of
the time of a run from nothing). After each
kill it checks that no process of the run is left alive within ``--grace`` seconds: every
descendant seen while it ran (workers, Dask nannies, multiprocessing's resource tracker)
must have ended. Then it lets a last run finish and compares ``tables/*.csv`` and
``slice_results.csv`` byte for byte with a reference: an uninterrupted run of the same
command into ``OUT-reference`` (made first, unless ``--reference`` names one), or the
sha256 of each table (:func:`soak`'s ``reference_hashes``, as tests/study/test_golden.py
holds them).

Prints one line per attempt and a summary; the exit status is 0 when every kill left
nothing running and the tables agree. docs/benchmarks.md records a result.
"""

import argparse
import hashlib
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

#: The outputs compared at the end (the run's tables; figures hold timestamps of matplotlib).
COMPARED = ("tables/*.csv", "slice_results.csv")


def _children():
    """pid -> parent pid of every process visible in /proc."""
    parents = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
        except OSError:
            continue  # ended meanwhile
        parents[int(entry.name)] = int(fields[1])
    return parents


def descendants(pid):
    """The pids of every live descendant of ``pid``."""
    parents = _children()
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def alive(pid):
    """True while ``pid`` is a running process (not ended, not a zombie)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except OSError:
        return False


def output_hashes(run_dir):
    """Relative path -> sha256 of each compared output."""
    run_dir = Path(run_dir)
    return {
        str(p.relative_to(run_dir)): hashlib.sha256(p.read_bytes()).hexdigest()
        for pattern in COMPARED
        for p in sorted(run_dir.glob(pattern))
    }


def command(preset, workers, out):
    return [
        sys.executable, "-m", "bullseye", "run", "--preset", preset, "--workers", str(workers),
        "--out", str(out), "--no-estimate", "--quiet",
    ]  # fmt: skip


def attempt(argv, kill_after, grace):
    """Start the run, SIGKILL it after ``kill_after`` s; returns (finished, survivors, seen).

    ``finished`` is the run's wall time (s) when it ended before the kill, else None.
    """
    child = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    start = time.monotonic()
    seen, deadline = set(), start + kill_after
    while time.monotonic() < deadline and child.poll() is None:
        seen |= descendants(child.pid)
        time.sleep(0.02)
    if child.poll() is not None:
        return time.monotonic() - start, set(), seen
    seen |= descendants(child.pid)
    child.send_signal(signal.SIGKILL)
    child.wait()
    # A pool worker gets SIGKILL from the kernel at once; a Dask worker's watchdog looks
    # twice a second: ``grace`` seconds are ample for both.
    end = time.monotonic() + grace
    while any(alive(p) for p in seen) and time.monotonic() < end:
        time.sleep(0.05)
    return None, {p for p in seen if alive(p)}, seen


def soak(
    preset="quick",
    kills=30,
    workers=2,
    out="soak-run",
    seed=0,
    earliest=0.5,
    latest=None,
    grace=3.0,
    reference=None,
    reference_hashes=None,
    say=print,
):
    """Run the soak (module docstring); returns a dict of what happened.

    ``latest`` defaults to the uninterrupted reference run's wall time (or 60 s when
    the reference is given). Keys: ``kills``, ``attempts``, ``survivors`` (pids alive
    after a kill), ``workers_seen``, ``identical`` (bool), ``differing`` (paths),
    ``seconds``.
    """
    out = Path(out)
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.monotonic()
    if reference_hashes is None:
        if reference is None:  # made here: then every output of either run is compared
            reference = Path(f"{out}-reference")
            shutil.rmtree(reference, ignore_errors=True)
            start = time.monotonic()
            subprocess.run(command(preset, workers, reference), check=True)
            latest = latest or time.monotonic() - start
            say(f"reference run: {latest:.1f} s")
        reference_hashes = output_hashes(reference)
    latest = latest or 60.0
    rng = random.Random(seed)
    landed, attempts, survivors, seen_total = 0, 0, [], 0
    fresh = not Path(out).exists()
    while landed < kills and attempts < 3 * kills:
        attempts += 1
        after = rng.uniform(earliest, latest)
        finished, left, seen = attempt(command(preset, workers, out), after, grace)
        killed = finished is None
        landed += killed
        if not killed:
            # All done: a rerun would have nothing left to resume (it takes a moment), so
            # start again from nothing, with kill times inside a whole run's time.
            if fresh:
                latest = max(earliest, 0.9 * finished)
            shutil.rmtree(out, ignore_errors=True)
        fresh = not killed
        seen_total += len(seen)
        survivors += sorted(left)
        state = "killed" if killed else "finished first"
        say(
            f"attempt {attempts}: {state} at {after:.2f} s; {len(seen)} descendants seen, "
            f"{len(left)} alive after {grace} s"
        )
        for pid in left:  # leave nothing behind on this machine either
            os.kill(pid, signal.SIGKILL)
    subprocess.run(command(preset, workers, out), check=True)
    hashes = output_hashes(out)
    # Given as hashes, the reference may name fewer outputs (test_golden's tables only).
    names = set(reference_hashes) | (set(hashes) if reference is not None else set())
    differing = sorted(k for k in names if hashes.get(k) != reference_hashes.get(k))
    return {
        "kills": landed,
        "attempts": attempts,
        "survivors": survivors,
        "workers_seen": seen_total,
        "identical": not differing and bool(hashes),
        "differing": differing,
        "seconds": round(time.monotonic() - t0, 1),
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--kills", type=int, default=30)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="soak-run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--earliest", type=float, default=0.5, help="s after start")
    parser.add_argument("--latest", type=float, help="s after start (default: reference time)")
    parser.add_argument("--grace", type=float, default=3.0, help="s for the workers to end")
    parser.add_argument("--reference", help="a finished run directory of the same preset")
    args = parser.parse_args()
    result = soak(
        args.preset, args.kills, args.workers, args.out, args.seed, args.earliest,
        args.latest, args.grace, args.reference,
    )  # fmt: skip
    print(
        f"{result['kills']} kills in {result['attempts']} attempts, {result['seconds']} s; "
        f"{len(result['survivors'])} processes left alive; tables "
        + ("identical" if result["identical"] else f"DIFFER: {', '.join(result['differing'])}")
    )
    return 0 if result["identical"] and not result["survivors"] else 1


if __name__ == "__main__":
    sys.exit(main())
