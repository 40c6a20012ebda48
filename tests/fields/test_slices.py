"""Slices of the density mesh: geometry, correlation length, smoothing, files."""

import numpy as np
import pytest

from bullseye import BullseyeError

# --- geometry ----------------------------------------------------------------
from bullseye._fft import rfftn  # noqa: E402
from bullseye.fields.slices import (  # noqa: E402
    SliceSet,
    correlation_functions,
    correlation_length,
    extract_slices,
    read_slices,
    slice_ensemble,
    slice_ensembles,
    slice_geometry,
    slices_from_mesh,
    smooth,
    write_slices,
)
from bullseye.sim.snapshot import Snapshot  # noqa: E402


def _labelled_mesh(n):
    i, j, k = np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij")
    return (i * 10000 + j * 100 + k).astype(np.float64)


@pytest.mark.parametrize(
    "space, axis, plane_axis, los_array_axis",
    [
        ("redshift", "x", "z", 0),
        ("redshift", "y", "z", 1),
        ("redshift", "z", "x", 1),
        ("real", "x", "z", 0),
        ("real", "y", "x", 0),
        ("real", "z", "y", 1),
    ],
)
def test_slice_planes_and_line_of_sight_array_axis(space, axis, plane_axis, los_array_axis):
    mesh = _labelled_mesh(8)
    slices, plane_index = extract_slices(mesh, axis, stride=4, space=space)
    assert slice_geometry(axis, space) == (plane_axis, los_array_axis)
    assert list(plane_index) == [0, 4]
    for s, p in zip(slices, plane_index, strict=True):
        expected = {"x": mesh[p, :, :], "y": mesh[:, p, :], "z": mesh[:, :, p]}[plane_axis]
        assert np.array_equal(s, expected)
    # the line-of-sight array axis is the one along which the named axis' index varies
    names = "xyz"
    array_axes = [a for a in names if a != plane_axis]
    assert array_axes[los_array_axis] == axis


def test_thick_slice_is_the_mean_of_adjacent_planes_with_wrap():
    mesh = np.random.default_rng(5).normal(size=(8, 8, 8))
    slices, plane_index = extract_slices(mesh, "z", stride=4, thickness=3)
    assert list(plane_index) == [0, 4]
    np.testing.assert_allclose(slices[1], (mesh[4] + mesh[5] + mesh[6]) / 3, rtol=1e-14)
    thick, _ = extract_slices(mesh, "x", stride=7, thickness=2)  # planes 0 and 7 (+ 0: wraps)
    np.testing.assert_allclose(thick[1], (mesh[:, :, 7] + mesh[:, :, 0]) / 2, rtol=1e-14)


@pytest.mark.parametrize("stride, thickness", [(0, 1), (4, 0), (9, 1)])
def test_bad_stride_or_thickness_is_a_user_error(stride, thickness):
    with pytest.raises(BullseyeError):
        extract_slices(np.zeros((8, 8, 8)), "z", stride, thickness)


# --- correlation length -------------------------------------------------------


def _field_with_gaussian_xi(n, s, amplitude, seed=0):
    """A zero-mean periodic field whose |delta_k|^2 is exactly the 2-D transform of
    xi(r) = amplitude * exp(-r^2 / 2 s^2) (cells), with random phases: its FFT
    correlation function is that xi at every lattice separation, up to periodic
    images and the removed k = 0 mode (both below 1e-3 for s <= 4, n = 128)."""
    k1 = 2 * np.pi * np.fft.fftfreq(n)
    k2 = 2 * np.pi * np.fft.rfftfreq(n)
    power = amplitude * 2 * np.pi * s**2 * np.exp(-0.5 * (k1[:, None] ** 2 + k2**2) * s**2)
    noise = np.fft.rfft2(np.random.default_rng(seed).normal(size=(n, n)))
    modes = noise / np.abs(noise) * n * np.sqrt(power)
    modes[0, 0] = 0
    return np.fft.irfft2(modes, s=(n, n))


