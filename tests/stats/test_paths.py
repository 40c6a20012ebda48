"""Path lengths between contour crossings: a pure-Python twin, fields with known
answers, the exact lattice crossing statistics of a Gaussian sequence, and lines of
any family (offset rows, diagonals) against the twin on the same lines."""

import numpy as np
import pytest
from scipy import integrate, stats

from _geometries import Diagonals, twin_line_path_lengths, walk_diagonals
from bullseye import BullseyeError, mean_path_length, path_length_curve, path_lengths
from bullseye.fields.geometry import ArrayLines, LineFamily, SampledLines
from bullseye.stats.thresholds import filling_factor_threshold


def twin_path_lengths(field, threshold, axis, kind, stride, offset=0):
    """Obviously-correct path lengths along every ``stride``-th row or column from ``offset``
    (:func:`_geometries.twin_line_path_lengths` on the lines picked one by one)."""
    field = np.asarray(field, dtype=float)
    if axis == 0:
        lines = [field[:, j] for j in range(offset, field.shape[1], stride)]
    else:
        lines = [field[i, :] for i in range(offset, field.shape[0], stride)]
    return twin_line_path_lengths(lines, threshold, kind)


def smooth_gaussian_field(shape, sigma, rng):
    """A periodic Gaussian random field with spectrum exp(-k^2 sigma^2 / 2) per axis
    (sigma in cells, one per axis), unit variance."""
    k = [np.fft.fftfreq(n) * 2 * np.pi for n in shape]
    kx, ky = np.meshgrid(*k, indexing="ij")
    amplitude = np.exp(-0.25 * ((kx * sigma[0]) ** 2 + (ky * sigma[1]) ** 2))
    field = np.fft.ifft2(np.fft.fft2(rng.standard_normal(shape)) * amplitude).real
    return (field - field.mean()) / field.std()


