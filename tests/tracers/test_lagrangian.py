"""The ``lagrangian`` kind: the tags of tag_particles (their own tests are in
tests/fields/test_bias.py), subsampled; the subsample keeps the tagged fraction's meaning."""

import numpy as np
import pytest

from _snapshots import lattice_snapshot
from bullseye.tracers import make_tracers
from bullseye.tracers.lagrangian import tag_particles


def test_the_kind_selects_the_particles_above_nu_sigma_of_a_gaussian_field():
    field = np.random.default_rng(13).normal(size=(32, 32, 32))
    snap = lattice_snapshot(field, 64.0)
    tracers = make_tracers(snap, "lagrangian", nu=1.0, kernel="grid")
    # P(x > 1 sigma) = 0.158655; binomial sd with 32^3 cells is 2.0e-3
    assert tracers.n_tracers / snap.n_particles == pytest.approx(0.158655, abs=4 * 2.0e-3)
    tags = tag_particles(snap, nu=1.0, kernel="grid")
    np.testing.assert_array_equal(tracers.position, snap.position[tags])


def test_a_subsample_of_the_tags_keeps_their_mean_initial_overdensity():
    # Subsampling at random cannot change what the tags are: the mean tagging field over
    # the subsample equals that over all tags within its sampling error.
    field = np.random.default_rng(21).normal(size=(32, 32, 32))
    snap = lattice_snapshot(field, 64.0)
    tags = tag_particles(snap, nu=0.5, kernel="grid")
    index = {tuple(p): i for i, p in enumerate(snap.position)}
    sub = make_tracers(snap, "lagrangian", seed=2, number_density=0.01, nu=0.5, kernel="grid")
    values = field.ravel()[[index[tuple(p)] for p in sub.position]]
    full = field.ravel()[tags]
    error = full.std() / np.sqrt(len(values))
    assert values.mean() == pytest.approx(full.mean(), abs=4 * error)
