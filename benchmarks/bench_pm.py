"""PM benchmark: time per step at 128^3 and 256^3 next to the FFT floor measured in
the same run (one forward and three inverse real 3-D FFTs of the same float32
mesh, the inverse ones in place as the step runs them; plain scipy.fft calls for
reference), CIC paint in lattice (near-sorted) vs random particle order, a full run
with initial conditions, and its peak memory (run it under /usr/bin/time -v).

Usage: python benchmarks/bench_pm.py [--sizes 128 256] [--full 256] [--steps N]
       python benchmarks/bench_pm.py --convergence [--n 64]   (docs/convergence.md)
       python benchmarks/bench_pm.py --science --n 128 [--seeds 2] [--step-counts 10 20 40]
"""

import argparse
import resource
import time

import numpy as np
import scipy.fft

from bullseye import _fft
from bullseye.sim import _cic, pm
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.engine import CPUEngine


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bench_size(n, repeat):
    box = n * 4.0 / 3.0  # the paper's 4/3 Mpc/h cell
    cosmology = Cosmology(omega_m=1.0)
    mesh = np.random.default_rng(0).standard_normal((n, n, n)).astype(np.float32)

    mesh_k = _fft.rfftn(mesh)

    def floor():
        """The step's own transforms: one forward, three inverse in place (on copies
        made before the clock starts, as the step's Fourier pass makes its own)."""
        copies = [mesh_k.copy() for _ in range(3)]
        t = time.perf_counter()
        _fft.rfftn(mesh)
        for _ in range(3):
            _fft.irfftn(copies.pop(), mesh.shape, overwrite=True)
        return time.perf_counter() - t

    def floor_scipy():
        """The same four transforms by plain scipy.fft.rfftn / irfftn calls."""
        t = time.perf_counter()
        fk = scipy.fft.rfftn(mesh, workers=_fft.workers())
        for _ in range(3):
            scipy.fft.irfftn(fk, mesh.shape, workers=_fft.workers())
        return time.perf_counter() - t

    from bullseye.sim.ic import initial_conditions

    ic = initial_conditions(n, box, cosmology, 0, 0.5, 2)  # evolved-looking displacements
    displacement = ic.displacement
    momentum = np.zeros_like(displacement)
    del ic
    # The step as simulate() runs it: the CPU engine's fused kick and drift.
    engine = CPUEngine(cosmology, pm.SimulationConfig(n_side=n, box_size=box))
    engine.set_state(displacement, momentum)
    force = engine.force
    engine.kick_drift(0.0, 0.0)  # compile
    # The step and its floor alternate, so that a drift of the (shared, virtual)
    # machine's speed hits both; best of each.
    t_fft = t_scipy = t_step = np.inf
    for _ in range(repeat):
        t_fft = min(t_fft, floor())
        t_scipy = min(t_scipy, floor_scipy())
        t_step = min(t_step, best_of(lambda: engine.kick_drift(1e-3, 1e-3), 1))
    t_paint = best_of(lambda: force.density(displacement), repeat)
    t_forces = best_of(lambda: force.forces(displacement), repeat)
    density = force.density(displacement)
    t_fwd = best_of(lambda: _fft.rfftn(density), repeat)
    delta_k = _fft.rfftn(density)
    # The pass writes its z component in place: time it on a copy of the transform.
    in_place, out_x, out_y = delta_k.copy(), np.empty_like(delta_k), np.empty_like(delta_k)
    t_kernel = best_of(
        lambda: pm._force_components(in_place, force.terms, 1.0, force.floor, out_x, out_y),
        repeat,
    )
    t_inv = np.inf
    for _ in range(repeat):
        work = delta_k.copy()
        t = time.perf_counter()
        _fft.irfftn(work, density.shape, overwrite=True)
        t_inv = min(t_inv, time.perf_counter() - t)
    meshes = force.forces(displacement)
    t_kick = best_of(
        lambda: _cic.kick_drift_lattice(
            meshes, displacement, n, box, momentum, 1e-3, 1e-3, force.shift
        ),
        repeat,
    )
    positions = pm.lattice_positions(displacement, n, box)
    _cic.paint(positions[:1000], n, box, dtype=np.float32)
    t_sorted = best_of(lambda: _cic.paint(positions, n, box, dtype=np.float32), repeat)
    shuffled = positions[np.random.default_rng(1).permutation(len(positions))]
    t_random = best_of(lambda: _cic.paint(shuffled, n, box, dtype=np.float32), repeat)
    print(
        f"{n}^3: PM step {t_step:.3f} s | FFT floor (1 fwd + 3 inv, float32) {t_fft:.3f} s "
        f"| ratio {t_step / t_fft:.2f} (plain scipy.fft calls: {t_scipy:.3f} s, "
        f"ratio {t_step / t_scipy:.2f})\n"
        f"  step parts: lattice paint {t_paint:.3f} s, forward FFT {t_fwd:.3f} s, one Fourier "
        f"pass for 3 components {t_kernel:.3f} s, 3 inverse FFTs {3 * t_inv:.3f} s, "
        f"fused readout + kick + drift {t_kick:.3f} s (paint to force mesh: {t_forces:.3f} s)\n"
        f"  sorted paint of explicit positions: lattice order {t_sorted:.3f} s, "
        f"random order {t_random:.3f} s"
    )


