"""Benchmark and validation: FoF halos and HOD galaxies of PM snapshots (issue 25).

For each snapshot (default: PAPER_HIGH and PAPER_LOW, 128^3 particles in 170.667 Mpc/h,
30 steps, seed 1, at PM mesh factors 1 and 2, simulated here):

- the time of ``find_halos`` (b = 0.2, 20 members; best of two, warm; wall and process
  CPU seconds) and, for
  comparison, of scipy's cKDTree pairs + connected components (the FoF bullseye used
  before), and of one HOD draw (``populate``, best of five);
- the FoF mass function from 20 particles up, per factor-2 bin of membership, against
  Sheth & Tormen (1999, MNRAS 308, 119; A = 0.3222, a = 0.707, p = 0.3) and Warren et al.
  (2006, ApJ 646, 881; their FoF b = 0.2 fit) from the snapshot's own linear sigma(M),
  delta_c = 1.686; the deficit 1 - n_sim / n_fit per bin and its Poisson error;
- the halos' own member velocity dispersion against sigma_vir(M) (median ratio per bin).

Run: python benchmarks/bench_tracers.py [SNAP.h5 ...]
"""

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import bullseye
from bullseye.snapshots.format import read_snapshot, write_snapshot
from bullseye.tracers import HODParameters, find_halos, populate, solve_log_m_min
from bullseye.tracers.profiles import mean_matter_density, sigma_vir

DELTA_C = 1.686
#: Membership bin edges (particles, half-integers so that each bin holds whole counts).
EDGES = np.array([20, 40, 80, 160, 320, 640, 1280, 5120]) - 0.5


def sheth_tormen(sigma):
    """Multiplicity f(sigma) of Sheth & Tormen (1999)."""
    nu2 = 0.707 * (DELTA_C / sigma) ** 2
    return 0.3222 * np.sqrt(2 * nu2 / np.pi) * (1 + nu2**-0.3) * np.exp(-nu2 / 2)


def warren(sigma):
    """Multiplicity f(sigma) of Warren et al. (2006), eq. 5."""
    return 0.7234 * (sigma**-1.625 + 0.2538) * np.exp(-1.1982 / sigma**2)


def fit_counts(cosmology, omega_m, volume, mass_edges, multiplicity):
    """Expected halos per mass bin: V int (rho_m / M) f(sigma) dln(1/sigma)/dlnM dlnM."""
    rho = mean_matter_density(omega_m)
    out = []
    for lo, hi in zip(mass_edges[:-1], mass_edges[1:], strict=True):
        ln_m = np.linspace(np.log(lo), np.log(hi), 33)
        mass = np.exp(ln_m)
        radius = np.cbrt(3 * mass / (4 * np.pi * rho))  # Lagrangian radius, Mpc/h
        sigma = np.array([cosmology.sigma_r(r) for r in radius])
        dlninv = -np.gradient(np.log(sigma), ln_m)
        out.append(volume * np.trapezoid(rho / mass * multiplicity(sigma) * dlninv, ln_m))
    return np.array(out)


def _best(fn, repeat):
    """Result and best (wall, process CPU) seconds; on a shared machine the CPU time of a
    serial kernel is what it takes alone."""
    best = (np.inf, np.inf)
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, (time.perf_counter() - t0, time.process_time() - c0))
    return out, best


def scipy_fof(snapshot, b=0.2):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    box = float(snapshot.box_size)
    position = np.asarray(snapshot.position, dtype=np.float64) % box
    n = len(position)
    pairs = cKDTree(position, boxsize=box).query_pairs(
        b * box / n ** (1 / 3), output_type="ndarray"
    )
    graph = coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), (n, n))
    return connected_components(graph, directed=False)[1]


