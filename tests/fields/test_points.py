import numpy as np
import pytest

from bullseye import BullseyeError, Snapshot
from bullseye.fields.mesh import space_positions
from bullseye.fields.points import LSTAR_DENSITY, point_map


def _snapshot(n_side=16, box=32.0, seed=1, velocity=None):
    rng = np.random.default_rng(seed)
    n = n_side**3
    position = rng.uniform(0, box, size=(n, 3)).astype(np.float32)
    if velocity is None:
        velocity = rng.normal(0, 300, size=(n, 3))
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=1.0,
        omega_lambda=0.0,
        h=2 / 3,
        position=position,
        velocity=np.broadcast_to(velocity, (n, 3)).astype(np.float32),
        id=np.arange(n, dtype=np.uint64),
    )


def _brute_force(snapshot, tags, axis, number_density, seed):
    """Map every particle to redshift space, then cut the slab and draw the subset."""
    position = np.asarray(space_positions(snapshot, "redshift", axis), dtype=np.float64)
    real_z = np.asarray(snapshot.position[:, 2], dtype=np.float64)
    cell = snapshot.box_size / 16
    keep = real_z < cell
    if tags is not None:
        keep &= tags
    slab = position[keep][:, :2]
    wanted = int(round(number_density * snapshot.box_size**2 * cell))
    if len(slab) > wanted:
        rng = np.random.default_rng(seed)
        slab = slab[np.sort(rng.choice(len(slab), wanted, replace=False))]
    return slab.astype(np.float32), wanted


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("tagged", [False, True])
def test_point_map_equals_mapping_every_particle_then_cutting(axis, tagged):
    snapshot = _snapshot()
    tags = np.random.default_rng(2).random(snapshot.n_particles) < 0.3 if tagged else None
    # 0.05 h^3/Mpc^3 asks for 102 points of a slab (z < 2 Mpc/h) that holds ~1/16 of the 4096
    # particles, ~256: a real subset of them, but all of its ~77 tagged ones.
    density = 0.05
    got = point_map(snapshot, tags, axis=axis, number_density=density, seed=7)
    want, wanted = _brute_force(snapshot, tags, axis, density, seed=7)
    assert got.wanted == wanted == 102
    assert np.array_equal(got.position, want)
    assert got.position.dtype == np.float32 and got.position.shape[1] == 2
    assert got.cell_size == 2.0 and got.box_size == 32.0 and got.line_of_sight == axis
    in_slab = snapshot.position[:, 2] < 2.0
    n_slab = int(np.sum(in_slab if tags is None else tags & in_slab))
    assert len(got.position) == min(n_slab, wanted)
    assert (n_slab > wanted) != tagged


def test_a_uniform_velocity_shifts_the_line_of_sight_by_v_over_h():
    # Einstein-de Sitter at a = 1: H = 100 km/s per Mpc/h, so 150 km/s along x moves every
    # point by 1.5 Mpc/h in x (periodically) and leaves y alone.
    still = point_map(_snapshot(velocity=(0.0, 0.0, 0.0)), number_density=LSTAR_DENSITY)
    moving = point_map(_snapshot(velocity=(150.0, 0.0, 0.0)), number_density=LSTAR_DENSITY)
    assert len(still.position) == still.wanted == round(LSTAR_DENSITY * 32.0**2 * 2.0)
    assert np.array_equal(moving.position[:, 1], still.position[:, 1])
    shift = (moving.position[:, 0].astype(np.float64) - still.position[:, 0]) % 32.0
    assert np.allclose(shift, 1.5, atol=1e-5)  # float32 positions of up to 32 Mpc/h


def test_line_of_sight_z_is_refused():
    with pytest.raises(BullseyeError, match="line of sight x or y"):
        point_map(_snapshot(), axis="z")