def bench_full(n, steps):
    cosmology = Cosmology(omega_m=1.0)
    kwargs = {} if steps is None else {"steps": steps}
    config = pm.SimulationConfig(n_side=n, box_size=n * 4.0 / 3.0, **kwargs)
    from bullseye.sim import ic

    t_ic = []
    initial = ic.initial_conditions

    def timed_initial_conditions(*args, **kwargs):
        start = time.perf_counter()
        result = initial(*args, **kwargs)
        t_ic.append(time.perf_counter() - start)
        return result

    ic.initial_conditions = timed_initial_conditions
    try:
        t = time.perf_counter()
        pm.simulate(cosmology, config)
        t = time.perf_counter() - t
    finally:
        ic.initial_conditions = initial
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    forces = config.steps + 1
    print(
        f"full {n}^3 run, {config.steps} steps, ICs included: {t:.1f} s; peak RSS {peak:.0f} MB\n"
        f"  initial conditions {t_ic[0]:.1f} s; the rest over {forces} force evaluations: "
        f"{(t - t_ic[0]) / forces:.3f} s each"
    )


def _power(field, box, k_max):
    """Band powers of a mesh field in shells of width k_f, up to k_max h/Mpc."""
    n = field.shape[0]
    fk = _fft.rfftn(field)
    k = np.sqrt(
        _fft.wavenumbers(n, box)[:, None, None] ** 2
        + _fft.wavenumbers(n, box)[None, :, None] ** 2
        + _fft.wavenumbers(n, box, real=True)[None, None, :] ** 2
    )
    shell = np.rint(k / (2 * np.pi / box)).astype(int)
    weight = np.full(fk.shape, 2.0)
    weight[..., 0] = 1.0
    edges = np.arange(1, int(k_max / (2 * np.pi / box)) + 1)
    power = np.bincount(shell.ravel(), (weight * np.abs(fk) ** 2).ravel())
    count = np.bincount(shell.ravel(), weight.ravel())
    return power[edges] / count[edges]


def convergence(n, seeds):
    """P(k < 0.3 h/Mpc) and mesh momentum power against steps and a_start, both models."""
    from bullseye.sim.cosmology import PAPER_HIGH, PAPER_LOW

    box = n * 4.0 / 3.0
    grid = [(0.05, 10), (0.05, 20), (0.05, 40), (0.02, 20), (0.02, 40), (0.1, 20)]
    for name, cosmology in (("high", PAPER_HIGH), ("low", PAPER_LOW)):
        results = {}
        for a_start, steps in grid:
            pk, pv = [], []
            for seed in seeds:
                config = pm.SimulationConfig(
                    n_side=n, box_size=box, seed=seed, a_start=a_start, steps=steps
                )
                snap = pm.simulate(cosmology, config)
                counts = _cic.paint(snap.position, n, box)
                pk.append(_power(counts / counts.mean() - 1, box, 0.3))
                pv.append(
                    sum(
                        _power(_cic.paint(snap.position, n, box, weights=snap.velocity[:, d]),
                               box, 0.3)
                        for d in range(3)
                    )
                )  # fmt: skip
            results[(a_start, steps)] = (np.mean(pk, 0), np.mean(pv, 0))
        ref_k, ref_v = results[(0.02, 40)]
        for key, (p_k, p_v) in results.items():
            dk = np.max(np.abs(p_k / ref_k - 1)) * 100
            dv = np.max(np.abs(p_v / ref_v - 1)) * 100
            print(
                f"{name}: a_start {key[0]:.2f}, {key[1]:2d} steps: max |dP/P| (k < 0.3) "
                f"{dk:.2f}%, max |dPv/Pv| {dv:.2f}% (vs a_start 0.02, 40 steps)"
            )
        base_k, base_v = results[(0.05, 20)]
        dk = np.max(np.abs(results[(0.05, 40)][0] / base_k - 1)) * 100
        dv = np.max(np.abs(results[(0.05, 40)][1] / base_v - 1)) * 100
        print(f"{name}: doubling 20 -> 40 steps at a_start 0.05: dP {dk:.2f}%, dPv {dv:.2f}%")


