"""A tiny design run for the survey-calibration tests (importable from every folder): boxes of
8000 tight clumps of 20-24 particles (FoF halos) in a 50 Mpc/h box, each with its own
cosmology in ``config.toml``, snapshots and their FoF halos (``halos/``, as a design run
keeps them)."""

import numpy as np

from bullseye.sim.snapshot import Snapshot
from bullseye.snapshots.format import read_snapshot, write_snapshot
from bullseye.survey import mocks
from bullseye.survey.catalog import write_catalog
from bullseye.tracers.halos import find_halos, read_halos, write_halos

BOX = 50.0  # Mpc/h
#: (Omega_m, sigma8) of the boxes; their labels d000, d001, ...
COSMOLOGIES = ((0.3, 0.8), (0.5, 0.9), (0.8, 0.7), (0.4, 1.0), (0.6, 0.75), (0.25, 0.95))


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
    (where / "halos").mkdir()
    lines = ["seed = 1", "[simulation]", "n_side = 32", f"box_size = {BOX}"]
    for i, (omega_m, sigma8) in enumerate(cosmologies):
        label = f"d{i:03d}"
        lines += ["[[models]]", f'name = "{label}"', f"omega_m = {omega_m}", f"sigma8 = {sigma8}"]
        path = where / "snapshots" / f"{label}_r0.h5"
        snapshot = clumpy_snapshot(i, omega_m)
        write_snapshot(path, snapshot)
        (where / "snapshots" / f"{label}_r0.h5.done").write_text("{}")
        halos = where / "halos" / f"{label}_linking_length0.2_min_members20_r0.h5"
        write_halos(halos, find_halos(snapshot))
        halos.with_name(halos.name + ".done").write_text("{}")
    (where / "config.toml").write_text("\n".join(lines) + "\n")
    return where


def data_catalogue(path, design, footprint, seed=5):
    """A mock of box d000 standing for the data: HOD galaxies at 0.031 (h/Mpc)^3, the
    observer at the box centre, thinned to 0.03 between 3 and 24 Mpc/h, written to ``path``."""
    snapshot = read_snapshot(design / "snapshots" / "d000_r0.h5", load_initial_conditions=False)
    halos = read_halos(design / "halos" / "d000_linking_length0.2_min_members20_r0.h5")
    hod = {
        "sigma_log_m": 0.4,
        "log_m0_offset": 0.0,
        "log_m1_offset": 1.15,
        "alpha": 1.0,
        "alpha_c": 0.2,
        "alpha_s": 1.0,
    }
    galaxies = mocks.hod_galaxies(snapshot, halos, 0.031, seed=seed, **hod)
    target = ([NEAR, FAR], [DENSITY])
    table = mocks.survey_mock(galaxies, footprint, target, [BOX / 2] * 3, FAR, NEAR, seed=seed)
    write_catalog(path, table)
    return path


#: The tests' sample: its range (Mpc/h), n_g ((h/Mpc)^3) and smoothing (Mpc/h).
NEAR, FAR, DENSITY, SMOOTHING = 3.0, 24.0, 0.03, 0.8
