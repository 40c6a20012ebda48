"""The geometry value and its line families: the paper's planes, orientation and rows and
columns, the redshift-space mapping, the file attributes, and lines checked cell by cell."""

import dataclasses

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.fields.geometry import (
    GEOMETRIES,
    LINE_FAMILIES,
    ArrayLines,
    PlaneParallel,
    SlicePlanes,
    as_geometry,
    extract_slices,
    geometry_from_attributes,
    plane_parallel_lines,
)
from bullseye.fields.rsd import redshift_space
from bullseye.sim.snapshot import Snapshot


def _labelled_mesh(n):
    """Cell (i, j, k) holds i * 10000 + j * 100 + k: every value names its cell."""
    i, j, k = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    return (i * 10000 + j * 100 + k).astype(np.float64)


def _cells(values):
    """(i, j, k) of each value of a labelled mesh."""
    values = np.rint(values).astype(np.int64)
    return np.stack([values // 10000, values // 100 % 100, values % 100], axis=-1)


@pytest.mark.parametrize(
    "axis, plane_axis, los_array_axis", [("x", "z", 0), ("y", "z", 1), ("z", "x", 1)]
)
def test_plane_parallel_keeps_the_papers_planes_in_both_spaces(axis, plane_axis, los_array_axis):
    geometry = PlaneParallel(axis)
    for space in ("real", "redshift"):
        planes = geometry.slice_planes(space)
        assert planes == SlicePlanes(plane_axis, los_array_axis)
        assert planes.array_axes[planes.line_of_sight_array_axis] == axis
        assert plane_axis not in planes.array_axes
    with pytest.raises(BullseyeError, match="real or redshift"):
        geometry.slice_planes("fourier")


@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("stride, offset", [(4, 0), (4, 2), (3, 1)])
def test_line_families_run_along_and_across_the_line_of_sight(axis, stride, offset):
    # Sampled on the slices of a labelled mesh, each line of sight line must step by one
    # cell along the named axis (cyclically) with the other two coordinates fixed, and each
    # transverse line along the other in-plane axis; the lines sit at offset + l * stride.
    n = 8
    geometry = PlaneParallel(axis)
    slices, plane_index = extract_slices(_labelled_mesh(n), geometry, stride=4)
    planes = geometry.slice_planes("redshift")
    families = geometry.line_families("redshift", stride, offset)
    assert tuple(families) == LINE_FAMILIES
    for image, plane in zip(slices, plane_index, strict=True):
        for name, along in (("line_of_sight", axis), ("transverse", None)):
            if along is None:
                along = planes.array_axes[1 - planes.line_of_sight_array_axis]
            across = next(a for a in planes.array_axes if a != along)
            sampled = families[name].sample(image)
            assert sampled.periodic and sampled.valid is None
            assert sampled.values.flags.c_contiguous and sampled.values.dtype == np.float64
            cells = _cells(sampled.values)
            a, c, p = ("xyz".index(x) for x in (along, across, planes.plane_axis))
            assert (cells[..., p] == plane).all()
            np.testing.assert_array_equal(
                cells[..., a], np.broadcast_to(np.arange(n), cells.shape[:2])
            )
            np.testing.assert_array_equal(cells[:, 0, c], np.arange(offset, n, stride))
            assert (cells[..., c] == cells[:, :1, c]).all()


def test_array_lines_sample_the_mask_with_the_values():
    rng = np.random.default_rng(2)
    image = rng.standard_normal((6, 9)).astype(np.float32)
    mask = rng.random((6, 9)) < 0.7
    for axis, expected_lines in ((0, [1, 4, 7]), (1, [1, 4])):
        sampled = ArrayLines(axis, stride=3, offset=1).sample(image, mask)
        for l, index in enumerate(expected_lines):
            line = image[:, index] if axis == 0 else image[index]
            keep = mask[:, index] if axis == 0 else mask[index]
            assert np.array_equal(sampled.values[l], line.astype(np.float64))
            assert np.array_equal(sampled.valid[l], keep)
    with pytest.raises(BullseyeError, match="one boolean per cell"):
        ArrayLines(0).sample(image, mask[:, :3])
    with pytest.raises(BullseyeError, match="2-D"):
        ArrayLines(0).sample(image[0])


@pytest.mark.parametrize(
    "arguments, message",
    [((2,), "axis"), ((0, 0), "stride"), ((0, 4, 4), "offset"), ((0, 4, -1), "offset")],
)
def test_bad_line_families_are_user_errors(arguments, message):
    with pytest.raises(BullseyeError, match=message):
        ArrayLines(*arguments)
    with pytest.raises(BullseyeError, match="line_of_sight_array_axis"):
        plane_parallel_lines(2)


def _moving_snapshot(n=40, box=20.0, seed=4):
    rng = np.random.default_rng(seed)
    position = rng.uniform(0, box, size=(n, 3)).astype(np.float32)
    return Snapshot(
        box_size=box,
        scale_factor=0.8,
        omega_m=0.3,
        omega_lambda=0.7,
        h=0.7,
        position=position,
        velocity=rng.normal(0, 500.0, size=(n, 3)).astype(np.float32),
        id=np.arange(n, dtype=np.uint64),
    )


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_plane_parallel_positions_are_the_redshift_mapping_along_its_axis(axis):
    snap = _moving_snapshot()
    geometry = PlaneParallel(axis)
    assert geometry.positions(snap, "real") is snap.position
    moved = geometry.positions(snap, "redshift")
    expected = redshift_space(
        snap.position, snap.velocity, axis, 0.8, snap.cosmology(), snap.box_size
    )
    assert np.array_equal(moved, expected)
    # only the line-of-sight coordinate moved
    other = [i for i in range(3) if i != "xyz".index(axis)]
    assert np.array_equal(moved[:, other], snap.position[:, other])
    assert not np.array_equal(moved, snap.position)
    with pytest.raises(BullseyeError, match="real or redshift"):
        geometry.positions(snap, "fourier")


def test_axis_names_geometries_and_attributes():
    assert PlaneParallel() == PlaneParallel("z") == PlaneParallel(2) == PlaneParallel("Z")
    assert as_geometry("y") == PlaneParallel("y")
    geometry = PlaneParallel("x")
    assert as_geometry(geometry) is geometry
    with pytest.raises(BullseyeError, match="x, y or z"):
        PlaneParallel("w")
    with pytest.raises(dataclasses.FrozenInstanceError):
        geometry.axis = "y"
    attributes = geometry.attributes()
    assert attributes == {"geometry": "plane-parallel", "geometry_axis": "x"}
    assert geometry_from_attributes(attributes) == geometry
    assert GEOMETRIES["plane-parallel"] is PlaneParallel
    with pytest.raises(BullseyeError, match="unknown geometry 'observer'"):
        geometry_from_attributes({"geometry": "observer"})
    with pytest.raises(BullseyeError, match="geometry_axis"):
        geometry_from_attributes({"geometry": "plane-parallel"})
