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
    "space, axis, plane_axis, los_array_axis",
    [
        # redshift space: the paper's planes, constant z unless the line of sight is z
        ("redshift", "x", "z", 0),
        ("redshift", "y", "z", 1),
        ("redshift", "z", "x", 1),
        # real space: the planes normal to the axis before the line of sight (x -> z,
        # y -> x, z -> y); in the plane normal to d the axis after d plays line of sight
        ("real", "x", "z", 0),
        ("real", "y", "x", 0),
        ("real", "z", "y", 1),
    ],
)
def test_plane_parallel_planes_in_each_space(space, axis, plane_axis, los_array_axis):
    geometry = PlaneParallel(axis)
    planes = geometry.slice_planes(space)
    assert planes == SlicePlanes(plane_axis, los_array_axis)
    assert planes.array_axes[planes.line_of_sight_array_axis] == axis
    assert plane_axis not in planes.array_axes
    assert list(planes.array_axes) == [a for a in "xyz" if a != plane_axis]
    with pytest.raises(BullseyeError, match="real or redshift"):
        geometry.slice_planes("fourier")


def test_real_space_sets_take_three_plane_families_and_no_plane_twice():
    # Cut from a labelled mesh, each real-space set must be the planes normal to its own
    # axis (z, x, y for x, y, z), every kept plane cut once, whole, and no plane in two sets.
    n, stride = 16, 4
    mesh = _labelled_mesh(n)
    seen = []
    for axis, normal in (("x", "z"), ("y", "x"), ("z", "y")):
        slices, plane_index = extract_slices(mesh, PlaneParallel(axis), stride, space="real")
        assert PlaneParallel(axis).slice_planes("real").plane_axis == normal
        np.testing.assert_array_equal(plane_index, np.arange(0, n, stride))
        d = "xyz".index(normal)
        for image, plane in zip(slices, plane_index, strict=True):
            cells = _cells(image)
            assert (cells[..., d] == plane).all()  # one whole plane normal to d
            others = [c for c in range(3) if c != d]
            assert len({tuple(c) for c in cells[..., others].reshape(-1, 2)}) == n * n
            seen.append((normal, int(plane)))
    assert len(seen) == len(set(seen)) == 3 * n // stride
    assert {normal for normal, _ in seen} == {"x", "y", "z"}


def _lines_of_cells(n, stride, offset, space="real"):
    """Every 3-D line of cells each set of a space samples, as {axis: set of (direction,
    ((fixed axis, coordinate), (fixed axis, coordinate)))}, read off a labelled mesh."""
    mesh = _labelled_mesh(n)
    out = {}
    for axis in "xyz":
        geometry = PlaneParallel(axis)
        slices, _ = extract_slices(mesh, geometry, stride, space=space)
        lines = set()
        for image in slices:
            for family in geometry.line_families(space, stride, offset).values():
                for line in _cells(family.sample(image).values):
                    varying = [c for c in range(3) if len(set(line[:, c])) > 1]
                    assert len(varying) == 1 and sorted(line[:, varying[0]]) == list(range(n))
                    fixed = tuple(("xyz"[c], int(line[0, c])) for c in range(3) if c != varying[0])
                    lines.add(("xyz"[varying[0]], fixed))
        out[axis] = lines
    return out


def test_no_line_of_cells_is_sampled_by_two_real_space_sets():
    # docs/science.md sections 3.2 and 4.1: planes at multiples of 4, lines at 2 mod 4.
    n, stride = 16, 4
    lines = _lines_of_cells(n, stride, None)
    for axis in "xyz":  # 4 planes x 2 families x 4 lines per set
        assert len(lines[axis]) == (n // stride) * 2 * (n // stride)
    assert not lines["x"] & lines["y"]
    assert not lines["y"] & lines["z"]
    assert not lines["z"] & lines["x"]
    # The same check has teeth: with the lines on the planes' multiples (offset 0, as before),
    # the line along y at x = 0 in the plane z = 0 (real x) is also the line along y at z = 0
    # in the plane x = 0 (real y); each pair of sets shares lines.
    shared = _lines_of_cells(n, stride, 0)
    assert ("y", (("x", 0), ("z", 0))) in shared["x"] & shared["y"]
    assert shared["x"] & shared["y"] and shared["y"] & shared["z"] and shared["z"] & shared["x"]


@pytest.mark.parametrize("space", ["real", "redshift"])
@pytest.mark.parametrize("axis", ["x", "y", "z"])
@pytest.mark.parametrize("stride, offset, first", [(4, None, 2), (4, 0, 0), (4, 2, 2), (3, 1, 1)])
def test_line_families_run_along_and_across_the_line_of_sight(space, axis, stride, offset, first):
    # Sampled on the slices of a labelled mesh, each line of sight line must step by one
    # cell along the named axis (cyclically) with the other two coordinates fixed, and each
    # transverse line along the other in-plane axis; the lines sit at first + l * stride,
    # first = stride // 2 by default (offset None).
    n = 8
    geometry = PlaneParallel(axis)
    slices, plane_index = extract_slices(_labelled_mesh(n), geometry, stride=4, space=space)
    planes = geometry.slice_planes(space)
    families = geometry.line_families(space, stride, offset)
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
            np.testing.assert_array_equal(cells[:, 0, c], np.arange(first, n, stride))
            assert (cells[..., c] == cells[:, :1, c]).all()


def test_lines_default_to_half_a_stride_off_the_planes():
    for stride in (1, 2, 3, 4, 5):
        assert ArrayLines(0, stride) == ArrayLines(0, stride, stride // 2)
        assert ArrayLines(1, stride).offset == stride // 2
    assert plane_parallel_lines(1, 4) == plane_parallel_lines(1, 4, 2)
    assert PlaneParallel("y").line_families("real") == plane_parallel_lines(0, 4, 2)
    assert PlaneParallel("z").line_families("redshift", 6) == plane_parallel_lines(1, 6, 3)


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
