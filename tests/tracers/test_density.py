"""The ``density`` kind: the densest fraction or the particles above a threshold of the
smoothed final density; the smoothed density keeps the mean."""

import numpy as np
import pytest

from _snapshots import points_snapshot
from bullseye import BullseyeError
from bullseye.tracers import density, make_tracers


def test_the_density_threshold_keeps_the_fraction_of_densest_particles():
    rng = np.random.default_rng(7)
    box = 32.0
    clump = 8.0 + 1.0 * rng.standard_normal((500, 3))
    snapshot = points_snapshot(np.concatenate([clump, rng.uniform(0, box, (3596, 3))]) % box, box)
    contrast = density.particle_density(snapshot)
    for fraction in (0.05, 0.1, 0.3):
        tags = density.density_tracers(snapshot, fraction)
        assert tags.sum() == round(fraction * snapshot.n_particles)
        assert contrast[tags].min() >= contrast[~tags].max()
    # the densest tenth lies in the clump, which holds an eighth of the particles
    assert density.density_tracers(snapshot, 0.1)[:500].mean() > 0.75
    with pytest.raises(BullseyeError, match="tracer fraction"):
        density.density_tracers(snapshot, 0.0)


def test_the_smoothed_density_conserves_the_mean():
    rng = np.random.default_rng(9)
    snapshot = points_snapshot(rng.uniform(0, 32.0, (4096, 3)), 32.0)
    # the CIC readout of a smoothed mesh of zero mean averages to about zero over
    # uniformly placed particles (their own shot noise aside)
    assert abs(density.particle_density(snapshot).mean()) < 0.05


def test_a_threshold_keeps_the_particles_above_it_and_refuses_a_contrast_below_minus_one():
    rng = np.random.default_rng(7)
    box = 32.0
    clump = 8.0 + 1.0 * rng.standard_normal((500, 3))
    snapshot = points_snapshot(np.concatenate([clump, rng.uniform(0, box, (3596, 3))]) % box, box)
    contrast = density.particle_density(snapshot)
    tracers = make_tracers(snapshot, "density", threshold=2.0)
    np.testing.assert_array_equal(tracers.position, snapshot.position[contrast > 2.0])
    with pytest.raises(BullseyeError, match="above -1"):
        make_tracers(snapshot, "density", threshold=-1.5)
