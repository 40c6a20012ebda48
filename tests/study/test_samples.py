"""Samples of the per-slice table: slices keyed by the mesh plane they are, pairing only the
same plane, and which samples can be paired slice by slice at all (docs/science.md 3.2)."""

import numpy as np
import pytest

from bullseye.study import samples

#: The plane normal of each (space, line of sight): docs/science.md section 3.2.
NORMALS = {
    ("redshift", "x"): "z",
    ("redshift", "y"): "z",
    ("redshift", "z"): "x",
    ("real", "x"): "z",
    ("real", "y"): "x",
    ("real", "z"): "y",
}


def _value(realization, normal, plane):
    """A value that names its mesh plane, so that a pair of two planes shows."""
    return 1000.0 * realization + 100.0 * "xyz".index(normal) + plane


def _table(specs, realizations=2, n=16, phis=(0.1, 0.2)):
    """A per-slice table for ``specs``: {(model, space): (axes, stride, shift)}. Each model's
    slices are numbered from 0, at planes 0, stride, 2 stride, ...; ``shift`` offsets the
    values of that model (one value per plane). Rows come in reverse slice order."""
    rows = {k: [] for k in ("model", "space", "realization", "axis", "slice", "plane_index")}
    rows["filling_factor"], rows["void_ratio"] = [], []
    for (model, space), (axes, stride, shift) in specs.items():
        for r in range(realizations):
            for axis in axes:
                planes = list(range(0, n, stride))
                for s in reversed(range(len(planes))):
                    for phi in phis:
                        normal = NORMALS[space, axis]
                        head = (model, space, r, axis, s, planes[s])
                        for key, v in zip(rows, head, strict=False):
                            rows[key].append(v)
                        rows["filling_factor"].append(phi)
                        rows["void_ratio"].append(_value(r, normal, planes[s]) + shift)
    return {k: np.array(v) for k, v in rows.items()}


def test_plane_normals_are_the_geometrys():
    for (space, axis), normal in NORMALS.items():
        assert samples.plane_normal(space, axis) == normal


def test_slices_are_keyed_by_their_plane():
    results = _table({("high", "real"): ("xyz", 4, 0.0)})
    mask = samples.one_per_slice(results, samples.select(results, model="high"))
    keys = samples.slice_keys(results, mask)
    expected = [
        (int(r), str(a), NORMALS["real", a], int(p))
        for r, a, p in zip(
            results["realization"][mask], results["axis"][mask], results["plane_index"][mask],
            strict=True,
        )
    ]  # fmt: skip
    assert keys == expected and len(set(keys)) == len(keys) == 2 * 3 * 4


def test_paired_pairs_the_same_plane_not_the_same_slice_number():
    # Model b cuts every 8th plane: its slice 1 is plane 8, model a's slice 1 plane 4. The
    # pairs must be the planes both have (0 and 8), a's value beside b's of the same plane.
    results = _table({("a", "redshift"): ("xyz", 4, 0.0), ("b", "redshift"): ("xyz", 8, 0.5)})
    a = samples.sample(results, "void_ratio", "a", "redshift", 0.1)
    b = samples.sample(results, "void_ratio", "b", "redshift", 0.1)
    va, vb, boxes_a, boxes_b = samples.paired(a, b)
    assert len(va) == 2 * 3 * 2  # realizations x axes x shared planes
    np.testing.assert_array_equal(vb - va, 0.5)
    assert set(np.asarray(va) % 100) == {0.0, 8.0}
    assert list(boxes_a) == list(boxes_b)


def test_real_and_redshift_pair_only_the_planes_they_share():
    # Along x both spaces cut the constant-z planes; along y and z the planes differ.
    specs = {("m", "real"): ("xyz", 4, 0.0), ("m", "redshift"): ("xyz", 4, 0.5)}
    results = _table(specs)
    real = samples.sample(results, "void_ratio", "m", "real", 0.1)
    redshift = samples.sample(results, "void_ratio", "m", "redshift", 0.1)
    va, vb, boxes, _ = samples.paired(real, redshift)
    assert len(va) == 2 * 4 and {b.split(":")[1] for b in boxes} == {"x"}
    np.testing.assert_array_equal(vb - va, 0.5)
    # A slice number alone would have paired all 24 slices, most of them different planes.
    assert len(real[0]) == len(redshift[0]) == 24


@pytest.mark.parametrize(
    "specs, expected",
    [
        # the same space: always (paired() keeps the planes both have)
        ({("a", "redshift"): ("xyz", 4, 0), ("b", "redshift"): ("xyz", 4, 0)}, True),
        ({("a", "real"): ("xyz", 4, 0), ("b", "real"): ("xyz", 8, 0)}, True),
        # real against redshift space: the planes differ along y and z
        ({("m", "real"): ("xyz", 4, 0), ("m", "redshift"): ("xyz", 4, 0)}, False),
        ({("m", "real"): ("yz", 4, 0), ("m", "redshift"): ("yz", 4, 0)}, False),
        # ... but along x alone both cut the constant-z planes
        ({("m", "real"): ("x", 4, 0), ("m", "redshift"): ("x", 4, 0)}, True),
        # different lines of sight are different planes
        ({("m", "real"): ("x", 4, 0), ("m", "redshift"): ("xy", 4, 0)}, False),
    ],
)
def test_slice_pairable(specs, expected):
    results = _table(specs)
    (model_a, space_a), (model_b, space_b) = specs
    assert samples.slice_pairable(results, (model_a, space_a), (model_b, space_b)) is expected
    assert samples.slice_pairable(results, (model_b, space_b), (model_a, space_a)) is expected


def test_a_sample_absent_from_the_table_cannot_be_paired_across_spaces():
    results = _table({("m", "real"): ("xyz", 4, 0)})
    assert samples.slice_pairable(results, ("m", "real"), ("other", "redshift")) is False


def test_a_table_without_plane_index_keys_by_slice_number():
    results = _table({("a", "redshift"): ("xyz", 4, 0.0), ("b", "redshift"): ("xyz", 4, 0.5)})
    del results["plane_index"]
    a = samples.sample(results, "void_ratio", "a", "redshift", 0.1)
    b = samples.sample(results, "void_ratio", "b", "redshift", 0.1)
    va, vb, _, _ = samples.paired(a, b)
    assert len(va) == 24
    np.testing.assert_array_equal(vb - va, 0.5)
