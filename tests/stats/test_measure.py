"""Per-slice tables of path lengths and spanning filling factors, against the
single-slice functions and brute-force definitions, on the paper's rows and columns
and on the lines of a geometry that exists only in the tests."""

import math

import numpy as np
import pytest
from scipy import ndimage

from bullseye import (
    BullseyeError,
    ensemble_median,
    measure_slices,
    path_length_curve,
    path_length_ratios,
    spanning_difference,
    spanning_filling_factor,
    wilcoxon_rank_sum,
)
from bullseye.fields.geometry import plane_parallel_lines
from bullseye.stats.measure import COLUMNS


def smooth_slices(n_slices, shape, sigma, seed):
    rng = np.random.default_rng(seed)
    return np.stack(
        [
            ndimage.gaussian_filter(rng.standard_normal(shape), sigma, mode="wrap")
            for _ in range(n_slices)
        ]
    ).astype(np.float32)


@pytest.fixture(scope="module")
def slices():
    return smooth_slices(5, (48, 40), 2.0, seed=0)


@pytest.mark.parametrize("line_of_sight", [0, 1])
def test_measure_slices_matches_the_single_slice_functions(slices, line_of_sight):
    phi = np.array([0.3, 0.05, 0.5])
    table = measure_slices(slices, line_of_sight, phi, stride=3, threads=1)
    assert tuple(table) == COLUMNS
    assert all(len(table[name]) == len(slices) * phi.size for name in COLUMNS)
    transverse = 1 - line_of_sight
    for s, field in enumerate(slices):
        rows = slice(s * phi.size, (s + 1) * phi.size)
        assert (table["slice"][rows] == s).all()
        np.testing.assert_array_equal(table["filling_factor"][rows], phi)
        for kind in ("void", "structure"):
            for direction, axis in (("los", line_of_sight), ("transverse", transverse)):
                means, counts = path_length_curve(field, phi, axis, kind, stride=3)
                np.testing.assert_array_equal(table[f"{kind}_mean_{direction}_cells"][rows], means)
                np.testing.assert_array_equal(table[f"{kind}_count_{direction}"][rows], counts)
        for direction, axis in (("los", line_of_sight), ("transverse", transverse)):
            expected = spanning_filling_factor(field, axis)
            assert (table[f"spanning_phi_{direction}"][rows] == expected).all()


def test_measure_slices_does_not_depend_on_threads(slices):
    phi = np.linspace(0.01, 0.5, 11)
    one = measure_slices(slices, 0, phi, threads=1)
    for threads in (2, 3):
        other = measure_slices(slices, 0, phi, threads=threads, periodic=False)
        for name in COLUMNS:
            np.testing.assert_array_equal(one[name], other[name])
    periodic = measure_slices(slices, 0, phi, periodic=True, threads=2)
    expected = [spanning_filling_factor(f, 0, periodic=True) for f in slices]
    np.testing.assert_array_equal(periodic["spanning_phi_los"][:: phi.size], expected)


def test_measure_slices_bad_input(slices):
    with pytest.raises(BullseyeError):
        measure_slices(slices[0], 0, [0.1])
    with pytest.raises(BullseyeError):
        measure_slices(slices, 2, [0.1])
    with pytest.raises(BullseyeError):
        measure_slices(slices, 0, [0.0, 0.1])
    with pytest.raises(BullseyeError):
        measure_slices(slices, 0, [0.1], stride=0)
    bad = slices.copy()
    bad[1, 2, 3] = np.nan
    with pytest.raises(BullseyeError):
        measure_slices(bad, 0, [0.1])


def test_ratios_leave_out_slices_without_paths():
    table = {
        "slice": np.repeat([0, 1, 2], 2),
        "filling_factor": np.tile([0.1, 0.2], 3),
        "structure_mean_los_cells": np.array([2.0, 4.0, np.nan, 3.0, 1.0, 1.0]),
        "structure_mean_transverse_cells": np.array([1.0, 2.0, 5.0, np.nan, 2.0, 4.0]),
        "spanning_phi_los": np.array([0.5, 0.5, 0.4, 0.4, 0.45, 0.45]),
        "spanning_phi_transverse": np.array([0.4, 0.4, 0.5, 0.5, 0.45, 0.45]),
    }
    phi, ratios, left_out = path_length_ratios(table, "structure")
    np.testing.assert_array_equal(phi, [0.1, 0.2])
    np.testing.assert_array_equal(ratios, [[2.0, 2.0], [np.nan, np.nan], [0.5, 0.25]])
    np.testing.assert_array_equal(left_out, [1, 1])
    median, lo, hi, error = ensemble_median(ratios)
    np.testing.assert_array_equal(median, [1.25, 1.125])
    np.testing.assert_allclose(spanning_difference(table), [0.1, -0.1, 0.0], atol=1e-15)


