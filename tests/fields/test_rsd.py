import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.fields.rsd import axis_index, redshift_space, redshift_space_radial
from bullseye.sim._cic import paint


class ExplicitHubble:
    """A background with a given H(a) in km/s per Mpc/h (an explicit number to test against)."""

    def __init__(self, hubble):
        self.value = hubble

    def hubble(self, a):
        return self.value


BOX = 100.0


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_particle_moves_by_v_over_aH_and_wraps(axis):
    i = axis_index(axis)
    a, hubble = 0.5, 200.0  # 1 / (a H) = 0.01 (Mpc/h) per km/s
    position = np.array([[10.0, 20.0, 30.0], [95.0, 95.0, 95.0], [2.0, 2.0, 2.0]])
    velocity = np.zeros((3, 3))
    velocity[:, i] = [500.0, 1000.0, -700.0]  # shifts 5, 10 (wraps up), -7 (wraps down)
    velocity[:, (i + 1) % 3] = 1e4  # transverse velocity must not move anything
    out = redshift_space(position, velocity, axis, a, ExplicitHubble(hubble), BOX)
    expected = position.copy()
    expected[:, i] = [position[0, i] + 5.0, position[1, i] + 10.0 - BOX, position[2, i] - 7 + BOX]
    # float32 output: rounding of numbers below 100 is below 1e-5 Mpc/h.
    np.testing.assert_allclose(out, expected, atol=1e-5)
    assert out.dtype == np.float32 and np.all((out >= 0) & (out < BOX))


def test_mapping_conserves_mass_and_moves_only_the_line_of_sight():
    rng = np.random.default_rng(3)
    position = rng.uniform(0, BOX, size=(20000, 3)).astype(np.float32)
    velocity = rng.normal(scale=3000.0, size=(20000, 3)).astype(np.float32)
    out = redshift_space(position, velocity, "y", 1.0, ExplicitHubble(100.0), BOX)
    assert np.all((out >= 0) & (out < BOX))
    assert np.array_equal(out[:, [0, 2]], position[:, [0, 2]])
    mesh = paint(out, 16, BOX)
    # every particle lands in the box exactly once: CIC mass is the particle count
    assert mesh.sum() == pytest.approx(len(position), rel=1e-12)


def test_radial_mapping_moves_along_the_line_to_the_observer():
    observer = np.array([50.0, 50.0, 50.0])
    position = np.array([[60.0, 50.0, 50.0], [50.0, 50.0, 30.0], [50.0, 50.0, 50.0], [95, 50, 50]])
    velocity = np.array(
        [[300.0, 800.0, 0.0], [0.0, 0.0, 200.0], [100.0, 100.0, 100.0], [-500, 0, 0]]
    )
    out = redshift_space_radial(position, velocity, observer, 1.0, ExplicitHubble(100.0), BOX)
    # first: radial along +x, v_r = 300 -> +3; transverse 800 km/s ignored
    # second: along -z from the observer, v_r = -200 -> moves 2 towards the observer
    # third: at the observer, does not move
    # fourth: nearest image of x = 95 is at -5, direction -x, v_r = +500 -> x = 90
    expected = np.array([[63.0, 50, 50], [50, 50, 32.0], [50, 50, 50], [90.0, 50, 50]])
    np.testing.assert_allclose(out, expected, atol=1e-5)


def test_radial_far_observer_matches_plane_parallel():
    # an observer far down the z axis sees a small patch almost plane-parallel
    rng = np.random.default_rng(4)
    position = rng.uniform(49.0, 51.0, size=(100, 3))
    velocity = rng.normal(scale=300.0, size=(100, 3))
    box = 1e6
    radial = redshift_space_radial(
        position, velocity, [50.0, 50.0, -4e5], 1.0, ExplicitHubble(100.0), box
    )
    plane = redshift_space(position, velocity, "z", 1.0, ExplicitHubble(100.0), box)
    # transverse leakage ~ (v/H) * (patch / distance) ~ 3 * 1e-5; float32 at 1e6 ~ 0.06
    np.testing.assert_allclose(radial[:, 2], plane[:, 2], atol=0.1)


@pytest.mark.parametrize("bad", ["w", 3, -1, None])
def test_bad_axis_is_a_user_error(bad):
    with pytest.raises(BullseyeError):
        redshift_space(np.zeros((1, 3)), np.zeros((1, 3)), bad, 1.0, ExplicitHubble(100.0), BOX)


def test_bad_scale_factor_and_observer_are_user_errors():
    with pytest.raises(BullseyeError):
        redshift_space(np.zeros((1, 3)), np.zeros((1, 3)), "x", 0.0, ExplicitHubble(100.0), BOX)
    with pytest.raises(BullseyeError):
        redshift_space_radial(
            np.zeros((1, 3)), np.zeros((1, 3)), [1, 2], 1.0, ExplicitHubble(100.0), BOX
        )


def test_shift_that_rounds_to_the_box_side_wraps_to_zero():
    from bullseye.fields.rsd import redshift_space
    from bullseye.sim.cosmology import PAPER_HIGH

    box = 100.0
    position = np.array([[1.0, 2.0, box - 1e-6]], dtype=np.float32)
    position[0, 2] = np.nextafter(np.float32(box), np.float32(0))
    velocity = np.zeros_like(position)
    # 1/(aH) = 0.01 Mpc/h per km/s here: the particle moves to 100 - 1e-7 Mpc/h,
    # which rounds to 100 in float32 and so must wrap to 0.
    velocity[0, 2] = (box - 1e-7 - float(position[0, 2])) / 0.01
    out = redshift_space(position, velocity, "z", 1.0, PAPER_HIGH, box)
    assert out[0, 2] == 0
    assert np.array_equal(out[0, :2], position[0, :2])
