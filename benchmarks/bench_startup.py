"""Start-up time of ``bullseye --help`` and every ``bullseye CMD --help`` (issue 24).

Usage::

    python benchmarks/bench_startup.py [--repeat 7]

Each command runs in a fresh interpreter (``python -m bullseye ...``, the path the console
script takes, without the shell shim a pyenv or conda install adds in front). The floor,
measured in the same run and interleaved with the commands so that a load change on a shared
machine hits both alike, is ``python -c "import numpy"``. Prints one Markdown row per command:
median and slowest wall seconds over the repeats, and the median over the floor's median.
Targets: under 0.5 s and within 2x of the floor.
"""

import argparse
import statistics
import subprocess
import sys
import time

from bullseye.cli import COMMANDS

FLOOR = [sys.executable, "-c", "import numpy"]


def wall_seconds(argv):
    """Wall seconds of one run of ``argv`` in a fresh process (its output discarded)."""
    start = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    commands = {"--help": [sys.executable, "-m", "bullseye", "--help"]}
    for name in COMMANDS:
        name = name.rstrip("_").replace("_", "-")  # modules to commands: import_, survey_calibrate
        commands[f"{name} --help"] = [sys.executable, "-m", "bullseye", name, "--help"]
    wall_seconds(FLOOR)  # warm the page cache for both sides alike
    wall_seconds(commands["--help"])
    floor, times = [], {label: [] for label in commands}
    for _ in range(args.repeat):
        for label, argv in commands.items():
            floor.append(wall_seconds(FLOOR))
            times[label].append(wall_seconds(argv))
    base = statistics.median(floor)
    print(f'floor `python -c "import numpy"`: median {base:.3f} s, slowest {max(floor):.3f} s')
    print("| command | median (s) | slowest (s) | median / floor |")
    print("| --- | --- | --- | --- |")
    for label, seconds in times.items():
        median = statistics.median(seconds)
        print(f"| `bullseye {label}` | {median:.3f} | {max(seconds):.3f} | {median / base:.2f} |")


if __name__ == "__main__":
    main()