def test_fft_correlation_function_matches_brute_force_pair_sum():
    field = np.random.default_rng(6).normal(size=(12, 12))
    radius, xi = correlation_functions(field)
    delta = field - field.mean()
    sums, counts, rsum = {}, {}, {}
    for dx in range(12):
        for dy in range(12):
            r = np.hypot(min(dx, 12 - dx), min(dy, 12 - dy))
            b = int(np.rint(r))
            prod = np.mean(delta * np.roll(np.roll(delta, -dx, 0), -dy, 1))
            sums[b] = sums.get(b, 0) + prod
            counts[b] = counts.get(b, 0) + 1
            rsum[b] = rsum.get(b, 0) + r
    bins = sorted(sums)
    np.testing.assert_allclose(xi, [sums[b] / counts[b] for b in bins], atol=1e-13)
    np.testing.assert_allclose(radius, [rsum[b] / counts[b] for b in bins], rtol=1e-13)


@pytest.mark.parametrize("s, amplitude", [(2.0, 2.0), (3.0, 2.0), (3.0, 5.0), (4.0, 3.0)])
def test_correlation_length_of_analytic_xi(s, amplitude):
    cell = 1.5  # Mpc/h
    field = _field_with_gaussian_xi(128, s, amplitude)
    analytic = s * np.sqrt(2 * np.log(amplitude)) * cell
    # Averaging a curved xi over a one-cell bin and interpolating linearly between
    # bins shifts r0 by at most ~1.5% for these shapes (r0 of 2 to 7 cells).
    assert correlation_length(field, cell) == pytest.approx(analytic, rel=0.02)


def test_correlation_length_is_batched_and_scales_with_the_cell():
    fields = np.stack([_field_with_gaussian_xi(64, 2.5, 3.0, seed) for seed in range(3)])
    r0 = correlation_length(fields, 2.0)
    assert r0.shape == (3,)
    # same |delta_k|^2 for each: identical xi, identical r0
    np.testing.assert_allclose(r0, r0[0], rtol=1e-12)
    assert correlation_length(fields[0], 1.0) == pytest.approx(r0[0] / 2, rel=1e-12)


def test_smooth_slice_has_no_correlation_length():
    field = _field_with_gaussian_xi(64, 3.0, 0.5)  # variance 0.5 < 1: xi never reaches 1
    with pytest.raises(BullseyeError, match="below 1"):
        correlation_length(field, 1.0)


# --- smoothing ----------------------------------------------------------------


@pytest.mark.parametrize("lam", [1.5, 2.0, 3.0])
def test_smoothing_kernel_integrates_to_one_and_is_the_analytic_gaussian(lam):
    n = 64
    impulse = np.zeros((n, n))
    impulse[0, 0] = 1.0
    kernel = smooth(impulse, lam)
    assert kernel.sum() == pytest.approx(1.0, abs=1e-13)
    x = np.arange(n)
    analytic = np.zeros((n, n))
    for mx in (-1, 0, 1):  # periodic images
        for my in (-1, 0, 1):
            r2 = (x[:, None] + mx * n) ** 2 + (x[None, :] + my * n) ** 2
            analytic += np.exp(-r2 / (2 * lam**2)) / (2 * np.pi * lam**2)
    # The only difference is the Gaussian's transform beyond the Nyquist frequency,
    # which is below exp(-pi^2 lambda^2 / 2) of the peak.
    bound = np.exp(-(np.pi**2) * lam**2 / 2) + 1e-14
    assert np.abs(kernel - analytic).max() <= bound * analytic.max()


