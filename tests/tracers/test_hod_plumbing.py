"""The ``hod`` kind's plumbing against stand-ins with the halos branch's interface (so it is
tested before that branch is merged): the halos found or given, log M_min solved for n_g
and recorded, the environment measured only for assembly bias, the seed passed through.
The physics of the occupation is the halos branch's tests' (and test_hod_kind.py's)."""

import numpy as np
import pytest

from _snapshots import lattice_snapshot
from bullseye import BullseyeError
from bullseye.tracers import registry
from tracers._fake_halos import fake_halos, install_fake_halo_modules

BOX = 32.0


@pytest.fixture
def hod_kind(monkeypatch):
    calls = {}
    install_fake_halo_modules(monkeypatch, calls=calls)
    return calls


def _snapshot():
    return lattice_snapshot(np.random.default_rng(1).normal(size=(8, 8, 8)), BOX)


def test_the_halos_are_found_with_the_kinds_finder_unless_given(hod_kind):
    from bullseye.tracers.halos import find_halos  # the stand-in

    snap = _snapshot()
    a = registry.make_tracers(snap, "hod", seed=2, linking_length=0.15, min_members=30)
    assert hod_kind["find"] == [(0.15, 30)]
    halos = find_halos(snap)
    b = registry.make_tracers(snap, "hod", seed=2, halos=halos)
    assert hod_kind["find"] == [(0.15, 30), (0.2, 20)]  # the kind did not call it again
    np.testing.assert_array_equal(a.position, b.position)  # same halos, same seed
    assert a.provenance["n_halos"] == 40 and a.provenance["n_galaxies"] > 0
    c = registry.make_tracers(snap, "hod", seed=3, halos=halos)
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
