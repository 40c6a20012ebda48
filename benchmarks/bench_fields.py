"""Benchmark: the paper's slice ensemble of one 256^3 box, and its multipoles.

Particles: 2LPT initial conditions of PAPER_HIGH evaluated at a = 1 in the
paper's 341.33 Mpc/h box (256^3 particles, realistic positions and velocities
without running the PM code). Timed per box, the way a pipeline should call it:

- real space along x, y, z: ``slice_ensembles(snap, spaces=("real",))``, one
  CIC mesh for the three, x and y sharing their planes (2 x 64 slices smoothed);
- redshift space along x and y: ``slice_ensemble`` (a mapping and a mesh each);
- redshift space along z: one mesh (``snapshot_mesh``) handed to both
  ``slice_ensemble(..., mesh=mesh)`` and the multipoles + beta estimates.

Floor, measured in the same run: the unavoidable work of those steps, i.e.
one CIC paint of all particles per mesh (4) and, for the multipoles, one
256^3 real FFT.

Run: python benchmarks/bench_fields.py [n]   (default 256)
"""

import sys
import time

import numpy as np

from bullseye import _fft
from bullseye.fields.mesh import snapshot_mesh, space_positions
from bullseye.fields.multipoles import kaiser_beta, power_multipoles
from bullseye.fields.slices import slice_ensemble, slice_ensembles
from bullseye.sim._cic import paint
from bullseye.sim.cosmology import PAPER_HIGH
from bullseye.sim.ic import initial_conditions
from bullseye.sim.snapshot import Snapshot


def _timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def main(n=256):
    box = n * 4.0 / 3.0
    ic = initial_conditions(n, box, PAPER_HIGH, 1, 1.0)
    snap = Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=1.0,
        omega_lambda=0.0,
        h=2 / 3,
        position=np.ascontiguousarray(ic.position, dtype=np.float32),
        velocity=np.ascontiguousarray(ic.velocity, dtype=np.float32),
        id=ic.id,
        delta_linear=ic.delta_linear,
        attrs={"n_side": n},
    )
    del ic
    slice_ensemble(snap, "real", "z", stride=n // 4)  # warm numba caches and imports

    t0 = time.perf_counter()
    sets = slice_ensembles(snap, spaces=("real",))
    t_real = time.perf_counter() - t0
    print(f"  real x, y, z (1 mesh): {t_real:6.2f} s")
    t_redshift = 0.0
    for axis in "xy":
        s, dt = _timed(slice_ensemble, snap, "redshift", axis)
        sets["redshift", axis] = s
        t_redshift += dt
        print(f"  redshift {axis}: {dt:6.2f} s")

    def shared_z():
        mesh, _ = snapshot_mesh(snap, "redshift", "z")
        s = slice_ensemble(snap, "redshift", "z", mesh=mesh)
        poles = power_multipoles(mesh, box, "z", n_particles=snap.n_particles)
        return s, kaiser_beta(poles)

    (sets["redshift", "z"], beta), t_z = _timed(shared_z)
    print(f"  redshift z + multipoles (1 mesh): {t_z:6.2f} s")
    for (space, axis), s in sets.items():
        print(
            f"  {space:8s} {axis}: {s.n_slices} slices, median r0 "
            f"{np.median(s.correlation_length) / s.cell_size:.2f} cells"
        )

    floor_paint = min(_timed(paint, snap.position, n, box)[1] for _ in range(2))
    # Not a floor (the mapping could be cheaper): one redshift-space mapping, of
    # which every redshift-space set above pays one.
    t_map = min(_timed(space_positions, snap, "redshift", "x")[1] for _ in range(2))
    mesh = np.zeros((n, n, n))
    floor_fft = min(_timed(_fft.rfftn, mesh)[1] for _ in range(2))
    floor = 4 * floor_paint + floor_fft
    total = t_real + t_redshift + t_z
    print(f"n = {n}^3, box {box:.2f} Mpc/h, FFT threads {_fft.workers()}")
    print(f"slice ensembles, 6 sets ({6 * (n // 4)} slices) and multipoles: 4 meshes")
    print(f"beta at k_max 0.1: {beta['beta_ratio'][1]:.3f} ratio, {beta['beta_fit'][1]:.3f} fit")
    print(f"total per box: {total:.2f} s")
    print(f"of which 3 redshift mappings (bullseye.fields.rsd.redshift_space, {t_map:.2f} s each)")
    print(
        f"floor: 4 CIC paints ({floor_paint:.2f} s each) + one {n}^3 rfft "
        f"({floor_fft:.2f} s) = {floor:.2f} s; ratio {total / floor:.2f}"
    )


if __name__ == "__main__":
    main(*(int(v) for v in sys.argv[1:]))
