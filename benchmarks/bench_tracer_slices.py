"""Benchmark: slices and statistics of one tracer set at a galaxy density (issue 25 budget).

Budget: the slices and statistics of one tracer set at n_g = 1e-3 (h/Mpc)^3 under 2 s on
2 cores. The set is a seeded random subsample (the ``particles`` kind) of a 128^3-particle,
170.667 Mpc/h box at the paper's high model, its particles displaced to a = 1 (2LPT to
a = 0.9, one PM step: the cost does not depend on the dynamics, the mesh, the slices and
the statistics are those of the study); the slices follow the slicing rule at that density
(:func:`bullseye.fields.slicing_rule.slicing_rule`: thickness and extra smoothing), as the
study's slices task makes them for a model of tracers with a stated ``number_density``.

Measured in the same run, as the floor: the 2-D FFTs of the slice set (one forward and one
inverse transform of every slice, what the smoothing costs at least).

Run: python benchmarks/bench_tracer_slices.py [NUMBER_DENSITY]
"""

import sys
import time

import numpy as np

import bullseye
from bullseye import _fft
from bullseye.fields.slices import slice_ensemble
from bullseye.fields.slicing_rule import slicing_rule
from bullseye.stats.measure import measure_slices
from bullseye.tracers import make_tracers, tracer_snapshot

N_SIDE, BOX = 128, 170.667
FILLING_FACTORS = [0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.8, 0.9, 0.95]


def _snapshot():
    """The paper's high model at a = 1 (a lattice-started box, one PM step from a = 0.9)."""
    config = bullseye.SimulationConfig(n_side=N_SIDE, box_size=BOX, seed=1, a_start=0.9, steps=1)
    return bullseye.simulate(bullseye.PAPER_HIGH, config)


def _best(fn, repeats=3):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def main(number_density=1e-3):
    snapshot = _snapshot()
    tracers = make_tracers(snapshot, "particles", seed=7, number_density=number_density)
    points = tracer_snapshot(tracers)
    rule = slicing_rule(number_density, BOX / N_SIDE)
    options = rule.slice_options()

    def slices():
        return slice_ensemble(points, "redshift", "z", **options)

    t_slices, sliceset = _best(slices)
    lines = sliceset.line_families(4)  # the study's path stride

    def statistics():
        return measure_slices(
            sliceset.slices, sliceset.line_of_sight_array_axis, FILLING_FACTORS, lines=lines
        )

    t_stats, _ = _best(statistics)
    planes = np.asarray(sliceset.slices, dtype=np.float64)

    def floor():
        return _fft.irfftn(_fft.rfftn(planes, axes=(1, 2)), planes.shape[1:], axes=(1, 2))

    t_floor, _ = _best(floor)
    print(f"tracers: {tracers.n_tracers} at n_g = {number_density:g} (h/Mpc)^3")
    print(f"rule: thickness {rule.thickness:.3f} Mpc/h, extra smoothing {rule.extra_smoothing:.3f}")
    print(f"slices: {len(sliceset.slices)} of {planes.shape[1]}x{planes.shape[2]} cells")
    print(f"slices {t_slices:.3f} s + statistics {t_stats:.3f} s = {t_slices + t_stats:.3f} s")
    print(f"floor (2-D FFTs of the set, forward and back): {t_floor:.3f} s")
    print(f"ratio to the floor: {(t_slices + t_stats) / t_floor:.1f}")


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:]))