def test_smoothing_multiplies_each_mode_by_the_continuum_gaussian():
    field = np.random.default_rng(7).normal(size=(32, 48))
    lam = 1.7
    ratio = rfftn(smooth(field, lam)) / rfftn(field)
    k1 = 2 * np.pi * np.fft.fftfreq(32)
    k2 = 2 * np.pi * np.fft.rfftfreq(48)
    expected = np.exp(-0.5 * lam**2 * (k1[:, None] ** 2 + k2[None, :] ** 2))
    np.testing.assert_allclose(ratio.real, expected, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(ratio.imag, 0, atol=1e-9)


def test_batched_smoothing_uses_each_slices_own_length():
    fields = np.random.default_rng(8).normal(size=(3, 16, 16))
    lams = np.array([0.0, 1.0, 2.5])
    out = smooth(fields, lams)
    np.testing.assert_allclose(out[0], fields[0], atol=1e-13)
    for f, lam, o in zip(fields, lams, out, strict=True):
        np.testing.assert_allclose(o, smooth(f, lam), atol=1e-14)
    with pytest.raises(BullseyeError):
        smooth(fields, -1.0)


# --- the ensemble and its file ----------------------------------------------------


def _clustered_snapshot(n=16, box=32.0, seed=9):
    """Particles on an n^3 lattice displaced by a smooth random field (Mpc/h)."""
    rng = np.random.default_rng(seed)
    q = (np.indices((n, n, n)).reshape(3, -1).T + 0.5) * (box / n)
    k = 2 * np.pi * np.fft.fftfreq(n, box / n)
    kk = np.stack(np.meshgrid(k, k, k, indexing="ij"))
    k2 = (kk**2).sum(0)
    k2[0, 0, 0] = 1
    phi = np.fft.fftn(rng.normal(size=(n, n, n))) * np.exp(-k2 * 1.0) / k2
    displacement = np.stack([np.fft.ifftn(1j * kk[i] * phi).real.ravel() for i in range(3)], 1)
    displacement *= 3.0 / displacement.std()
    position = np.mod(q + displacement, box).astype(np.float32)
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=1.0,
        omega_lambda=0.0,
        h=2 / 3,
        position=position,
        velocity=np.zeros_like(position),
        id=np.arange(n**3, dtype=np.uint64),
        attrs={"n_side": n},
    )


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_ensemble_is_the_mesh_planes_each_smoothed_at_its_own_r0(axis):
    from bullseye.fields.mesh import snapshot_mesh

    snap = _clustered_snapshot()
    # a 1 Mpc/h mesh (finer than the 2 Mpc/h particle grid) gives every slice xi(0) > 1
    got = slice_ensemble(snap, "real", axis, stride=4, cell_size=1.0)
    mesh, cell = snapshot_mesh(snap, "real", axis, cell_size=1.0)
    raw, planes = extract_slices(mesh, axis, 4, space="real")
    r0 = np.array([correlation_length(s, cell) for s in raw])
    assert cell == 1.0 and got.n_slices == 8
    np.testing.assert_allclose(got.correlation_length, r0, rtol=1e-12)
    np.testing.assert_allclose(got.smoothing_length, r0 / 2, rtol=1e-12)
    expected = np.stack([smooth(s, r / 2 / cell) for s, r in zip(raw, r0, strict=True)])
    np.testing.assert_allclose(got.slices, expected, atol=1e-6)  # float32 storage
    assert got.slices.dtype == np.float32
    assert (got.plane_axis, got.line_of_sight_array_axis) == slice_geometry(axis, "real")
    assert list(got.plane_index) == list(planes) and not got.biased