@pytest.mark.parametrize("seed", range(40))
def test_twin_agrees_exactly_on_random_fields(seed):
    rng = np.random.default_rng(seed)
    field = rng.standard_normal((rng.integers(2, 11), rng.integers(2, 11)))
    if seed % 3 == 0:
        field = np.round(field, 1)  # ties among values and with thresholds
    stride = int(rng.integers(1, 4))
    thresholds = [float(v) for v in rng.choice(field.ravel(), 3)]
    thresholds += [filling_factor_threshold(field, p) for p in (0.1, 0.3, 0.5)]
    thresholds += [field.min() - 1, field.max() + 1]
    for threshold in thresholds:
        for axis in (0, 1):
            for kind in ("void", "structure"):
                fast = path_lengths(field, threshold, axis, kind, stride)
                # the default lines start half a stride in (docs/science.md section 4.1)
                slow = twin_path_lengths(field, threshold, axis, kind, stride, stride // 2)
                # Same interpolation formula in the same float64 order: bit-identical.
                assert np.array_equal(np.sort(fast), np.sort(slow))


@pytest.mark.parametrize("seed", range(10))
def test_curve_is_the_mean_of_the_paths(seed):
    rng = np.random.default_rng(100 + seed)
    field = rng.standard_normal((rng.integers(4, 20), rng.integers(4, 20)))
    phi = rng.uniform(0.02, 0.98, 7)
    stride = int(rng.integers(1, 4))
    for axis in (0, 1):
        for kind in ("void", "structure"):
            means, counts = path_length_curve(field, phi, axis, kind, stride)
            for p, mean, count in zip(phi, means, counts, strict=True):
                slow = twin_path_lengths(
                    field, filling_factor_threshold(field, p), axis, kind, stride, stride // 2
                )
                assert count == slow.size
                if count == 0:
                    assert np.isnan(mean)
                    assert np.isnan(mean_path_length(field, p, axis, kind, stride))
                else:
                    # The curve sums per segment, not per path: rounding only.
                    assert mean == pytest.approx(slow.mean(), rel=1e-12)
                    assert mean_path_length(field, p, axis, kind, stride) == pytest.approx(
                        slow.mean(), rel=1e-12
                    )


def test_stripes():
    # cos((j + 1/2) 2 pi / 8): symmetric about the threshold 0 at phi = 1/2, and
    # the linear interpolation between +-cos(3 pi / 8) crosses exactly mid-cell.
    j = np.arange(16)
    field = np.tile(np.cos(2 * np.pi * (j + 0.5) / 8), (12, 1))
    threshold = filling_factor_threshold(field, 0.5)
    assert threshold == pytest.approx(0.0, abs=1e-15)
    for kind in ("void", "structure"):
        across = path_lengths(field, threshold, 1, kind, stride=4)
        assert across.size == 3 * 2  # 3 rows used, two periods each
        np.testing.assert_allclose(across, 4.0, rtol=0, atol=1e-12)
        # Along the stripes nothing crosses: each used column is one 2n path of its side.
        along = path_lengths(field, threshold, 0, kind, stride=1)
        np.testing.assert_array_equal(along, np.full(8, 24.0))


def test_single_disc_and_the_2n_rule():
    # A digital disc of ones in zeros at threshold 1/2: crossings fall exactly
    # midway, so a row's structure path is its run of ones and its void the rest;
    # a row that misses the disc is one void of twice the box and no structure.
    n = 20
    i, j = np.mgrid[:n, :n]
    disc = ((i - 9.5) ** 2 + (j - 8.0) ** 2 < 5.3**2).astype(float)
    runs = disc.sum(axis=1)
    structure = path_lengths(disc, 0.5, 1, "structure", stride=1)
    void = path_lengths(disc, 0.5, 1, "void", stride=1)
    np.testing.assert_array_equal(structure, runs[runs > 0])
    np.testing.assert_array_equal(void, np.where(runs > 0, n - runs, 2.0 * n))
    assert 0 < (runs == 0).sum() < n


def test_checkerboard():
    field = (-1.0) ** np.add.outer(np.arange(8), np.arange(6))
    for axis in (0, 1):
        for kind in ("void", "structure"):
            lengths = path_lengths(field, 0.0, axis, kind, stride=1)
            assert lengths.size == field.size // 2
            np.testing.assert_array_equal(lengths, 1.0)


def test_no_path_gives_nan():
    # Rows 2, 6, 10 (stride 4, from 2) lie wholly below every threshold: voids of 2n, no
    # structure.
    field = np.zeros((12, 10))
    field[1::4] = 1.0 + np.arange(10) / 100
    assert np.isnan(mean_path_length(field, 0.25, 1, "structure"))
    assert mean_path_length(field, 0.25, 1, "void") == 20.0
    means, counts = path_length_curve(field, [0.1, 0.25], 1, "structure")
    assert np.isnan(means).all() and counts.tolist() == [0, 0]


def test_paths_wrap_around_the_boundary():
    line = np.array([[5.0, 0, 0, 0, 0, 0, 0, 5.0]])
    field = np.repeat(line, 2, axis=0)
    # up at 6 + 2.5/5 = 6.5, down at 0 + 0.5: a structure of 0.5 + 8 - 6.5 = 2 cells.
    assert path_lengths(field, 2.5, 1, "structure", stride=2).tolist() == [2.0]
    assert path_lengths(field, 2.5, 1, "void", stride=2).tolist() == [6.0]
    # The crossing in the segment from the last cell back to the first.
    field[:, 0] = 0.0
    assert path_lengths(field, 2.5, 1, "structure", stride=2).tolist() == [1.0]
    assert path_lengths(field, 2.5, 1, "void", stride=2).tolist() == [7.0]


def test_transposition_and_lengths_add_up():
    rng = np.random.default_rng(7)
    field = smooth_gaussian_field((32, 24), (2.0, 2.0), rng)
    threshold = filling_factor_threshold(field, 0.3)
    for kind in ("void", "structure"):
        np.testing.assert_array_equal(
            path_lengths(field, threshold, 0, kind), path_lengths(field.T, threshold, 1, kind)
        )
    # Along every line the void and structure paths tile it, and a line without
    # a crossing counts twice (the 2n rule).
    void = path_lengths(field, threshold, 1, "void", stride=1)
    structure = path_lengths(field, threshold, 1, "structure", stride=1)
    above = field > threshold
    empty = np.sum(above.all(axis=1) | ~above.any(axis=1))
    assert empty > 0
    expected = field.size + empty * field.shape[1]
    assert void.sum() + structure.sum() == pytest.approx(expected, rel=1e-12)


def test_bad_arguments():
    field = np.zeros((4, 4))
    with pytest.raises(BullseyeError):
        path_lengths(field, 0.0, 2, "void")
    with pytest.raises(BullseyeError):
        path_lengths(field, 0.0, 0, "filament")
    with pytest.raises(BullseyeError):
        path_lengths(field, 0.0, 0, "void", stride=0)
    with pytest.raises(BullseyeError):
        path_lengths(np.zeros(5), 0.0, 0, "void")
    with pytest.raises(BullseyeError):
        path_lengths(np.zeros((0, 5)), 0.0, 0, "void")
    with pytest.raises(BullseyeError):
        path_lengths(np.full((3, 3), np.nan), 0.0, 0, "void")
    with pytest.raises(BullseyeError):
        mean_path_length(field, 1.0, 0, "void")


# --- lines of any family ---------------------------------------------------------


@pytest.mark.parametrize("seed", range(12))
def test_offset_rows_and_columns_match_the_twin(seed):
    rng = np.random.default_rng(200 + seed)
    field = rng.standard_normal((rng.integers(3, 12), rng.integers(3, 12)))
    stride = int(rng.integers(1, 5))
    offset = int(rng.integers(0, min(stride, *field.shape)))
    phi = [0.1, 0.3, 0.5]
    for threshold in [filling_factor_threshold(field, p) for p in phi]:
        for axis in (0, 1):
            lines = ArrayLines(axis, stride, offset)
            for kind in ("void", "structure"):
                fast = path_lengths(field, threshold, lines, kind)
                slow = twin_path_lengths(field, threshold, axis, kind, stride, offset)
                assert np.array_equal(np.sort(fast), np.sort(slow))
                # offset stride // 2 is the default lines, bit for bit
                if offset == stride // 2:
                    assert np.array_equal(fast, path_lengths(field, threshold, axis, kind, stride))


@pytest.mark.parametrize("seed", range(8))
def test_diagonal_lines_match_the_twin_on_the_walked_diagonals(seed):
    rng = np.random.default_rng(300 + seed)
    field = smooth_gaussian_field((int(rng.integers(6, 16)), int(rng.integers(6, 16))),
                                  (1.5, 1.5), rng)  # fmt: skip
    phi = rng.uniform(0.05, 0.6, 5)
    for step in (1, -1):
        family = Diagonals(step, stride=3)
        walked = walk_diagonals(field, step, 3)
        assert np.array_equal(family.sample(field).values, walked)
        for p in phi:
            threshold = filling_factor_threshold(field, p)
            for kind in ("void", "structure"):
                fast = path_lengths(field, threshold, family, kind)
                slow = twin_line_path_lengths(walked, threshold, kind)
                assert np.array_equal(np.sort(fast), np.sort(slow))
        for kind in ("void", "structure"):
            means, counts = path_length_curve(field, phi, family, kind)
            for p, mean, count in zip(phi, means, counts, strict=True):
                slow = twin_line_path_lengths(walked, filling_factor_threshold(field, p), kind)
                assert count == slow.size
                # the curve sums per segment, not per path: rounding only
                assert mean == pytest.approx(slow.mean(), rel=1e-12)
                assert mean_path_length(field, p, family, kind) == pytest.approx(mean, rel=1e-12)


def test_the_default_lines_are_every_fourth_row_or_column_from_the_third():
    # Rows and columns 2, 6, 10, ...: half a stride off the planes at 0, 4, 8, ...
    field = smooth_gaussian_field((24, 20), (2.0, 2.0), np.random.default_rng(5))
    threshold = filling_factor_threshold(field, 0.2)
    for axis in (0, 1):
        for kind in ("void", "structure"):
            default = path_lengths(field, threshold, axis, kind)
            assert np.array_equal(default, path_lengths(field, threshold, ArrayLines(axis), kind))
            assert np.array_equal(default, twin_path_lengths(field, threshold, axis, kind, 4, 2))
            on_planes = twin_path_lengths(field, threshold, axis, kind, 4, 0)
            assert not np.array_equal(np.sort(default), np.sort(on_planes))


class _OpenRows(LineFamily):
    """Rows of the image taken as open lines (a survey's rays end at both ends)."""

    def sample(self, image, mask=None):
        return SampledLines(np.ascontiguousarray(image, dtype=np.float64), False)


class _MaskedRows(LineFamily):
    """Rows of the image, the first cell of each outside the survey."""

    def sample(self, image, mask=None):
        valid = np.ones(np.shape(image), dtype=bool)
        valid[:, 0] = False
        return SampledLines(np.ascontiguousarray(image, dtype=np.float64), True, valid)


def test_lines_the_path_rules_do_not_cover_yet_are_refused():
    field = np.random.default_rng(1).standard_normal((6, 6))
    with pytest.raises(BullseyeError, match="open lines"):
        path_lengths(field, 0.0, _OpenRows(), "void")
    with pytest.raises(BullseyeError, match="masked lines"):
        path_length_curve(field, [0.2], _MaskedRows(), "void")
    with pytest.raises(BullseyeError, match="not both"):
        path_lengths(field, 0.0, ArrayLines(0), "void", stride=2)
    with pytest.raises(BullseyeError, match="offset"):
        path_lengths(field, 0.0, ArrayLines(0, stride=4, offset=4), "void")
    with pytest.raises(BullseyeError, match="no line"):
        path_lengths(field[:, :2], 0.0, ArrayLines(0, stride=4, offset=3), "void")


@pytest.mark.parametrize(("rho", "u"), [(0.9, 0.0), (0.8, 1.0), (0.95, -0.7)])
def test_exact_lattice_crossing_statistics(rho, u):
    """A stationary unit Gaussian AR(1) sequence with lag-one correlation rho:
    up-crossings per cell P(X0 < u < X1) = Phi(u) - Phi2(u, u; rho); length below u
    per cell of the interpolated line = int_0^1 Phi(u / s_t) dt with
    s_t^2 = (1-t)^2 + t^2 + 2t(1-t) rho; the mean void path is their ratio."""
    rng = np.random.default_rng(11)
    n_lines, length = 256, 8192
    noise = rng.standard_normal((n_lines, length))
    x = np.empty_like(noise)
    x[:, 0] = noise[:, 0]
    scale = np.sqrt(1 - rho**2)
    for i in range(1, length):
        x[:, i] = rho * x[:, i - 1] + scale * noise[:, i]
    rate = stats.norm.cdf(u) - stats.multivariate_normal(mean=[0, 0], cov=[[1, rho], [rho, 1]]).cdf(
        [u, u]
    )
    below, _ = integrate.quad(
        lambda t: stats.norm.cdf(u / np.sqrt((1 - t) ** 2 + t**2 + 2 * t * (1 - t) * rho)), 0, 1
    )
    per_line_count = np.empty(n_lines)
    per_line_below = np.empty(n_lines)
    for row in range(n_lines):
        voids = path_lengths(x[row : row + 1], u, 1, "void", stride=1)
        per_line_count[row] = voids.size / length
        per_line_below[row] = voids.sum() / length
    # Lines are independent: their scatter gives the standard error; 5 sigma.
    # (The one wrap-around segment per line adds a bias of order 1/length, far less.)
    for measured, expected in ((per_line_count, rate), (per_line_below, below)):
        error = measured.std(ddof=1) / np.sqrt(n_lines)
        assert abs(measured.mean() - expected) < 5 * error + 2 / length
    # The ratio estimator's standard error from its residuals (delta method).
    mean_void = per_line_below.sum() / per_line_count.sum()
    residual = per_line_below - mean_void * per_line_count
    error = residual.std(ddof=1) / np.sqrt(n_lines) / per_line_count.mean()
    assert abs(mean_void - below / rate) < 5 * error
    # The interpolated length below differs from the cell fraction Phi(u) by a little.
    assert abs(below / stats.norm.cdf(u) - 1) < 0.02


def test_isotropic_and_anisotropic_fields():
    rng = np.random.default_rng(3)
    ratios = {"iso": [], "aniso": []}
    for _ in range(6):
        for name, sigma in (("iso", (2.0, 2.0)), ("aniso", (4.0, 2.0))):
            field = smooth_gaussian_field((128, 128), sigma, rng)
            for kind in ("void", "structure"):
                along0 = mean_path_length(field, 0.3, 0, kind)
                along1 = mean_path_length(field, 0.3, 1, kind)
                ratios[name].append(along0 / along1)
    iso = np.array(ratios["iso"])
    aniso = np.array(ratios["aniso"])
    # Isotropic: ratio 1 within 4 standard errors of the 12 ratios.
    assert abs(iso.mean() - 1) < 4 * iso.std(ddof=1) / np.sqrt(iso.size)
    # Stretching a field by 2 along axis 0 doubles its paths along that axis; the
    # cell-scale interpolation error and the finite box keep it from exactly 2.
    assert 1.7 < aniso.mean() < 2.2
    assert (aniso > 1.3).all()
