import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.fields.mesh import density_contrast, mesh_size, snapshot_mesh
from bullseye.fields.rsd import redshift_space
from bullseye.sim.snapshot import Snapshot


def _snapshot(position, velocity=None, attrs=None, box=16.0):
    position = np.asarray(position, dtype=np.float32)
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=1.0,
        omega_lambda=0.0,
        h=2 / 3,
        position=position,
        velocity=np.zeros_like(position) if velocity is None else velocity,
        id=np.arange(len(position), dtype=np.uint64),
        attrs={} if attrs is None else attrs,
    )


def _lattice(n, box):
    return (np.indices((n, n, n)).reshape(3, -1).T + 0.5) * (box / n)


def test_lattice_at_cell_centres_is_exactly_uniform():
    delta = density_contrast(_lattice(8, 16.0), 16.0, 8)
    np.testing.assert_allclose(delta, 0.0, atol=1e-12)


def test_density_contrast_of_one_extra_particle_is_the_cic_weights():
    box, n = 16.0, 8
    position = np.vstack([_lattice(n, box), [[3.0 + 0.5, 3.0, 3.0]]])  # cell 2 Mpc/h
    delta = density_contrast(position, box, n)
    assert delta.mean() == pytest.approx(0.0, abs=1e-14)
    # the extra particle sits 1/4 cell past the centre of cell (1, 1, 1) along x:
    # 3/4 of its mass there, 1/4 in (2, 1, 1), and half-split in y and z
    rho = (delta + 1) * len(position) / n**3
    excess = rho - 1
    assert excess[1, 1, 1] == pytest.approx(0.75 * 0.5 * 0.5 * 4, abs=1e-12)
    assert excess.sum() == pytest.approx(1.0, abs=1e-12)


def test_mesh_size_rules():
    snap = _snapshot(_lattice(4, 16.0))
    assert mesh_size(snap) == 4  # cube root of a cubic particle count
    assert mesh_size(_snapshot(_lattice(4, 16.0), attrs={"n_side": 4})) == 4
    assert mesh_size(snap, cell_size=2.0) == 8
    assert mesh_size(snap, cell_size=2.01) == 8  # within 1%: cell becomes 16 / 8
    with pytest.raises(BullseyeError, match="does not divide"):
        mesh_size(snap, cell_size=1.8)
    with pytest.raises(BullseyeError, match="not a cubic grid"):
        mesh_size(_snapshot(np.ones((10, 3))))
    with pytest.raises(BullseyeError):
        mesh_size(snap, cell_size=-1.0)


def test_tagged_mesh_uses_only_tagged_particles():
    rng = np.random.default_rng(12)
    position = rng.uniform(0, 16.0, size=(64, 3))
    tags = np.zeros(64, dtype=bool)
    tags[::3] = True
    snap = _snapshot(position)
    mesh, cell = snapshot_mesh(snap, "real", "z", tags=tags, cell_size=4.0)
    assert cell == 4.0
    np.testing.assert_allclose(mesh, density_contrast(snap.position[tags], 16.0, 4), atol=1e-14)
    # Redshift space: the tagged particles alone are mapped; each maps on its own, so
    # the mesh is that of the whole set mapped, then cut, bit for bit.
    velocity = rng.normal(0, 300.0, size=(64, 3)).astype(np.float32)
    moving = _snapshot(position, velocity=velocity)
    mesh, _ = snapshot_mesh(moving, "redshift", "y", tags=tags, cell_size=4.0)
    mapped = redshift_space(moving.position, velocity, "y", 1.0, moving.cosmology(), 16.0)
    assert np.array_equal(mesh, density_contrast(mapped[tags], 16.0, 4))
    assert not np.array_equal(mapped, moving.position)
    with pytest.raises(BullseyeError, match="no particle"):
        snapshot_mesh(snap, tags=np.zeros(64, dtype=bool))
    with pytest.raises(BullseyeError, match="one boolean per particle"):
        snapshot_mesh(snap, tags=tags[:10])
    with pytest.raises(BullseyeError, match="real or redshift"):
        snapshot_mesh(snap, space="fourier")


def test_the_mesh_is_built_in_the_space_its_geometry_sees():
    from _geometries import DiagonalGeometry
    from bullseye.fields.geometry import PlaneParallel
    from bullseye.fields.mesh import space_positions

    rng = np.random.default_rng(13)
    position = rng.uniform(0, 16.0, size=(200, 3))
    velocity = rng.normal(0, 300.0, size=(200, 3)).astype(np.float32)
    snap = _snapshot(position, velocity=velocity)
    for axis in ("x", "y", "z"):
        named, _ = snapshot_mesh(snap, "redshift", axis, cell_size=4.0)
        given, _ = snapshot_mesh(snap, "redshift", PlaneParallel(axis), cell_size=4.0)
        assert np.array_equal(named, given)
        mapped = redshift_space(snap.position, velocity, axis, 1.0, snap.cosmology(), 16.0)
        assert np.array_equal(space_positions(snap, "redshift", PlaneParallel(axis)), mapped)
    # A geometry defined only in the tests maps along x: the mesh of those positions.
    mesh, _ = snapshot_mesh(snap, "redshift", DiagonalGeometry(), cell_size=4.0)
    mapped = redshift_space(snap.position, velocity, "x", 1.0, snap.cosmology(), 16.0)
    assert np.array_equal(mesh, density_contrast(mapped, 16.0, 4))
    real, _ = snapshot_mesh(snap, "real", DiagonalGeometry(), cell_size=4.0)
    assert np.array_equal(real, density_contrast(snap.position, 16.0, 4))
    with pytest.raises(BullseyeError, match="x, y or z"):
        snapshot_mesh(snap, "redshift", "w")
