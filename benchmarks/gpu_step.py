"""GPU engine benchmark (issue 16): the JAX engine's PM step next to the FFT floor on the
same device, a full run with initial conditions, and peak device memory.

For each size n (n^3 particles on an n^3 mesh, the paper's 4/3 Mpc/h cell): the median
time of a PM step (kick and drift, one force evaluation: paint, rfftn, Fourier pass,
three irfftn, readout) over ``--steps`` steps after ``--warmup`` (each step waited for
with block_until_ready), the FFT floor (1 rfftn + 3 irfftn of the same mesh by the same
library, jitted, median), their ratio, and the device's peak memory after that size
(jax ``memory_stats()`` where the device reports it; sizes run smallest first, so the
peak is that of the largest so far). The step state is a Gaussian random displacement
(rms 3 mesh cells) from the lattice; the full run (``--full``) times real 2LPT initial
conditions on the CPU and the 30 GPU steps apart. Then an estimate of the largest run
that fits in ``--memory-gb`` GB from the peak bytes per particle, and pmwd's step if
pmwd is installed (its published anchor: 8.0 ms at 256^3 and 94.6 ms at 512^3 on an
H100 PCIe).

Usage: python benchmarks/gpu_step.py [--sizes 256 512] [--full 256] [--steps 10]
       [--json FILE]
CPU smoke run: JAX_PLATFORMS=cpu python benchmarks/gpu_step.py --sizes 64 128 --full 0
"""

import argparse
import importlib.util
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from bullseye.sim import pm
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.jax_engine import JaxEngine, device_name


def median_time(fn, steps, warmup):
    """Median wall time (s) of ``fn()``, which must block until its work is done."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def peak_memory(device):
    """Peak bytes in use on ``device`` so far, or None where it does not say."""
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    return None if not stats else int(stats.get("peak_bytes_in_use", 0)) or None


def fft_floor(n, steps, warmup):
    """Median time (s) of 1 rfftn + 3 irfftn of an n^3 float32 mesh, jitted on the device."""
    shape = (n, n, n)
    mesh = jnp.asarray(np.random.default_rng(0).standard_normal(shape, dtype=np.float32))
    # Three distinct half meshes, so that XLA cannot merge the three inverse transforms.
    halves = [jnp.fft.rfftn(mesh * (i + 1)) for i in range(3)]

    @jax.jit
    def four(mesh, a, b, c):
        return jnp.fft.rfftn(mesh), *(jnp.fft.irfftn(h, s=shape) for h in (a, b, c))

    return median_time(lambda: jax.block_until_ready(four(mesh, *halves)), steps, warmup)


def step_time(n, steps, warmup):
    """Median time (s) of one PM step (fused kick and drift) of n^3 particles."""
    config = pm.SimulationConfig(n_side=n, box_size=n * 4.0 / 3.0)
    engine = JaxEngine(Cosmology(omega_m=1.0), config)
    rng = np.random.default_rng(0)
    cell = config.box_size / n
    displacement = (3.0 * cell * rng.standard_normal((n**3, 3))).astype(np.float32)
    engine.set_state(displacement, np.zeros_like(displacement))
    del displacement

    def step():
        engine.kick_drift(1e-3, 1e-3)
        engine.block_until_ready()

    return median_time(step, steps, warmup)


def full_run(n, repeat=2):
    """A 30-step run of n^3 particles with its ICs: the best total time (s), and the
    ICs alone (CPU, s); the first run also compiles."""
    from bullseye.sim.ic import initial_conditions

    cosmology = Cosmology(omega_m=1.0)
    config = pm.SimulationConfig(n_side=n, box_size=n * 4.0 / 3.0, steps=30, backend="gpu")
    totals = []
    for _ in range(repeat):
        t = time.perf_counter()
        pm.simulate(cosmology, config)
        totals.append(time.perf_counter() - t)
    t = time.perf_counter()
    initial_conditions(n, config.box_size, cosmology, config.seed, config.a_start, 2)
    return min(totals), totals[0], time.perf_counter() - t


def pmwd_step(n, steps):
    """pmwd's time per step (s) at n^3 particles on an n^3 mesh, where pmwd is installed;
    a string saying why not otherwise."""
    if importlib.util.find_spec("pmwd") is None:
        return "pmwd not installed"
    try:
        from pmwd import Configuration, boltzmann, linear_modes, lpt, nbody, white_noise
        from pmwd import Cosmology as PmwdCosmology

        conf = Configuration(4.0 / 3.0, (n,) * 3, mesh_shape=1, a_nbody_maxstep=1 / steps)
        cosmo = boltzmann(PmwdCosmology.from_sigma8(conf, 0.9, 0.96, 0.3, 0.05, 0.7), conf)
        ptcl, obsvbl = lpt(linear_modes(white_noise(0, conf), cosmo, conf), cosmo, conf)
        jax.block_until_ready(nbody(ptcl, obsvbl, cosmo, conf))  # compile
        t = time.perf_counter()
        jax.block_until_ready(nbody(ptcl, obsvbl, cosmo, conf))
        return (time.perf_counter() - t) / conf.a_nbody_num
    except Exception as exc:  # noqa: BLE001 - any failure of the optional comparison
        return f"pmwd failed: {type(exc).__name__}: {exc}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    parser.add_argument("--full", type=int, default=256, help="full-run size (0: none)")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--memory-gb", type=float, default=80.0)
    parser.add_argument("--pmwd", action="store_true", help="time pmwd where installed")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args()

    device = jax.devices()[0]
    results = {"device": device_name(device), "jax": jax.__version__, "sizes": {}}
    print(f"device: {results['device']} (jax {jax.__version__})")
    print(f"{'n':>5} {'step ms':>9} {'FFT floor ms':>13} {'ratio':>6} {'peak GB':>8}")
    for n in sorted(args.sizes):
        floor = fft_floor(n, args.steps, args.warmup)
        step = step_time(n, args.steps, args.warmup)
        peak = peak_memory(device)
        results["sizes"][n] = {"step_s": step, "fft_floor_s": floor, "peak_bytes": peak}
        peak_text = f"{peak / 1e9:8.2f}" if peak else f"{'n/a':>8}"
        print(f"{n:>5} {1e3 * step:9.2f} {1e3 * floor:13.2f} {step / floor:6.2f} {peak_text}")
    largest = max(results["sizes"])
    peak = results["sizes"][largest]["peak_bytes"]
    if peak:
        per_particle = peak / largest**3
        fits = int((args.memory_gb * 1e9 / per_particle) ** (1 / 3))
        results["fits"] = {"bytes_per_particle": per_particle, "n_side": fits}
        print(
            f"peak {per_particle:.0f} bytes per particle at {largest}^3: about {fits}^3 "
            f"particles (mesh factor 1) fit in {args.memory_gb:g} GB"
        )
    if args.full:
        best, first, ic = full_run(args.full)
        results["full_run"] = {"n": args.full, "best_s": best, "first_s": first, "ic_s": ic}
        print(
            f"full {args.full}^3 run, 30 steps with 2LPT ICs: {best:.2f} s "
            f"(first, with compilation: {first:.2f} s; the ICs alone, on the CPU: {ic:.2f} s)"
        )
    if args.pmwd:
        for n in sorted(args.sizes):
            t = pmwd_step(n, 10)
            results.setdefault("pmwd", {})[n] = t
            text = f"{1e3 * t:.2f} ms per step" if isinstance(t, float) else t
            print(f"pmwd {n}^3: {text}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