def science_statistics(snapshot):
    """Per-slice void-path ratio (phi = 0.1) and delta_phi, redshift space, x/y/z lines of sight."""
    from bullseye.fields.slices import slice_ensemble
    from bullseye.stats.measure import measure_slices, path_length_ratios, spanning_difference

    ratios, deltas = [], []
    for axis in "xyz":
        sliceset = slice_ensemble(snapshot, "redshift", axis)
        table = measure_slices(sliceset.slices, sliceset.line_of_sight_array_axis, [0.1])
        _, ratio, _ = path_length_ratios(table, "void")
        ratios.append(ratio[:, 0])
        deltas.append(spanning_difference(table))
    return np.concatenate(ratios), np.concatenate(deltas)


def science_convergence(n, box, seeds, step_counts, a_start):
    """Median void-path ratio (phi = 0.1) and median delta_phi against the step count.

    The same seeds at every step count, so the change is paired; it is compared
    with the ensemble error of the median (half the 16-84 interval / sqrt(n)).
    """
    from bullseye.sim.cosmology import PAPER_HIGH, PAPER_LOW
    from bullseye.stats.ensemble import ensemble_median

    for name, cosmology in (("high", PAPER_HIGH), ("low", PAPER_LOW)):
        results = {}
        for steps in step_counts:
            ratios, deltas = [], []
            t = time.perf_counter()
            for seed in seeds:
                config = pm.SimulationConfig(
                    n_side=n, box_size=box, seed=seed, a_start=a_start, steps=steps
                )
                ratio, delta = science_statistics(pm.simulate(cosmology, config))
                ratios.append(ratio)
                deltas.append(delta)
            results[steps] = (
                ensemble_median(np.concatenate(ratios)),
                ensemble_median(np.concatenate(deltas)),
                np.concatenate(ratios),
                np.concatenate(deltas),
            )
            (r, _, _, re), (d, _, _, de) = results[steps][:2]
            print(
                f"{name} {steps:2d} steps: void ratio median {r:.4f} +- {re:.4f}, "
                f"delta_phi median {d:.4f} +- {de:.4f} "
                f"({len(results[steps][2])} slices, {time.perf_counter() - t:.0f} s)",
                flush=True,
            )
        reference = max(step_counts)
        (r_ref, _, _, r_err), (d_ref, _, _, d_err) = results[reference][:2]
        for steps in step_counts:
            if steps == reference:
                continue
            (r, *_), (d, *_) = results[steps][:2]
            # Per-slice paired changes: how much single slices move.
            change_r = results[steps][2] - results[reference][2]
            change_r = change_r[np.isfinite(change_r)]
            slice_r = np.median(np.abs(change_r))
            slice_d = np.nanmedian(np.abs(results[steps][3] - results[reference][3]))
            # The paired mean shift of single slices and its standard error: smoother
            # than the change of the median, which jumps between order statistics.
            mean_r = change_r.mean()
            mean_r_err = change_r.std() / np.sqrt(len(change_r))
            print(
                f"{name} {steps} -> {reference} steps: void ratio median moves {r_ref - r:+.4f} "
                f"({abs(r_ref - r) / r_err:.2f} of its error {r_err:.4f}); delta_phi median "
                f"moves {d_ref - d:+.4f} ({abs(d_ref - d) / d_err:.2f} of its error {d_err:.4f}); "
                f"median |per-slice change| {slice_r:.4f}, {slice_d:.4f}; mean per-slice "
                f"change of the ratio {mean_r:+.4f} +- {mean_r_err:.4f}",
                flush=True,
            )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[128, 256])
    parser.add_argument("--full", type=int, default=256, help="0 to skip")
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--convergence", action="store_true")
    parser.add_argument("--n", type=int, default=64, help="particles per side (convergence)")
    parser.add_argument(
        "--science", action="store_true", help="slice statistics against steps (convergence)"
    )
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--step-counts", type=int, nargs="*", default=[10, 20, 40])
    args = parser.parse_args()
    if args.science:
        science_convergence(
            args.n, args.n * 4.0 / 3.0, range(args.seeds), args.step_counts, a_start=0.05
        )
        return
    if args.convergence:
        convergence(args.n, seeds=(0, 1))
        return
    print(f"FFT workers {_fft.workers()}")
    if args.full:
        bench_full(args.full, args.steps)  # first, so peak RSS is the run's own
    for n in args.sizes:
        bench_size(n, args.repeat)


if __name__ == "__main__":
    main()