def test_ensembles_of_a_box_are_the_single_ensembles_bit_for_bit():
    import dataclasses

    from bullseye.fields.mesh import snapshot_mesh

    snap = _clustered_snapshot()
    velocity = np.random.default_rng(3).normal(scale=300.0, size=snap.position.shape)
    snap = dataclasses.replace(snap, velocity=velocity.astype(np.float32))
    tags = np.random.default_rng(4).random(snap.n_particles) < 0.5
    options = dict(stride=4, cell_size=1.0, smoothing_fraction=0.4, source="box.h5")
    for tagged in (None, tags):
        sets = slice_ensembles(snap, tags=tagged, **options)
        assert list(sets) == [(sp, ax) for sp in ("real", "redshift") for ax in "xyz"]
        for (space, axis), got in sets.items():
            alone = slice_ensemble(snap, space, axis, tags=tagged, **options)
            for field in dataclasses.fields(SliceSet):
                a, b = getattr(got, field.name), getattr(alone, field.name)
                assert np.array_equal(a, b), (space, axis, field.name)
        # redshift space moved the particles: the spaces differ
        assert not np.array_equal(sets["real", "z"].slices, sets["redshift", "z"].slices)
        # each real-space set cuts its own planes: nothing shared between sets
        assert [sets["real", a].plane_axis for a in "xyz"] == ["z", "x", "y"]
        assert not np.shares_memory(sets["real", "x"].slices, sets["real", "y"].slices)
    # a mesh handed in gives the same set as one built inside
    mesh, _ = snapshot_mesh(snap, "redshift", "y", cell_size=1.0)
    given = slice_ensemble(snap, "redshift", "y", mesh=mesh, **options)
    built = slice_ensemble(snap, "redshift", "y", **options)
    assert np.array_equal(given.slices, built.slices) and given.cell_size == 1.0
    with pytest.raises(BullseyeError, match="cube"):
        slice_ensemble(snap, "real", "z", mesh=np.zeros((4, 4, 5)))
    with pytest.raises(BullseyeError):
        slice_ensembles(snap, spaces=("fourier",))
    with pytest.raises(BullseyeError):
        slice_ensembles(snap, axes=("w",))


def test_slice_file_round_trip(tmp_path):
    mesh = np.random.default_rng(10).normal(scale=2.0, size=(16, 16, 16))
    s = slices_from_mesh(mesh, 2.0, "redshift", "y", stride=8, biased=True, source="snap.h5")
    write_slices(tmp_path / "s.h5", s)
    back = read_slices(tmp_path / "s.h5")
    assert isinstance(back, SliceSet)
    for name in ("slices", "correlation_length", "smoothing_length", "plane_index"):
        assert np.array_equal(getattr(back, name), getattr(s, name))
    for name in ("space", "line_of_sight_axis", "plane_axis", "line_of_sight_array_axis"):
        assert getattr(back, name) == getattr(s, name)
    assert (back.stride, back.thickness, back.biased, back.source) == (8, 1, True, "snap.h5")
    assert back.cell_size == 2.0 and back.smoothing_fraction == 0.5


def test_slice_sets_carry_their_geometry_to_the_file_and_back(tmp_path):
    import h5py

    from bullseye.fields.geometry import PlaneParallel, plane_parallel_lines

    mesh = np.random.default_rng(12).normal(scale=2.0, size=(16, 16, 16))
    named = slices_from_mesh(mesh, 2.0, "real", "z", stride=8)
    given = slices_from_mesh(mesh, 2.0, "real", PlaneParallel("z"), stride=8)
    assert named.geometry == given.geometry == PlaneParallel("z")
    assert np.array_equal(named.slices, given.slices)
    assert named.line_families(3, offset=1) == plane_parallel_lines(1, 3, 1)
    write_slices(tmp_path / "s.h5", named)
    with h5py.File(tmp_path / "s.h5", "r") as f:
        assert f.attrs["geometry"] == "plane-parallel" and f.attrs["geometry_axis"] == "z"
    assert read_slices(tmp_path / "s.h5").geometry == PlaneParallel("z")
    # A file written before geometries were recorded is plane-parallel along its line of sight.
    with h5py.File(tmp_path / "s.h5", "a") as f:
        del f.attrs["geometry"], f.attrs["geometry_axis"]
    old = read_slices(tmp_path / "s.h5")
    assert old.geometry == PlaneParallel("z") and np.array_equal(old.slices, named.slices)
    with h5py.File(tmp_path / "s.h5", "a") as f:
        f.attrs["geometry"] = "plane-parallel"
        f.attrs["geometry_axis"] = "y"
    with pytest.raises(BullseyeError, match="does not fit the plane-parallel geometry along 'y'"):
        read_slices(tmp_path / "s.h5")
    with h5py.File(tmp_path / "s.h5", "a") as f:
        f.attrs["geometry"] = "observer"
    with pytest.raises(BullseyeError, match="s.h5: unknown geometry 'observer'"):
        read_slices(tmp_path / "s.h5")


