"""Friends-of-friends halos against a brute-force twin (every periodic pair distance), on
hand-made groups across the periodic boundary, through an HDF5 round trip, at any thread
count, and with one-line errors for bad input."""

import h5py
import numba
import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from bullseye import BullseyeError
from bullseye.sim.snapshot import Snapshot
from bullseye.tracers import HaloCatalog, find_halos, fof_labels, read_halos, write_halos
from bullseye.tracers.halos import particle_mass
from bullseye.tracers.profiles import CRITICAL_DENSITY, r200m


def _brute_force_labels(position, box_size, linking_length):
    """Groups from every pair's minimum-image distance (O(N^2)), numbered like fof_labels:
    by each group's smallest particle index."""
    d = position[:, None, :] - position[None, :, :]
    d -= box_size * np.round(d / box_size)
    friends = np.sum(d**2, axis=-1) <= linking_length**2
    labels = connected_components(friends, directed=False)[1]
    _, first = np.unique(labels, return_index=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(np.argsort(first))] = np.arange(len(first))
    return rank[labels]


def _clustered(rng, box, n_background=400):
    """Gaussian clumps of 5-200 points (some across faces and a corner) on a background."""
    centres = [[0.1, 5.0, 5.0], [9.95, 9.9, 0.05], [5.0, 5.0, 5.0], [2.0, 8.0, 3.0]]
    clumps = [
        np.asarray(c) + s * rng.standard_normal((m, 3))
        for c, s, m in zip(centres, (0.3, 0.2, 0.5, 0.05), (60, 200, 120, 5), strict=True)
    ]
    return np.concatenate([*clumps, rng.uniform(0, box, (n_background, 3))]) % box


@pytest.mark.parametrize("kind", ["uniform", "clustered"])
@pytest.mark.parametrize("linking", [0.15, 0.4, 0.9, 2.6])
def test_the_groups_are_the_brute_force_twins(kind, linking):
    rng = np.random.default_rng(11)
    box = 10.0
    if kind == "uniform":
        position = rng.uniform(0, box, (800, 3))
    else:
        position = _clustered(rng, box)
    # linking 2.6: three cells per side; fewer would repeat the neighbour offsets
    np.testing.assert_array_equal(
        fof_labels(position, box, linking), _brute_force_labels(position, box, linking)
    )


def test_fewer_than_three_cells_per_side_still_links_each_pair_once():
    rng = np.random.default_rng(12)
    position = rng.uniform(0, 3.0, (200, 3))
    for linking in (1.2, 2.9):  # 2 cells and 1 cell per side
        np.testing.assert_array_equal(
            fof_labels(position, 3.0, linking), _brute_force_labels(position, 3.0, linking)
        )


def _snapshot(position, velocity=None, box=16.0, omega_m=0.3):
    n = len(position)
    velocity = np.zeros((n, 3)) if velocity is None else velocity
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=omega_m,
        omega_lambda=1 - omega_m,
        h=0.7,
        position=np.asarray(position, np.float32),
        velocity=np.asarray(velocity, np.float32),
        id=np.arange(n, dtype=np.uint64),
        attrs={"n_side": 16, "sigma8": 0.8, "seed": 3},
    )


def _lattice(n_side, box):
    """A lattice of spacing box / n_side: no two points are friends at b < 1."""
    return (np.indices((n_side,) * 3).reshape(3, -1).T + 0.5) * (box / n_side)


def _corner_snapshot():
    """4096 lattice points (spacing 1 Mpc/h, never linked at b = 0.2) and two groups:
    30 points around the box corner and 25 around (8, 8, 8.5), with known velocities."""
    rng = np.random.default_rng(4)
    box = 16.0
    corner = 0.04 * rng.standard_normal((30, 3))  # straddles all three faces
    middle = np.array([8.0, 8.0, 8.5]) + 0.04 * rng.standard_normal((25, 3))
    lattice = _lattice(15, box)  # 3375 points; a group of 55 -> N = 3430
    position = np.concatenate([corner % box, middle, lattice])
    velocity = np.concatenate(
        [
            [100.0, -50.0, 0.0] + 30 * rng.standard_normal((30, 3)),
            [0.0, 0.0, 300.0] + 10 * rng.standard_normal((25, 3)),
            rng.standard_normal((len(lattice), 3)),
        ]
    )
    return _snapshot(position, velocity, box), corner, velocity


