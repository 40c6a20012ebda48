"""The tracer registry: exact seeded subsamples at a number density, provenance, one-line
errors, and the plumbing of a kind that makes its own tracers (with a fake halo catalogue)."""

import subprocess
import sys

import numpy as np
import pytest

from _snapshots import lattice_snapshot
from bullseye import BullseyeError, _fft
from bullseye.tracers import registry
from bullseye.tracers.kind import TracerKind
from bullseye.tracers.registry import make_tracers
from bullseye.tracers.tracer_set import TracerSet
from tracers._fake_halos import fake_halos

BOX = 32.0


def _snapshot(n=16, seed=1):
    field = np.random.default_rng(seed).normal(size=(n, n, n))
    snap = lattice_snapshot(field, BOX, displacement_scale=0.5)
    snap.velocity[:] = np.random.default_rng(seed + 1).normal(0, 100, snap.velocity.shape)
    return snap


@pytest.mark.parametrize("kind, params", [
    ("particles", {}),
    ("lagrangian", {"nu": 0.0, "kernel": "grid"}),
    ("density", {"fraction": 0.5}),
])  # fmt: skip
@pytest.mark.parametrize("number_density", [0.01, 0.03, 0.05])
def test_the_subsample_has_exactly_round_n_g_v_tracers_of_the_selection(
    kind, params, number_density
):
    snap = _snapshot()
    tracers = make_tracers(snap, kind, seed=4, number_density=number_density, **params)
    assert tracers.n_tracers == round(number_density * BOX**3)
    # every tracer is a selected particle, with that particle's velocity, no one twice
    every = make_tracers(snap, kind, seed=4, **params)
    rows = {tuple(p): tuple(v) for p, v in zip(every.position, every.velocity, strict=True)}
    pairs = [(tuple(p), tuple(v)) for p, v in zip(tracers.position, tracers.velocity, strict=True)]
    assert all(rows[p] == v for p, v in pairs)
    assert len(set(p for p, _ in pairs)) == tracers.n_tracers
    assert tracers.provenance["n_selected"] == every.n_tracers


def test_without_a_number_density_every_selected_particle_is_kept_in_order():
    from bullseye.tracers.lagrangian import tag_particles

    snap = _snapshot()
    tags = tag_particles(snap, nu=0.5, kernel="cic")
    tracers = make_tracers(snap, "lagrangian", nu=0.5)
    np.testing.assert_array_equal(tracers.position, snap.position[tags])
    np.testing.assert_array_equal(tracers.velocity, snap.velocity[tags])


def test_the_subsample_is_uniform_over_the_selection():
    # 400 draws of 64 of 512 particles: each particle's inclusion frequency is 1/8 with a
    # binomial sd of sqrt(p (1 - p) / 400) = 0.0165; the largest of 512 deviations of a
    # fair draw stays below 4.5 sd (expected about 3.3)
    snap = _snapshot(n=8)
    index = {tuple(p): i for i, p in enumerate(snap.position)}
    counts = np.zeros(snap.n_particles)
    for seed in range(400):
        t = make_tracers(snap, "particles", seed=seed, number_density=64 / BOX**3)
        counts[[index[tuple(p)] for p in t.position]] += 1
    frequency = counts / 400
    assert np.abs(frequency - 0.125).max() < 4.5 * np.sqrt(0.125 * 0.875 / 400)


@pytest.mark.parametrize("workers", [1, 2])
def test_the_same_seed_gives_the_same_tracers_at_any_thread_count(workers):
    snap = _snapshot()
    before = _fft.workers()
    _fft.set_workers(workers)
    try:
        a = make_tracers(snap, "lagrangian", seed=9, number_density=0.02, nu=0.3)
    finally:
        _fft.set_workers(before)
    b = make_tracers(snap, "lagrangian", seed=9, number_density=0.02, nu=0.3)
    c = make_tracers(snap, "lagrangian", seed=10, number_density=0.02, nu=0.3)
    np.testing.assert_array_equal(a.position, b.position)
    assert not np.array_equal(a.position, c.position)