def test_ensembles_take_geometries_for_axes():
    from bullseye.fields.geometry import PlaneParallel

    snap = _clustered_snapshot()
    options = dict(stride=4, cell_size=1.0)
    by_name = slice_ensembles(snap, axes=("x", "z"), **options)
    by_geometry = slice_ensembles(snap, axes=(PlaneParallel("x"), PlaneParallel("z")), **options)
    assert list(by_geometry) == [(s, PlaneParallel(a)) for s in ("real", "redshift") for a in "xz"]
    for (space, axis), got in by_geometry.items():
        assert got.geometry == axis
        assert np.array_equal(got.slices, by_name[space, axis.axis].slices)


def test_reading_a_broken_slice_file_is_one_line_error(tmp_path):
    import h5py

    mesh = np.random.default_rng(11).normal(scale=2.0, size=(16, 16, 16))
    write_slices(tmp_path / "s.h5", slices_from_mesh(mesh, 2.0, "real", "z"))
    with pytest.raises(BullseyeError, match="no such file"):
        read_slices(tmp_path / "missing.h5")
    (tmp_path / "junk.h5").write_text("not hdf5")
    with pytest.raises(BullseyeError, match="not an HDF5"):
        read_slices(tmp_path / "junk.h5")
    with h5py.File(tmp_path / "s.h5", "a") as f:
        f.attrs["plane_axis"] = "z"
    with pytest.raises(BullseyeError, match="do not fit"):
        read_slices(tmp_path / "s.h5")
    with h5py.File(tmp_path / "s.h5", "a") as f:
        f.attrs["plane_axis"] = "y"  # real space, line of sight z: planes of constant y
        f["slices"][0, 0, 0] = np.nan
    with pytest.raises(BullseyeError, match="NaN"):
        read_slices(tmp_path / "s.h5")
    with h5py.File(tmp_path / "s.h5", "a") as f:
        del f["correlation_length"]
    with pytest.raises(BullseyeError, match="missing correlation_length"):
        read_slices(tmp_path / "s.h5")


def test_real_space_files_on_the_old_planes_are_named_as_such(tmp_path):
    import h5py

    mesh = np.random.default_rng(15).normal(scale=2.0, size=(16, 16, 16))
    # Real space along x keeps its planes (constant z, x along array axis 0): such a file
    # of an earlier version reads as before.
    write_slices(tmp_path / "x.h5", slices_from_mesh(mesh, 2.0, "real", "x"))
    assert read_slices(tmp_path / "x.h5").plane_axis == "z"
    # Along y the planes were those of constant z, y along array axis 1 (now constant x).
    write_slices(tmp_path / "y.h5", slices_from_mesh(mesh, 2.0, "real", "y"))
    with h5py.File(tmp_path / "y.h5", "a") as f:
        f.attrs["plane_axis"] = "z"
        f.attrs["line_of_sight_array_axis"] = 1
    with pytest.raises(BullseyeError, match=r"y.h5: real-space slices on the planes of "):
        read_slices(tmp_path / "y.h5")


def test_slice_with_variance_below_one_gets_the_median_r0_of_its_set():
    from bullseye.fields.slices import correlation_length

    rng = np.random.default_rng(3)
    # Unit-variance white noise has xi(0) = 1 and xi(r > 0) = 0: r0 lies inside the
    # first bin. Scaled by 0.5 its variance is 0.25 and xi never reaches 1.
    batch = np.stack([3 * rng.normal(size=(32, 32)) for _ in range(4)])
    batch[2] *= 0.5 / 3
    with pytest.raises(BullseyeError, match="slice 2"):
        correlation_length(batch, 1.0)
    r0, fallback = correlation_length(batch, 1.0, fallback="median", return_fallback=True)
    assert fallback.tolist() == [False, False, True, False]
    assert r0[2] == np.median(r0[[0, 1, 3]])


# --- r0 below one cell (issue 11) ---------------------------------------------------


