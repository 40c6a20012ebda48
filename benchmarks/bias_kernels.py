"""The bias b of each tagging kernel, on the high run of the quick and the paper preset.

For each size the script simulates (once, then reuses from ``--cache``) the
preset's first high-Omega_0 run, exactly as ``bullseye run`` does (the
``simulate/high/r0`` task of :func:`bullseye.pipeline.plan`: the same cosmology,
seed, a_start, steps), tags it with every tagging kernel of
:func:`bullseye.fields.bias.tagging_field` at nu = 0.5, 1 and 1.5, and prints
the tagged fraction and b = sigma8(tagged)/sigma8(all) (and sqrt(P_tagged/P_all)
below the default k_max) of each, as Markdown tables (docs/fields.md).

- quick: 128^3 particles in 170.667 Mpc/h, 30 steps (about 5 minutes on 2
  shared cores, the first time);
- paper: 256^3 particles in 341.333 Mpc/h, 30 steps, one realization (about 8x
  that).

The ``grid`` row at nu = 1 is the study's own tagging: it must equal the
``b_sigma8`` of the preset's ``tables/bias.csv``.

Run: python benchmarks/bias_kernels.py [quick] [paper] [--cache DIR]
"""

import argparse
import tempfile
import time
from pathlib import Path

from bullseye.fields.bias import TAGGING_KERNELS, measure_bias, tag_particles
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.pm import SimulationConfig, simulate
from bullseye.snapshots.format import read_snapshot, write_snapshot
from bullseye.study import config as study_config
from bullseye.study import pipeline

NUS = (0.5, 1.0, 1.5)


def high_run(size, cache):
    """The preset ``size``'s first high run, simulated once and kept in ``cache``."""
    path = Path(cache) / f"{size}_high_r0.h5"
    if not path.exists():
        params = pipeline.plan(study_config.preset(size))["simulate/high/r0"].params
        t0 = time.perf_counter()
        snapshot = simulate(
            Cosmology(**params["cosmology"]), SimulationConfig(**params["simulation"])
        )
        write_snapshot(path, snapshot)
        print(f"simulated {path} in {time.perf_counter() - t0:.0f} s")
    return read_snapshot(path, load_initial_conditions=True)


def kernel_table(snapshot):
    """{(kernel, nu): measure_bias result} for every tagging kernel and nu of ``NUS``."""
    results = {}
    for kernel in TAGGING_KERNELS:
        for nu in NUS:
            tags = tag_particles(snapshot, nu=nu, kernel=kernel)
            results[kernel, nu] = measure_bias(snapshot, tags, nu=nu)
    return results


def print_tables(size, snapshot, results):
    n = round(snapshot.n_particles ** (1 / 3))
    print(f"\n{size}: {n}^3 particles, {snapshot.box_size:g} Mpc/h, seed {snapshot.attrs['seed']}")
    header = " | ".join(f"nu = {nu:g}" for nu in NUS)
    rule = "|".join(["---"] * (len(NUS) + 1))
    for column, title in (
        ("b_sigma8", "b = sigma8(tagged) / sigma8(all)"),
        ("b_power", f"b = sqrt(P_tagged / P_all), k <= {results['cic', 1.0]['k_max']:g} h/Mpc"),
        ("tagged_fraction", "tagged fraction"),
    ):
        print(f"\n{title}\n\n| kernel | {header} |\n|{rule}|")
        for kernel in TAGGING_KERNELS:
            cells = " | ".join(f"{results[kernel, nu][column]:.4f}" for nu in NUS)
            print(f"| {kernel} | {cells} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sizes", nargs="*", choices=("quick", "paper"), default=["quick"])
    parser.add_argument(
        "--cache",
        default=Path(tempfile.gettempdir()) / "bullseye-bias-kernels",
        help="directory of the simulated snapshots (kept for the next run)",
    )
    args = parser.parse_args()
    Path(args.cache).mkdir(parents=True, exist_ok=True)
    for size in args.sizes:
        snapshot = high_run(size, args.cache)
        t0 = time.perf_counter()
        results = kernel_table(snapshot)
        print_tables(size, snapshot, results)
        print(f"\n({len(results)} tag sets measured in {time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
