"""The ``hod`` kind's plumbing against stand-ins with the halos branch's interface (so it is
tested before that branch is merged): the halos found or given, log M_min solved for n_g
and recorded, the environment measured only for assembly bias, the seed passed through.
The physics of the occupation is the halos branch's tests' (and test_hod_kind.py's)."""

import importlib
import sys
import types
from dataclasses import dataclass

import numpy as np
import pytest

from _snapshots import lattice_snapshot
from bullseye import BullseyeError
from bullseye.tracers import registry
from bullseye.tracers.tracer_set import TracerSet
from tracers._fake_halos import fake_halos

BOX = 32.0


@dataclass(frozen=True)
class _Parameters:
    log_m_min: float
    sigma_log_m: float
    log_m0: float
    log_m1: float
    alpha: float
    alpha_c: float = 0.0
    alpha_s: float = 1.0
    a_cen: float = 0.0
    a_sat: float = 0.0


@pytest.fixture
def hod_kind(monkeypatch):
    calls = {"find": [], "environment": 0}
    halos_module = types.ModuleType("bullseye.tracers.halos")

    def find_halos(snapshot, linking_length=0.2, min_members=20):
        calls["find"].append((linking_length, min_members))
        return fake_halos(40, BOX)

    halos_module.find_halos = find_halos
    hod_module = types.ModuleType("bullseye.tracers.hod")
    hod_module.HODParameters = _Parameters

    def solve_log_m_min(halos, params, number_density):
        return 12.0 + number_density * 1e3  # a stand-in: any function of n_g

    def halo_environment(snapshot, halos, radius=5.0):
        calls["environment"] += 1
        return np.zeros(len(halos.mass))

    def populate(halos, params, rng, environment=None):
        # one galaxy per halo above M_min, jittered by the generator
        keep = np.log10(halos.mass) > params.log_m_min
        pos = (halos.position[keep] + rng.normal(0, 0.1, (keep.sum(), 3))) % BOX
        return TracerSet(pos, halos.velocity[keep], BOX, provenance={"n_centrals": int(keep.sum())})

    hod_module.solve_log_m_min = solve_log_m_min
    hod_module.halo_environment = halo_environment
    hod_module.populate = populate
    monkeypatch.setitem(sys.modules, "bullseye.tracers.halos", halos_module)
    monkeypatch.setitem(sys.modules, "bullseye.tracers.hod", hod_module)
    monkeypatch.delitem(sys.modules, "bullseye.tracers.hod_kind", raising=False)
    module = importlib.import_module("bullseye.tracers.hod_kind")
    monkeypatch.setitem(registry.KINDS, "hod", module.KIND)
    return calls


def _snapshot():
    return lattice_snapshot(np.random.default_rng(1).normal(size=(8, 8, 8)), BOX)


def test_the_halos_are_found_with_the_kinds_finder_unless_given(hod_kind):
    snap = _snapshot()
    a = registry.make_tracers(snap, "hod", seed=2, linking_length=0.15, min_members=30)
    assert hod_kind["find"] == [(0.15, 30)]
    b = registry.make_tracers(snap, "hod", seed=2, halos=fake_halos(40, BOX))
    assert hod_kind["find"] == [(0.15, 30)]  # not called again
    np.testing.assert_array_equal(a.position, b.position)  # same halos, same seed
    assert a.provenance["n_halos"] == 40 and a.provenance["n_centrals"] > 0
    c = registry.make_tracers(snap, "hod", seed=3, halos=fake_halos(40, BOX))
    assert not np.array_equal(a.position, c.position)


def test_log_m_min_is_solved_for_the_number_density_and_recorded(hod_kind):
    snap, halos = _snapshot(), fake_halos(40, BOX)
    given = registry.make_tracers(snap, "hod", halos=halos, log_m_min=13.5)
    assert given.provenance["log_m_min_used"] == 13.5
    solved = registry.make_tracers(snap, "hod", halos=halos, number_density=1e-3)
    assert solved.provenance["log_m_min_used"] == pytest.approx(13.0)
    assert solved.provenance["number_density_h3_mpc3"] == 1e-3
    assert hod_kind["environment"] == 0  # no assembly bias asked for
    registry.make_tracers(snap, "hod", halos=halos, a_cen=0.5)
    assert hod_kind["environment"] == 1


def test_an_empty_catalogue_and_an_unknown_parameter_are_one_line(hod_kind):
    snap = _snapshot()
    empty = fake_halos(0, BOX)
    with pytest.raises(BullseyeError, match="no halo above the minimum membership"):
        registry.make_tracers(snap, "hod", halos=empty)
    with pytest.raises(BullseyeError, match="has no parameter 'log_mmin'"):
        registry.make_tracers(snap, "hod", log_mmin=13.0)