def report(path):
    snapshot = read_snapshot(path, load_initial_conditions=False)
    cosmology = snapshot.cosmology()
    name = f"Omega_m {snapshot.omega_m:g}, sigma8 {cosmology.sigma8:g}, "
    side = round(snapshot.n_particles ** (1 / 3))
    name += f"{side}^3, mesh factor {snapshot.attrs.get('mesh_factor')}"
    find_halos(snapshot)  # numba compile (cached after the first run)
    halos, t_fof = _best(lambda: find_halos(snapshot), 2)
    _, t_scipy = _best(lambda: scipy_fof(snapshot), 1)
    m_p = halos.attrs["particle_mass"]
    # satellites above 100 particles, M_1 at 1500 (about 20 M_min, as for observed samples)
    log_m0, log_m1 = np.log10(100 * m_p), np.log10(1500 * m_p)
    n_target = 5e-4
    log_m_min = solve_log_m_min(halos, HODParameters(13.0, 0.3, log_m0, log_m1, 1.0), n_target)
    params = HODParameters(log_m_min, 0.3, log_m0, log_m1, 1.0)
    galaxies, t_hod = _best(lambda: populate(halos, params, 1), 5)
    print(f"\n### {name} ({path})\n")
    print(f"particle mass {m_p:.3e} Msun/h; {halos.n_halos} halos of >= 20 particles, "
          f"n = {halos.number_density:.3e} (h/Mpc)^3")  # fmt: skip
    print(f"find_halos {t_fof[0]:.2f} s wall, {t_fof[1]:.2f} s CPU (scipy cKDTree + connected "
          f"components {t_scipy[0]:.2f} s wall, {t_scipy[1]:.2f} s CPU); one HOD draw at n_g = "
          f"{n_target:g} (log M_min {log_m_min:.3f}, {galaxies.n_tracers} galaxies) "
          f"{1e3 * t_hod[0]:.1f} ms\n")  # fmt: skip
    volume = float(snapshot.box_size) ** 3
    counts = np.histogram(halos.n_members, EDGES)[0]
    st = fit_counts(cosmology, snapshot.omega_m, volume, EDGES * m_p, sheth_tormen)
    wa = fit_counts(cosmology, snapshot.omega_m, volume, EDGES * m_p, warren)
    print("| particles | M (Msun/h) | halos | Sheth-Tormen | deficit | Warren | deficit "
          "| sigma_disp / sigma_vir (median) |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    ratio = halos.velocity_dispersion / sigma_vir(halos.mass, snapshot.omega_m)
    for i, (lo, hi) in enumerate(zip(EDGES[:-1], EDGES[1:], strict=True)):
        inside = (halos.n_members > lo) & (halos.n_members < hi)
        error = np.sqrt(max(counts[i], 1))
        print(
            f"| {lo + 0.5:.0f}-{hi - 0.5:.0f} | {lo * m_p:.2e}-{hi * m_p:.2e} | {counts[i]} "
            f"| {st[i]:.0f} | {1 - counts[i] / st[i]:+.2f} +- {error / st[i]:.2f} "
            f"| {wa[i]:.0f} | {1 - counts[i] / wa[i]:+.2f} +- {error / wa[i]:.2f} "
            f"| {np.median(ratio[inside]) if inside.any() else np.nan:.2f} |"
        )
    n20_st, n50_st = (
        fit_counts(cosmology, snapshot.omega_m, 1.0, np.array([k - 0.5, 1e5]) * m_p, sheth_tormen)[
            0
        ]
        for k in (20, 50)
    )
    print(f"\nSheth-Tormen n(>20 particles) = {n20_st:.2e}, n(>50) = {n50_st:.2e} (h/Mpc)^3; "
          f"measured {np.sum(halos.n_members >= 20) / volume:.2e}, "
          f"{np.sum(halos.n_members >= 50) / volume:.2e}")  # fmt: skip


def _simulate(directory):
    paths = []
    for label, cosmology in (("high", bullseye.PAPER_HIGH), ("low", bullseye.PAPER_LOW)):
        for factor in (1, 2):
            config = bullseye.SimulationConfig(
                n_side=128, box_size=170.667, mesh_factor=factor, seed=1
            )
            path = Path(directory) / f"{label}_mf{factor}.h5"
            write_snapshot(path, bullseye.simulate(cosmology, config))
            paths.append(path)
    return paths


def main(paths):
    if not paths:
        directory = tempfile.mkdtemp(prefix="bench_tracers_")
        paths = _simulate(directory)
    for path in paths:
        report(path)


if __name__ == "__main__":
    main(sys.argv[1:])