def test_the_provenance_names_the_kind_every_parameter_the_seed_and_the_parent():
    snap = _snapshot()
    t = make_tracers(snap, "lagrangian", seed=3, number_density=0.01, kernel="gaussian")
    p = t.provenance
    assert p["kind"] == "lagrangian" and p["seed"] == 3
    assert p["nu"] == 1.0 and p["kernel"] == "gaussian" and p["radius"] is None
    assert p["number_density_h3_mpc3"] == 0.01
    assert p["box_size_mpc_h"] == BOX and p["parent_n_particles"] == snap.n_particles
    assert p["parent_n_side"] == 16 and p["omega_m"] == snap.omega_m
    assert "bullseye_version" in p


@pytest.mark.parametrize("call, message", [
    (lambda s: make_tracers(s, "galaxies"), "unknown tracer kind 'galaxies': choose one of"),
    (lambda s: make_tracers(s, "particles", nu=1.0), "has no parameter 'nu'"),
    (lambda s: make_tracers(s, "particles", number_density=-1), "must be positive"),
    (lambda s: make_tracers(s, "particles", number_density=1.0), "only 4096"),
    (lambda s: make_tracers(s, "particles", number_density=1e-6), "leaves no tracer"),
    (lambda s: make_tracers(s, "particles", seed=-2), "non-negative integer"),
    (lambda s: make_tracers(s, "density"), "exactly one"),
    (lambda s: make_tracers(s, "lagrangian", kernel="tophat"), "unknown tagging kernel"),
])  # fmt: skip
def test_bad_input_is_one_line(call, message):
    with pytest.raises(BullseyeError, match=message) as info:
        call(_snapshot())
    assert "\n" not in str(info.value)


def test_a_kind_that_makes_its_own_tracers_gets_the_halos_the_generator_and_n_g(monkeypatch):
    seen = {}

    def make(snapshot, rng, halos, number_density, scale):
        seen.update(halos=halos, number_density=number_density)
        # one galaxy per halo, displaced by a seeded draw
        pos = (halos.position + scale * rng.standard_normal(halos.position.shape)) % BOX
        return TracerSet(pos, halos.velocity, BOX, provenance={"n_central": len(pos)}), {
            "scale_used": scale
        }

    kind = TracerKind("toy", make, {"scale": 0.1}, selects=False, needs_halos=True)
    monkeypatch.setitem(registry.KINDS, "toy", kind)
    snap, halos = _snapshot(), fake_halos(50, BOX)
    a = make_tracers(snap, "toy", seed=5, number_density=1e-3, halos=halos, scale=0.2)
    b = make_tracers(snap, "toy", seed=5, number_density=1e-3, halos=halos, scale=0.2)
    assert seen["halos"] is halos and seen["number_density"] == 1e-3
    np.testing.assert_array_equal(a.position, b.position)
    assert a.n_tracers == 50  # the kind's own count: the registry does not subsample it
    assert a.provenance["n_central"] == 50 and a.provenance["scale_used"] == 0.2
    assert a.provenance["kind"] == "toy" and a.provenance["seed"] == 5


def test_a_name_is_registered_once():
    with pytest.raises(ValueError, match="twice"):
        registry.register(registry.KINDS["particles"])


def test_a_kind_is_imported_when_first_used_and_a_config_loads_no_kernel():
    """Reading a study's config imports only the kinds it names (issue 24: the kinds' numba
    and scipy.optimize cost ``bullseye estimate`` half a second); the names, and the
    error listing them, need no kind's module. Behaviour, not time."""
    probe = """
import sys
from bullseye.study import config as cfg
from bullseye.tracers import registry
assert list(registry.KINDS)[:2] == ["lagrangian", "density"] and "hod" in registry.KINDS
models = [{"name": "a", "omega_m": 1.0}, {"name": "t", "tracers": {"of": "a", "kind": "particles"}}]
cfg.from_dict({"preset": "quick", "models": models})
loaded = sorted(m for m in sys.modules if m.startswith("bullseye.tracers."))
heavy = [m for m in ("numba", "scipy.optimize") if m in sys.modules]
print(" ".join(loaded), "|", " ".join(heavy))
"""
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    loaded, heavy = out.stdout.split("|")
    assert "bullseye.tracers.particles" in loaded.split()
    assert not {"bullseye.tracers.halos", "bullseye.tracers.lagrangian"} & set(loaded.split())
    assert heavy.split() == []
    # and every kind loads, under its own name
    assert [kind.name for kind in registry.KINDS.values()] == list(registry.KIND_MODULES)