def _white_noise_mesh(sigma, n=32, seed=12):
    """White noise of variance sigma^2: xi(0) = sigma^2 and xi(r >= 1 cell) = 0, so r0
    lies in the first bin, (1 - 1/sigma^2) of the way to its mean radius, 1.207 cells
    (r = 1 and sqrt(2), four each): 0.91 cells for sigma = 2, 1.13 for sigma = 4."""
    return sigma * np.random.default_rng(seed).normal(size=(n, n, n))


def _slice_warnings(caplog):
    return [r.getMessage() for r in caplog.records if r.name == "bullseye.fields.slices"]


def test_r0_below_one_cell_is_flagged_and_warned_once_per_set(caplog):
    import logging

    caplog.set_level(logging.WARNING, logger="bullseye.fields.slices")
    below = slices_from_mesh(_white_noise_mesh(2.0), 2.0, "redshift", "z", stride=4)
    r0_cells = below.correlation_length / below.cell_size
    # the white-noise r0, to the few per cent the sampled xi(0) and xi(1) allow
    np.testing.assert_allclose(r0_cells, 0.75 * 1.2071, rtol=0.05)
    assert below.correlation_length_below_cell.tolist() == [True] * 8
    assert _slice_warnings(caplog) == [
        f"slices (redshift space, line of sight z): r0 below one cell in 8 of 8 slices "
        f"(min {r0_cells.min():.2g} cells): their smoothing length is under 0.5 cell, "
        f"nearly the raw CIC mesh"
    ]
    caplog.clear()
    above = slices_from_mesh(_white_noise_mesh(4.0), 2.0, "redshift", "z", stride=4)
    np.testing.assert_allclose(above.correlation_length / 2.0, 15 / 16 * 1.2071, rtol=0.05)
    assert not above.correlation_length_below_cell.any()
    assert _slice_warnings(caplog) == []


def test_slice_file_records_r0_below_one_cell_and_old_files_read_as_before(tmp_path):
    import h5py

    # real space, line of sight z: slices are the planes of constant y, 0, 4, 8, 12, ...
    mesh = _white_noise_mesh(4.0)
    mesh[:, 4] = _white_noise_mesh(2.0, seed=13)[:, 4]
    mesh[:, 12] = _white_noise_mesh(2.0, seed=14)[:, 12]
    s = slices_from_mesh(mesh, 2.0, "real", "z", stride=4)
    flags = np.isin(s.plane_index, [4, 12])
    np.testing.assert_array_equal(s.correlation_length_below_cell, flags)
    np.testing.assert_array_equal(s.correlation_length < s.cell_size, flags)
    write_slices(tmp_path / "s.h5", s)
    with h5py.File(tmp_path / "s.h5") as f:
        assert f.attrs["n_slices_r0_below_cell"] == 2
        assert "one cell" in f["correlation_length_below_cell"].attrs["meaning"]
    np.testing.assert_array_equal(
        read_slices(tmp_path / "s.h5").correlation_length_below_cell, flags
    )
    with h5py.File(tmp_path / "s.h5", "a") as f:  # a file from before the flag
        del f["correlation_length_below_cell"]
        del f.attrs["n_slices_r0_below_cell"]
    old = read_slices(tmp_path / "s.h5")
    assert old.correlation_length_below_cell is None
    np.testing.assert_array_equal(old.correlation_length, s.correlation_length)


def test_a_damaged_slice_file_is_one_line_naming_the_dataset(tmp_path):
    # Issue 23: slice files carry fletcher32 checksums; zeroed slices are found, not measured.
    from _damage import zero_dataset_bytes

    mesh = np.random.default_rng(11).normal(scale=2.0, size=(64, 64, 64))
    path = tmp_path / "s.h5"
    write_slices(path, slices_from_mesh(mesh, 2.0, "real", "z", stride=2))
    zero_dataset_bytes(path, "slices", 1000)
    with pytest.raises(BullseyeError, match=r"s.h5: dataset slices is corrupt \(.*\): the file"):
        read_slices(path)