def test_halos_across_the_corner_have_their_centre_of_mass_wrapped():
    snapshot, corner, velocity = _corner_snapshot()
    halos = find_halos(snapshot, linking_length=0.2, min_members=20)
    assert halos.n_halos == 2
    np.testing.assert_array_equal(halos.n_members, [30, 25])  # largest first
    # the unwrapped corner group's mean, wrapped back into the box (float32 inputs: 1e-5)
    expected = corner.astype(np.float32).astype(np.float64).mean(axis=0) % 16.0
    offset = halos.position[0] - expected
    offset -= 16.0 * np.round(offset / 16.0)
    assert np.abs(offset).max() < 1e-5
    assert np.all((halos.position >= 0) & (halos.position < 16.0))
    members = velocity[:30].astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(halos.velocity[0], members.mean(axis=0), rtol=1e-12)
    rms = np.sqrt(np.mean((members - members.mean(axis=0)) ** 2))
    assert halos.velocity_dispersion[0] == pytest.approx(rms, rel=1e-12)
    m_particle = 0.3 * CRITICAL_DENSITY * 16.0**3 / snapshot.n_particles
    np.testing.assert_allclose(halos.mass, [30 * m_particle, 25 * m_particle], rtol=1e-12)
    np.testing.assert_allclose(halos.radius, r200m(halos.mass, 0.3), rtol=1e-12)
    assert halos.number_density == 2 / 16.0**3
    assert find_halos(snapshot, min_members=26).n_halos == 1


def test_the_catalogue_records_what_made_it():
    snapshot, _, _ = _corner_snapshot()
    attrs = find_halos(snapshot).attrs
    assert attrs["linking_length"] == 0.2 and attrs["min_members"] == 20
    assert attrs["linking_length_mpc_h"] == pytest.approx(0.2 * 16.0 / 3430 ** (1 / 3))
    assert attrs["particle_mass"] == particle_mass(snapshot)
    assert attrs["sigma8"] == 0.8 and attrs["snapshot_seed"] == 3
    assert {"omega_m", "omega_lambda", "h", "scale_factor", "bullseye_version"} <= set(attrs)


def test_members_are_the_groups_particles():
    snapshot, _, _ = _corner_snapshot()
    halos = find_halos(snapshot, keep_members=True)
    expected = np.full(snapshot.n_particles, -1)
    expected[:30], expected[30:55] = 0, 1
    np.testing.assert_array_equal(halos.particle_halo, expected)


def test_the_file_round_trip_keeps_every_column_and_attribute(tmp_path):
    snapshot, _, _ = _corner_snapshot()
    for keep in (False, True):
        halos = find_halos(snapshot, keep_members=keep)
        path = tmp_path / f"halos_{keep}.h5"
        write_halos(path, halos)
        back = read_halos(path)
        for name in ("position", "velocity", "mass", "n_members", "velocity_dispersion", "radius"):
            np.testing.assert_array_equal(getattr(back, name), getattr(halos, name))
        assert back.box_size == halos.box_size and back.attrs == halos.attrs
        if keep:
            np.testing.assert_array_equal(back.particle_halo, halos.particle_halo)
        else:
            assert back.particle_halo is None
        with h5py.File(path) as f:
            assert f["halos/mass"].fletcher32 and f["halos/mass"].attrs["units"].startswith(
                "Msun/h"
            )
            assert f.attrs["particle_mass_units"] == "Msun/h"
    empty = find_halos(snapshot, min_members=1000)
    write_halos(tmp_path / "empty.h5", empty)
    assert read_halos(tmp_path / "empty.h5").n_halos == 0


def test_bad_input_is_one_line(tmp_path):
    snapshot, _, _ = _corner_snapshot()
    for kwargs, match in (
        ({"linking_length": 0.0}, "linking_length"),
        ({"linking_length": 1.5}, "linking_length"),
        ({"min_members": 1}, "min_members"),
        ({"min_members": 2.5}, "min_members"),
        ({"min_members": "x"}, "min_members"),
        ({"linking_length": "x"}, "linking_length"),
    ):
        with pytest.raises(BullseyeError, match=match) as info:
            find_halos(snapshot, **kwargs)
        assert "\n" not in str(info.value)
    with pytest.raises(BullseyeError, match="no such file"):
        read_halos(tmp_path / "missing.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(BullseyeError, match="not an HDF5 file") as info:
        read_halos(tmp_path / "text.h5")
    assert "\n" not in str(info.value)
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f.attrs["format"] = "something else"
    with pytest.raises(BullseyeError, match="not a bullseye halo catalogue"):
        read_halos(tmp_path / "other.h5")


@pytest.mark.parametrize("threads", sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}))
def test_the_same_snapshot_gives_the_same_halos_at_any_thread_count(threads):
    rng = np.random.default_rng(21)
    position = _clustered(rng, 10.0, n_background=3000)
    snapshot = _snapshot(position, rng.standard_normal(position.shape), box=10.0)
    reference = find_halos(snapshot, min_members=5)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        halos = find_halos(snapshot, min_members=5)
    finally:
        numba.set_num_threads(before)
    for name in ("position", "velocity", "mass", "velocity_dispersion"):
        np.testing.assert_array_equal(getattr(halos, name), getattr(reference, name))
    assert isinstance(halos, HaloCatalog)
