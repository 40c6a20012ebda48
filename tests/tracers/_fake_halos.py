"""A stand-in halo catalogue with HaloCatalog's fields, for the registry's plumbing tests
before the halos branch is merged (bullseye.tracers.halos)."""

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FakeHalos:
    position: np.ndarray
    velocity: np.ndarray
    mass: np.ndarray
    n_members: np.ndarray
    velocity_dispersion: np.ndarray
    radius: np.ndarray
    box_size: float
    attrs: dict = field(default_factory=dict)


def fake_halos(n, box_size, seed=0):
    rng = np.random.default_rng(seed)
    return FakeHalos(
        position=rng.uniform(0, box_size, (n, 3)),
        velocity=rng.normal(0, 300.0, (n, 3)),
        mass=10 ** rng.uniform(12.5, 14.5, n),
        n_members=rng.integers(20, 500, n),
        velocity_dispersion=rng.uniform(100, 600, n),
        radius=rng.uniform(0.3, 1.5, n),
        box_size=box_size,
    )


def install_fake_halo_modules(monkeypatch, n_halos=40, galaxies_per_halo=1, calls=None):
    """Stand-ins of bullseye.tracers.halos and hod with the halos branch's interface, put
    in sys.modules (monkeypatch undoes it), and the ``hod`` kind registered on them.

    find_halos returns ``n_halos`` halos at particle positions of the snapshot (seeded);
    populate puts ``galaxies_per_halo`` galaxies near every halo above M_min, jittered by
    the generator; solve_log_m_min is a stand-in function of n_g. ``calls`` (a dict)
    counts find_halos and halo_environment calls. Returns the hod_kind module.
    """
    import importlib
    import sys
    import types

    import h5py

    from bullseye.tracers import registry
    from bullseye.tracers.tracer_set import TracerSet

    calls = {} if calls is None else calls
    calls.setdefault("find", [])
    calls.setdefault("environment", 0)

    @dataclass(frozen=True)
    class HODParameters:
        log_m_min: float
        sigma_log_m: float
        log_m0: float
        log_m1: float
        alpha: float
        alpha_c: float = 0.0
        alpha_s: float = 1.0
        a_cen: float = 0.0
        a_sat: float = 0.0

    def find_halos(snapshot, linking_length=0.2, min_members=20):
        calls["find"].append((linking_length, min_members))
        halos = fake_halos(n_halos, float(snapshot.box_size), seed=len(snapshot.position))
        pick = np.random.default_rng(1).choice(len(snapshot.position), n_halos, replace=False)
        return FakeHalos(
            snapshot.position[pick].astype(np.float64), halos.velocity, halos.mass,
            halos.n_members, halos.velocity_dispersion, halos.radius, halos.box_size,
        )  # fmt: skip

    def write_halos(path, catalog):
        with h5py.File(path, "w") as f:
            for name in ("position", "velocity", "mass", "n_members", "velocity_dispersion"):
                f[name] = getattr(catalog, name)
            f["radius"] = catalog.radius
            f.attrs["box_size"] = catalog.box_size

    def read_halos(path):
        with h5py.File(path, "r") as f:
            columns = {k: f[k][...] for k in f}
            return FakeHalos(**columns, box_size=float(f.attrs["box_size"]))

    def solve_log_m_min(halos, params, number_density, environment=None):
        return 12.0 + number_density * 1e3

    def halo_environment(snapshot, halos, radius=5.0):
        calls["environment"] += 1
        return np.zeros(len(halos.mass))

    def populate(halos, params, rng, environment=None):
        keep = np.repeat(np.log10(halos.mass) > params.log_m_min, galaxies_per_halo)
        centres = np.repeat(halos.position, galaxies_per_halo, axis=0)[keep]
        velocity = np.repeat(halos.velocity, galaxies_per_halo, axis=0)[keep]
        box = halos.box_size
        pos = (centres + rng.normal(0, 0.5, centres.shape)) % box
        return TracerSet(pos.astype(np.float32), velocity.astype(np.float32), box,
                         provenance={"n_galaxies": int(keep.sum())})  # fmt: skip

    halos_module = types.ModuleType("bullseye.tracers.halos")
    halos_module.find_halos, halos_module.write_halos = find_halos, write_halos
    halos_module.read_halos = read_halos
    hod_module = types.ModuleType("bullseye.tracers.hod")
    hod_module.HODParameters, hod_module.populate = HODParameters, populate
    hod_module.solve_log_m_min, hod_module.halo_environment = solve_log_m_min, halo_environment
    monkeypatch.setitem(sys.modules, "bullseye.tracers.halos", halos_module)
    monkeypatch.setitem(sys.modules, "bullseye.tracers.hod", hod_module)
    monkeypatch.delitem(sys.modules, "bullseye.tracers.hod_kind", raising=False)
    module = importlib.import_module("bullseye.tracers.hod_kind")
    monkeypatch.setitem(registry.KINDS, "hod", module.KIND)
    return module
