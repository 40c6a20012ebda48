"""The bias task tags with its model's kernel: the same tags as fields.bias called directly."""

import json

import numpy as np
import pytest

from _snapshots import lattice_snapshot
from bullseye.fields.bias import (
    PAPER_TAGGING_RADIUS,
    find_nu_for_bias,
    measure_bias,
    tag_particles,
)
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.ic import linear_field
from bullseye.snapshots.format import read_snapshot, write_snapshot
from bullseye.study import rundir
from bullseye.study.models import Model, Tag
from bullseye.study.tasks import Task, bias_params


@pytest.fixture(scope="module")
def snapshot_path(tmp_path_factory):
    """A 32^3 Zel'dovich snapshot of a BBKS field in 64 Mpc/h (2 Mpc/h cells), ids in
    lattice order, with its ic/delta_linear."""
    n, box = 32, 64.0
    snapshot = lattice_snapshot(linear_field(n, box, Cosmology(), seed=7), box, 1.0)
    path = tmp_path_factory.mktemp("snapshot") / "high_r0.h5"
    write_snapshot(path, snapshot)
    return path


def _run_bias(tmp_path, tag):
    """The study's bias task of ``tag`` (realization 0) and the path of its output."""
    task = Task("bias", "bias/b/r0", "bias/b_r0.npz", bias_params(Model("b", tag=tag), 0), key="k")
    return task, tmp_path / task.output


@pytest.mark.parametrize("radius", [None, 2.0])
def test_a_gaussian_tag_tags_with_its_radius(snapshot_path, tmp_path, radius):
    high = Model("high", 1.0)
    tag = Tag(high, nu=1.0, kernel="gaussian", radius=radius)
    task, out = _run_bias(tmp_path, tag)
    record = rundir.execute_task(tmp_path, task, [str(snapshot_path)])
    want_radius = PAPER_TAGGING_RADIUS if radius is None else radius
    assert task.params["radius"] == want_radius
    snapshot = read_snapshot(snapshot_path)
    direct = tag_particles(snapshot, nu=1.0, kernel="gaussian", smoothing_radius=want_radius)
    with np.load(out) as f:
        tags, stored = f["tags"], json.loads(str(f["measured"]))
    assert np.array_equal(tags, direct)
    # The radius matters here: the other radius (and the cic field) tag other particles.
    other = 2.0 if radius is None else PAPER_TAGGING_RADIUS
    assert not np.array_equal(tags, tag_particles(snapshot, 1.0, "gaussian", other))
    assert not np.array_equal(tags, tag_particles(snapshot, 1.0, "cic"))
    measured = record["result"]
    assert measured == stored
    assert measured["kernel"] == "gaussian" and measured["radius_mpc_h"] == want_radius
    k_max = measured["k_max_h_mpc"]
    assert measured["b_sigma8"] == measure_bias(snapshot, direct, k_max=k_max)["b_sigma8"]


def test_a_target_bias_is_searched_on_the_tags_kernel(snapshot_path, tmp_path):
    snapshot = read_snapshot(snapshot_path)
    tag = Tag(Model("high", 1.0), target_bias=1.8, kernel="gaussian", radius=1.5)
    task, out = _run_bias(tmp_path, tag)
    measured = rundir.execute_task(tmp_path, task, [str(snapshot_path)])["result"]
    nu = find_nu_for_bias(snapshot, 1.8, kernel="gaussian", smoothing_radius=1.5)
    assert measured["nu"] == nu
    with np.load(out) as f:
        assert np.array_equal(f["tags"], tag_particles(snapshot, nu, "gaussian", 1.5))
    # Brent's root to 1e-3 in nu; b moves ~0.5 per unit nu here, and b(nu) is a step function
    # of a finite lattice: b within 0.01 of the target.
    assert measured["b_sigma8"] == pytest.approx(1.8, abs=0.01)
    assert nu != find_nu_for_bias(snapshot, 1.8, kernel="gaussian")  # the radius is used


def test_a_cic_tag_reports_its_kernel_and_no_radius(snapshot_path, tmp_path):
    task, out = _run_bias(tmp_path, Tag(Model("high", 1.0)))
    measured = rundir.execute_task(tmp_path, task, [str(snapshot_path)])["result"]
    assert measured["kernel"] == "cic" and "radius_mpc_h" not in measured
    with np.load(out) as f:
        assert np.array_equal(f["tags"], tag_particles(read_snapshot(snapshot_path), 1.0, "cic"))
