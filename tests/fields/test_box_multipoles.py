import numpy as np
import pytest

from _snapshots import lattice_snapshot
from bullseye import BullseyeError
from bullseye.fields.box_multipoles import (
    box_multipoles,
    box_multipoles_arrays,
    read_box_multipoles,
    tracer_cross_bias,
)
from bullseye.fields.mesh import density_contrast, space_positions
from bullseye.fields.multipoles import power_multipoles
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.ic import linear_field
from bullseye.study.stages import savez


@pytest.fixture(scope="module")
def snapshot():
    field = linear_field(32, 200.0, Cosmology(), seed=4)
    snap = lattice_snapshot(field, 200.0, displacement_scale=1.0)
    snap.velocity = np.random.default_rng(5).normal(0, 300, snap.position.shape).astype("f4")
    return snap


def test_each_line_of_sight_is_power_multipoles_of_its_redshift_space_mesh(snapshot):
    tags = np.random.default_rng(6).random(snapshot.n_particles) < 0.3
    measured = box_multipoles(snapshot, tags)
    assert measured["shot_noise_subtracted"] and measured["n_tracers"] == tags.sum()
    for axis in "xyz":
        tracers = space_positions(snapshot, "redshift", axis)[tags]
        twin = power_multipoles(
            density_contrast(tracers, 200.0, 32), 200.0, axis, n_particles=len(tracers),
            subtract_shot_noise=True, k_max=0.2,
        )  # fmt: skip
        for name in ("k", "p0", "p2", "p4", "covariance"):
            np.testing.assert_array_equal(
                getattr(measured["poles"][axis], name), getattr(twin, name)
            )
    assert not box_multipoles(snapshot)["shot_noise_subtracted"]  # a lattice: sub-Poisson


def test_the_file_gives_back_the_very_numbers(snapshot, tmp_path):
    measured = box_multipoles(snapshot, axes=("z", "x"))
    savez(tmp_path / "p.npz", **box_multipoles_arrays(measured, {"b_cross": 1.0}))
    poles, scalars = read_box_multipoles(tmp_path / "p.npz")
    assert list(poles) == ["z", "x"] and scalars["b_cross"] == 1.0
    for axis, original in measured["poles"].items():
        for name in ("k", "p0", "p2", "p4", "n_modes", "covariance"):
            np.testing.assert_array_equal(getattr(poles[axis], name), getattr(original, name))
        assert poles[axis].line_of_sight_axis == original.line_of_sight_axis
    assert scalars["number_density_h3_mpc3"] == 32**3 / 200.0**3
    assert scalars["k_max_h_mpc"] == 0.2 and scalars["box_size_mpc_h"] == 200.0


def test_cross_bias_of_all_particles_is_one_and_of_a_random_subset_near_one(snapshot):
    assert tracer_cross_bias(snapshot) == (1.0, 0.0)
    # a random 30% of the particles traces the matter with b = 1: within 4 of its errors
    tags = np.random.default_rng(7).random(snapshot.n_particles) < 0.3
    b, error = tracer_cross_bias(snapshot, tags)
    assert abs(b - 1) < 4 * error and error < 0.2


def test_an_empty_tracer_set_is_one_line(snapshot):
    with pytest.raises(BullseyeError, match="no particle is tagged"):
        box_multipoles(snapshot, np.zeros(snapshot.n_particles, dtype=bool))


def test_drawn_tracers_cross_bias_is_that_of_the_same_particles_as_tags(snapshot):
    # A draw written as its own snapshot (as a tracer file reads back) against its parent:
    # the same particles as a tag subset give b_cross to the last bit, and all the
    # particles, drawn, are the matter itself (b = 1)
    import dataclasses

    from bullseye.fields.box_multipoles import drawn_cross_bias

    rng = np.random.default_rng(3)
    tags = rng.random(snapshot.n_particles) < 0.2
    drawn = dataclasses.replace(
        snapshot,
        position=snapshot.position[tags],
        velocity=snapshot.velocity[tags],
        id=snapshot.id[tags],
    )  # its mesh is the parent's (drawn_cross_bias paints both on the parent's cells)
    assert drawn_cross_bias(snapshot, drawn) == tracer_cross_bias(snapshot, tags)
    b, _ = drawn_cross_bias(snapshot, dataclasses.replace(snapshot))
    assert b == pytest.approx(1.0, rel=1e-12)