def test_isotropic_ensemble_ratio_is_one_and_anisotropy_is_seen():
    phi = np.array([0.1, 0.3])
    iso = measure_slices(smooth_slices(12, (64, 64), 2.0, seed=8), 0, phi, stride=2)
    _, ratios, left_out = path_length_ratios(iso, "void")
    assert left_out.tolist() == [0, 0]
    median, lo, hi, error = ensemble_median(ratios)
    # Ratio 1 within 4 errors of the median (error from the spread of single slices,
    # inflated by sqrt(pi/2) for the median of a near-Gaussian sample).
    assert np.all(np.abs(median - 1) < 4 * error * math.sqrt(math.pi / 2))
    delta = spanning_difference(iso)
    assert abs(delta.mean()) < 4 * delta.std(ddof=1) / math.sqrt(delta.size)
    rng = np.random.default_rng(9)
    stretched = np.stack(
        [
            ndimage.gaussian_filter(rng.standard_normal((64, 64)), (4.0, 2.0), mode="wrap")
            for _ in range(6)
        ]
    )
    _, ratios, _ = path_length_ratios(measure_slices(stretched, 0, phi, stride=2), "void")
    assert wilcoxon_rank_sum(ratios[:, 0], np.ones(6)) < 0.01
    assert np.all(ratios > 1.3)


# --- lines from the geometry ------------------------------------------------------------


def test_explicit_rows_and_columns_are_the_default_lines(slices):
    phi = np.array([0.05, 0.25])
    for line_of_sight in (0, 1):
        default = measure_slices(slices, line_of_sight, phi, stride=3, threads=1)
        given = measure_slices(
            slices, line_of_sight, phi, lines=plane_parallel_lines(line_of_sight, 3), threads=1
        )
        # the default lines start at stride // 2 = 1; an explicit offset picks others
        offset_one = measure_slices(slices, line_of_sight, phi, stride=3, offset=1, threads=1)
        offset_zero = measure_slices(
            slices, line_of_sight, phi, lines=plane_parallel_lines(line_of_sight, 3, 0), threads=1
        )
        for name in COLUMNS:
            np.testing.assert_array_equal(default[name], given[name])
            np.testing.assert_array_equal(default[name], offset_one[name])
        los = "void_mean_los_cells"
        assert not np.array_equal(default[los], offset_zero[los])
    lines = plane_parallel_lines(0, 3)
    with pytest.raises(BullseyeError, match="not both"):
        measure_slices(slices, 0, phi, stride=3, lines=lines)
    with pytest.raises(BullseyeError, match="not both"):
        measure_slices(slices, 0, phi, offset=0, lines=lines)
    with pytest.raises(BullseyeError, match="line families"):
        measure_slices(slices, 0, phi, lines={"line_of_sight": lines["line_of_sight"]})
    with pytest.raises(BullseyeError, match="line families"):
        measure_slices(slices, 0, phi, lines={"line_of_sight": 0, "transverse": 1})


def test_a_geometry_defined_only_in_the_tests_reaches_the_table(tmp_path, monkeypatch):
    # The geometry's planes (constant y) and lines (diagonals, anti-diagonals) pass through
    # the slices, the slice file and measure_slices; the table must hold the brute-force
    # path statistics of the walked diagonals, which rows and columns would not give.
    from _geometries import DiagonalGeometry, twin_line_path_lengths, walk_diagonals
    from bullseye.fields import geometry as geometry_module
    from bullseye.fields.slices import read_slices, slices_from_mesh, write_slices
    from bullseye.stats.thresholds import filling_factor_threshold

    geometry = DiagonalGeometry()
    noise = np.random.default_rng(12).standard_normal((16, 16, 16))
    mesh = 40 * ndimage.gaussian_filter(noise, 1.5, mode="wrap")
    sliceset = slices_from_mesh(mesh, 2.0, "redshift", geometry, stride=4)
    assert sliceset.geometry == geometry
    assert (sliceset.line_of_sight_axis, sliceset.plane_axis) == ("x", "y")
    assert sliceset.line_of_sight_array_axis == 0 and list(sliceset.plane_index) == [0, 4, 8, 12]
    unsmoothed = slices_from_mesh(mesh, 2.0, "redshift", geometry, smoothing_fraction=0)
    planes = np.stack([mesh[:, k, :] for k in (0, 4, 8, 12)])
    np.testing.assert_allclose(unsmoothed.slices, planes, rtol=1e-6, atol=1e-5)  # float32

    phi = np.array([0.05, 0.2, 0.4])
    table = measure_slices(sliceset.slices, 0, phi, lines=sliceset.line_families(3), threads=2)
    for s, field in enumerate(sliceset.slices.astype(np.float64)):
        for direction, step in (("los", 1), ("transverse", -1)):
            walked = walk_diagonals(field, step, 3)
            for i, p in enumerate(phi):
                row = s * phi.size + i
                threshold = filling_factor_threshold(field, p)
                for kind in ("void", "structure"):
                    lengths = twin_line_path_lengths(walked, threshold, kind)
                    assert table[f"{kind}_count_{direction}"][row] == lengths.size
                    mean = table[f"{kind}_mean_{direction}_cells"][row]
                    if lengths.size:  # the table sums per segment: rounding only
                        assert mean == pytest.approx(lengths.mean(), rel=1e-12)
                    else:
                        assert np.isnan(mean)
        rows = slice(s * phi.size, (s + 1) * phi.size)
        assert (table["spanning_phi_los"][rows] == spanning_filling_factor(field, 0)).all()
    rows_and_columns = measure_slices(sliceset.slices, 0, phi, stride=3, threads=2)
    assert not np.array_equal(table["void_mean_los_cells"], rows_and_columns["void_mean_los_cells"])

    # The file records the geometry; it reads back once its kind is known.
    write_slices(tmp_path / "diagonal.h5", sliceset)
    with pytest.raises(BullseyeError, match="unknown geometry 'test-diagonal'"):
        read_slices(tmp_path / "diagonal.h5")
    monkeypatch.setitem(geometry_module.GEOMETRIES, DiagonalGeometry.kind, DiagonalGeometry)
    back = read_slices(tmp_path / "diagonal.h5")
    assert back.geometry == geometry
    again = measure_slices(back.slices, 0, phi, lines=back.line_families(3), threads=1)
    for name in COLUMNS:
        np.testing.assert_array_equal(again[name], table[name])


