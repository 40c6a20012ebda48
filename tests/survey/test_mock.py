"""Mock catalogues: the radial distortion against redshift_space_radial, footprints, the
replica count, the selection, randoms and the catalogue files."""

import json

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.fields.rsd import redshift_space_radial
from bullseye.sim.snapshot import Snapshot
from bullseye.survey.catalog import read_catalog, write_catalog
from bullseye.survey.footprint import Footprint
from bullseye.survey.mock import mock_catalog, mock_randoms
from bullseye.survey.sky import DistanceRedshift

BOX = 100.0


def random_snapshot(n=64000, seed=0, sigma_v=400.0, omega_m=1.0, omega_lambda=0.0):
    rng = np.random.default_rng(seed)
    position = (rng.random((n, 3)) * BOX).astype(np.float32)
    velocity = rng.normal(0, sigma_v, (n, 3)).astype(np.float32)
    return Snapshot(
        box_size=BOX,
        scale_factor=1.0,
        omega_m=omega_m,
        omega_lambda=omega_lambda,
        h=0.7,
        position=position,
        velocity=velocity,
        id=np.arange(n, dtype=np.uint64) + 7,
    )


def test_radial_distortion_is_redshift_space_radial():
    snap = random_snapshot()
    observer = np.array([31.0, 58.0, 44.0])
    cat = mock_catalog(snap, observer=observer, max_distance=40.0, number_density=0.064)
    # Parts of 2 replicas (x < 0 is beyond the box), but no galaxy repeats: no warning.
    assert cat.meta["REPLICAS"] == 2 and "WARNING" not in cat.meta
    assert len(np.unique(cat["ID"])) == len(cat)
    index = np.asarray(cat["ID"], dtype=np.int64) - 7
    expected = redshift_space_radial(
        snap.position[index], snap.velocity[index], observer, 1.0, snap.cosmology(), BOX
    )
    seen = np.stack([cat["X_MPCH"], cat["Y_MPCH"], cat["Z_MPCH"]], axis=1) + observer
    # redshift_space_radial returns float32 positions: agreement to float32 rounding of 100.
    difference = (seen - expected + BOX / 2) % BOX - BOX / 2
    assert np.abs(difference).max() < 2e-5
    # Z is the redshift whose comoving distance is |s|, Z_COS that of |r|; cz - 100 r = v_r.
    real = (snap.position[index] - observer + BOX / 2) % BOX - BOX / 2  # nearest image
    r = np.linalg.norm(real, axis=1)
    v_r = np.einsum("ij,ij->i", snap.velocity[index].astype(np.float64), real) / r
    relation = DistanceRedshift(1.0, 0.0)
    np.testing.assert_allclose(relation.distance(cat["Z"]), cat["DIST_MPCH"], atol=1e-5)
    np.testing.assert_allclose(cat["DIST_MPCH"] - r, v_r / 100.0, atol=1e-4)
    np.testing.assert_allclose(relation.distance(cat["Z_COS"]), r, atol=1e-4)


def test_real_space_mock_has_no_shift():
    snap = random_snapshot()
    cat = mock_catalog(snap, max_distance=45.0, space="real", number_density=0.064)
    index = np.asarray(cat["ID"], dtype=np.int64) - 7
    seen = np.stack([cat["X_MPCH"], cat["Y_MPCH"], cat["Z_MPCH"]], axis=1)
    np.testing.assert_allclose(seen, snap.position[index] - BOX / 2, atol=1e-5)
    np.testing.assert_allclose(cat["Z"], cat["Z_COS"])
    # every particle within 45 Mpc/h of the centre, none else
    r = np.linalg.norm(snap.position.astype(np.float64) - BOX / 2, axis=1)
    assert len(cat) == np.count_nonzero((r <= 45) & (r > 0))


def test_footprint_selects_the_same_galaxies():
    snap = random_snapshot()
    full = mock_catalog(snap, max_distance=45.0, number_density=0.02, seed=4)
    strip = Footprint.from_bounds(330, 45, -10, 25)
    part = mock_catalog(snap, max_distance=45.0, number_density=0.02, seed=4, footprint=strip)
    inside = strip.contains(full["RA"], full["DEC"])
    assert len(part) == np.count_nonzero(inside) > 0
    assert set(part["ID"]) == set(full["ID"][inside])
    assert np.all((part["DEC"] >= -10) & (part["DEC"] <= 25))


