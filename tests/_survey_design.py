"""A tiny design run for the survey-calibration tests (importable from every folder): boxes of
8000 tight clumps of 20-24 particles (FoF halos) in a 50 Mpc/h box, each with its own
cosmology in ``config.toml``, snapshots and no halo files (the mock study finds them)."""

import numpy as np

from bullseye.sim.snapshot import Snapshot
from bullseye.snapshots.format import write_snapshot

BOX = 50.0  # Mpc/h
#: (Omega_m, sigma8) of the boxes; their labels d000, d001, ...
COSMOLOGIES = ((0.3, 0.8), (0.5, 0.9), (0.8, 0.7))


def clumpy_snapshot(seed, omega_m, n_clumps=8000):
    """Clumps of 20-24 particles within 0.05 Mpc/h (FoF halos at b = 0.2) and peculiar
    velocities of 300 km/s, in the flat background of ``omega_m``."""
    rng = np.random.default_rng(seed)
    centres = rng.random((n_clumps, 3)) * BOX
    members = rng.integers(20, 25, n_clumps)
    parts = [c + rng.normal(0, 0.05, (m, 3)) for c, m in zip(centres, members, strict=True)]
    position = (np.concatenate(parts) % BOX).astype(np.float32)
    bulk = np.repeat(rng.normal(0, 300, (n_clumps, 3)), members, axis=0)
    return Snapshot(
        box_size=BOX,
        scale_factor=1.0,
        omega_m=omega_m,
        omega_lambda=1.0 - omega_m,
        h=0.7,
        position=position,
        velocity=bulk.astype(np.float32),
        id=np.arange(len(position), dtype=np.uint64),
        attrs={"n_side": 32, "seed": seed},
    )


def write_design(where, cosmologies=COSMOLOGIES):
    """A design run directory: ``config.toml`` with one model per box and ``snapshots/``."""
    (where / "snapshots").mkdir(parents=True)
    lines = ["seed = 1", "[simulation]", "n_side = 32", f"box_size = {BOX}"]
    for i, (omega_m, sigma8) in enumerate(cosmologies):
        label = f"d{i:03d}"
        lines += ["[[models]]", f'name = "{label}"', f"omega_m = {omega_m}", f"sigma8 = {sigma8}"]
        path = where / "snapshots" / f"{label}_r0.h5"
        write_snapshot(path, clumpy_snapshot(i, omega_m))
        (where / "snapshots" / f"{label}_r0.h5.done").write_text("{}")
    (where / "config.toml").write_text("\n".join(lines) + "\n")
    return where