# --- real-space sets: each on its own planes ----------------------------------------------


def _ratio_twin(image, line_of_sight_array_axis, filling_factor, stride, kind):
    """Brute-force r = mean_L / mean_T of one slice: the threshold from an explicit sort, the
    lines picked one by one at stride // 2 + l stride, paths walked by the pure-Python twin."""
    from _geometries import twin_line_path_lengths

    image = np.asarray(image, dtype=np.float64)
    descending = np.sort(image.ravel())[::-1]
    k = round(filling_factor * image.size)
    threshold = 0.5 * (descending[k - 1] + descending[k])
    picked = range(stride // 2, image.shape[0], stride)
    columns = [image[:, j] for j in picked]  # lines along array axis 0
    rows = [image[i, :] for i in picked]  # lines along array axis 1
    along, across = (columns, rows) if line_of_sight_array_axis == 0 else (rows, columns)
    means = [twin_line_path_lengths(lines, threshold, kind).mean() for lines in (along, across)]
    return means[0] / means[1]


def test_real_space_sets_are_not_mirror_pairs_on_an_anisotropic_mesh():
    # A field stretched along z (Gaussian filter 1, 1 and 3 cells along x, y, z). Real x is
    # measured on the planes of constant z (isotropic there), real y on those of constant x
    # (line of sight y, transverse z: long transverse paths, r < 1), real z on those of
    # constant y (line of sight z: r > 1). With real x and y on the same constant-z planes
    # (bullseye 0.4) every slice gave r_y = 1 / r_x exactly.
    from bullseye.fields.slices import slices_from_mesh

    n, stride, phi = 32, 4, np.array([0.1, 0.3])
    noise = np.random.default_rng(21).standard_normal((n, n, n))
    mesh = ndimage.gaussian_filter(noise, (1.0, 1.0, 3.0), mode="wrap")
    mesh *= 3.0 / mesh.std()  # xi(0) = 9: every slice has a correlation length
    ratios, sets = {}, {}
    for axis in "xyz":
        sliceset = slices_from_mesh(mesh, 1.0, "real", axis, stride=stride, smoothing_fraction=0)
        sets[axis] = sliceset
        table = measure_slices(
            sliceset.slices,
            sliceset.line_of_sight_array_axis,
            phi,
            lines=sliceset.line_families(stride),
            threads=1,
        )
        _, ratios[axis], _ = path_length_ratios(table, "void")
        if axis == "y":
            # Slice 1 is the plane x = 4 (array axes y, z; y along array axis 0), unsmoothed.
            assert sliceset.plane_axis == "x" and sliceset.plane_index[1] == 4
            np.testing.assert_allclose(sliceset.slices[1], mesh[4], rtol=1e-6, atol=1e-5)
            expected = _ratio_twin(sliceset.slices[1], 0, 0.1, stride, "void")
            assert ratios["y"][1, 0] == pytest.approx(expected, rel=1e-12)
    product = ratios["x"] * ratios["y"]
    assert np.all(np.abs(product - 1) > 1e-3)  # no slice of real y mirrors one of real x
    # The check has teeth: real y on real x's planes (the old rule) mirrors every slice.
    old_rule = measure_slices(
        sets["x"].slices, 1, phi, lines=plane_parallel_lines(1, stride), threads=1
    )
    _, old_y, _ = path_length_ratios(old_rule, "void")
    np.testing.assert_allclose(ratios["x"] * old_y, 1.0, rtol=1e-12)
    assert np.median(ratios["y"][:, 0]) < 0.8 < 1.25 < np.median(ratios["z"][:, 0])
    assert 0.8 < np.median(ratios["x"][:, 0]) < 1.25