@pytest.mark.parametrize("depth, replicas", [(0.45, 1), (0.6, 7), (0.8, 19), (0.95, 27)])
def test_replica_count(depth, replicas):
    # A dense tracer set, every particle kept: each overlapped replica holds galaxies.
    snap = random_snapshot()
    cat = mock_catalog(snap, max_distance=depth * BOX, number_density=0.064, space="real")
    assert cat.meta["REPLICAS"] == replicas
    provenance = json.loads(cat.meta["PROVENANCE"])
    assert provenance["replicated"] == replicas
    assert ("WARNING" in cat.meta) == (replicas > 1)
    if replicas > 1:
        assert "repeats" in cat.meta["WARNING"]
        # the same particle appears in several replicas
        assert len(np.unique(cat["ID"])) < len(cat)


def test_volume_limited_density_and_tagged_subset():
    snap = random_snapshot()
    cat = mock_catalog(snap, max_distance=50.0, number_density=0.01, space="real", seed=2)
    expected = 0.01 * 4 / 3 * np.pi * 50.0**3
    assert abs(len(cat) - expected) < 5 * np.sqrt(expected)
    tagged = snap.id[::4]
    sub = mock_catalog(snap, max_distance=50.0, number_density=0.01, space="real", tracers=tagged)
    assert set(sub["ID"]) <= set(tagged)
    with pytest.raises(BullseyeError, match="density of the tracers"):
        mock_catalog(snap, number_density=0.02, tracers=tagged)


def test_tabulated_selection_thins_by_n_of_z():
    snap = random_snapshot(n=128000)
    relation = DistanceRedshift(1.0, 0.0)
    z_mid = float(relation.redshift(np.array([30.0]))[0])
    z_far = float(relation.redshift(np.array([60.0]))[0])
    n_of_z = ([0.0, z_mid, z_mid + 1e-9, z_far], [0.1, 0.1, 0.025, 0.025])
    cat = mock_catalog(snap, max_distance=48.0, n_of_z=n_of_z, space="real", seed=9)
    near = np.count_nonzero(cat["DIST_MPCH"] < 30)
    far = np.count_nonzero(cat["DIST_MPCH"] >= 30)
    v_near, v_far = 30.0**3, 48.0**3 - 30.0**3
    # densities 0.1 and 0.025 (h/Mpc)^3, Poisson, 5 sigma
    for count, volume, n in ((near, v_near, 0.1), (far, v_far, 0.025)):
        mean = n * 4 / 3 * np.pi * volume
        assert abs(count - mean) < 5 * np.sqrt(mean)


def test_randoms_follow_the_selection_and_footprint():
    snap = random_snapshot()
    strip = Footprint.from_bounds(300, 60, -20, 20)
    cat = mock_catalog(snap, max_distance=80.0, number_density=0.01, footprint=strip)
    randoms = mock_randoms(cat, factor=5, seed=3)
    assert len(randoms) == 5 * len(cat)
    assert strip.contains(randoms["RA"], randoms["DEC"]).all()
    assert randoms["DIST_MPCH"].max() <= 80.0
    # uniform in volume: half the randoms within 80 / 2^(1/3)
    assert abs(np.mean(randoms["DIST_MPCH"] < 80 / 2 ** (1 / 3)) - 0.5) < 0.02
    assert json.loads(randoms.meta["PROVENANCE"])["kind"] == "mock randoms"


@pytest.mark.parametrize("suffix", [".fits", ".ecsv"])
def test_catalogue_file_round_trip(tmp_path, suffix):
    snap = random_snapshot(omega_m=0.3, omega_lambda=0.7)
    cat = mock_catalog(snap, max_distance=70.0, number_density=0.01)
    path = tmp_path / f"mock{suffix}"
    write_catalog(path, cat)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]
    back = read_catalog(path, omega_m=0.3)
    seen = np.stack([cat["X_MPCH"], cat["Y_MPCH"], cat["Z_MPCH"]], axis=1)
    np.testing.assert_allclose(back.position, seen, atol=1e-4)
    from astropy.table import Table

    table = Table.read(path)
    assert table.meta["REPLICAS"] == cat.meta["REPLICAS"] == 7
    assert json.loads(table.meta["PROVENANCE"])["snapshot"]["box_size_mpch"] == BOX
    assert str(table["RA"].unit) == "deg"


def test_pruned_replicas_hold_every_point_of_the_footprint():
    from bullseye.survey.mock import replica_offsets

    rng = np.random.default_rng(5)
    observer = np.array([-700.0, 50.0, 13.0])
    for footprint in (Footprint.from_bounds(358, 2, -1, 1), Footprint.from_bounds(20, 80, 30, 60)):
        shifts = replica_offsets(observer, BOX, 1200.0, footprint, near=900.0)
        kept = {tuple(s) for s in shifts}
        points = footprint.random_positions(20000, 1200.0, rng, 900.0) + observer
        cubes = {tuple(c) for c in np.floor(points / BOX).astype(int)}
        assert cubes <= kept
        # and the cone leaves out most of the sphere's replicas
        assert len(kept) < 0.2 * len(replica_offsets(observer, BOX, 1200.0))
