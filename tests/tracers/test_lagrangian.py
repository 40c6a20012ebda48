"""The tagging fields and the tags of the ``lagrangian`` kind (Thomas et al. 2003, sec. 2):
against a Gaussian field's tail, the ids, the windowed Fourier series summed by hand,
scipy's Gaussian filter, and the PM's own paint at a_start; the kind's subsample below."""

import numpy as np
import pytest

from _snapshots import lattice_snapshot as _snapshot
from bullseye import BullseyeError
from bullseye.tracers import make_tracers
from bullseye.tracers.lagrangian import tag_particles, tagging_field


def test_tagged_fraction_for_nu_1_on_a_gaussian_field():
    field = np.random.default_rng(13).normal(size=(64, 64, 64))
    tags = tag_particles(_snapshot(field, 100.0), nu=1.0, kernel="grid")
    # P(x > 1 sigma) = 0.158655 for a Gaussian; binomial error with 64^3 cells is 7e-4
    assert tags.mean() == pytest.approx(0.158655, abs=4 * 7.2e-4)


def test_tags_follow_particle_ids_not_storage_order():
    field = np.random.default_rng(14).normal(size=(8, 8, 8))
    order = np.random.default_rng(15).permutation(512)
    snap = _snapshot(field, 16.0, order=order)
    tags = tag_particles(snap, nu=0.5, kernel="grid")
    expected = field.ravel()[snap.id.astype(np.int64)] > field.mean() + 0.5 * field.std()
    np.testing.assert_array_equal(tags, expected)


def test_ids_counted_from_one_use_the_recorded_offset():
    field = np.random.default_rng(16).normal(size=(8, 8, 8))
    plain = _snapshot(field, 16.0)
    shifted = _snapshot(field, 16.0)
    shifted.id = shifted.id + np.uint64(1)  # Gadget-style ids 1..n^3
    with pytest.raises(BullseyeError, match="outside the 8\\^3 Lagrangian grid"):
        tag_particles(shifted)
    shifted.attrs["lagrangian_id_offset"] = 1
    np.testing.assert_array_equal(tag_particles(shifted), tag_particles(plain))


def test_smoothed_tagging_field_is_the_gaussian_convolution():
    field = np.random.default_rng(16).normal(size=(64, 64, 64))
    snap = _snapshot(field, 128.0)
    smooth = tagging_field(snap, kernel="gaussian", smoothing_radius=2.0)
    # a Gaussian filter keeps the mean; white noise of unit variance per cell keeps
    # the variance (1/N) sum_k exp(-k^2 R^2) over the grid's modes k != 0 (the
    # continuum value cell^3 / (8 pi^1.5 R^3) = 0.0224 is 4% off at R = 1 cell)
    assert smooth.mean() == pytest.approx(snap.delta_linear.astype(float).mean(), abs=1e-12)
    k = 2 * np.pi * np.fft.fftfreq(64, 2.0)
    k2 = k[:, None, None] ** 2 + k[None, :, None] ** 2 + k[None, None, :] ** 2
    expected = (np.exp(-k2 * 4.0).sum() - 1) / 64**3
    # a variance measured from ~64^3 * 0.0224 = 5900 independent volumes scatters
    # by sqrt(2 / 5900) = 1.8%: allow 3 of those
    assert smooth.var() == pytest.approx(expected, rel=0.055)
    tags = tag_particles(snap, nu=1.0, kernel="gaussian", smoothing_radius=2.0)
    np.testing.assert_array_equal(tags, (smooth > smooth.mean() + smooth.std()).ravel())


def test_no_initial_conditions_is_a_user_error():
    snap = _snapshot(np.zeros((4, 4, 4)), 8.0)
    snap.delta_linear = None
    with pytest.raises(BullseyeError, match="tags from a file"):
        tag_particles(snap)


def _with_attrs(delta_linear, box, attrs):
    snap = _snapshot(delta_linear, box)
    snap.attrs.update(attrs)
    return snap


def test_cic_tagging_field_is_the_windowed_fourier_series_summed_by_hand():
    from bullseye.tracers.lagrangian import _cic_window

    n, box = 12, 16.0
    field = (np.random.default_rng(31).normal(size=(n, n, n)) + 0.3).astype(np.float32)
    snap = _snapshot(field, box)
    got = tagging_field(snap, kernel="cic")
    # Brute force: the DFT over every mode m (integers -n/2..n/2-1 per axis) and back,
    # each weighted by prod_i sinc^2(k_i dx / 2) = prod_i (sin(x_i) / x_i)^2, x_i = pi m_i / n.
    cells = np.indices((n, n, n)).reshape(3, -1).T
    m = np.rint(np.fft.fftfreq(n, 1.0 / n)).astype(int)
    modes = np.stack(np.meshgrid(m, m, m, indexing="ij"), axis=-1).reshape(-1, 3)
    phase = np.exp(-2j * np.pi * (modes @ cells.T) / n)
    f_k = phase @ field.astype(np.float64).ravel()
    x = np.pi * modes / n
    sinc = np.ones_like(x)
    sinc[x != 0] = np.sin(x[x != 0]) / x[x != 0]
    weight = np.prod(sinc**2, axis=1)
    rows = [0, 1, 137, 900, n**3 - 1]  # a few grid points, each summed over all 1728 modes
    brute = (phase[:, rows].conj().T @ (weight * f_k)).real / n**3
    # float64 sums of 1728 terms of order 1: rounding ~1e-13
    np.testing.assert_allclose(got.ravel()[rows], brute, rtol=0, atol=1e-12)
    # the window is exactly 1 at k = 0, so the mean is kept (to float64 rounding)
    assert _cic_window(n, box)[0, 0, 0] == 1.0 and weight[0] == 1.0
    assert got.mean() == pytest.approx(field.astype(np.float64).mean(), abs=1e-14)
    # sigma is the rms of the smoothed field: Parseval over the weighted modes k != 0
    rms = np.sqrt(np.sum(np.abs(weight[1:] * f_k[1:]) ** 2)) / n**3
    assert got.std() == pytest.approx(rms, rel=1e-12)
    # a point sample with power up to Nyquist loses variance to the window
    assert got.std() < 0.6 * field.std()
    tags = tag_particles(snap, nu=1.0, kernel="cic")
    np.testing.assert_array_equal(tags, (got > got.mean() + got.std()).ravel())


@pytest.mark.parametrize("smooth, radius", [(2.0, 1.0), (3.0, 1.0), (2.0, 1.5)])
def test_gaussian_tagging_field_is_scipy_gaussian_filter_of_a_smooth_field(smooth, radius):
    import scipy.ndimage

    n, box = 32, 128.0 / 3.0
    dx = box / n
    noise = np.random.default_rng(32).normal(size=(n, n, n))
    field = scipy.ndimage.gaussian_filter(noise, smooth, mode="wrap", truncate=12.0)
    snap = _snapshot(field, box)
    stored = snap.delta_linear.astype(np.float64)
    got = tagging_field(snap, kernel="gaussian", smoothing_radius=radius * dx)
    # sigma in cells = R / dx; truncate at 12 sigma leaves a tail of 1e-32
    want = scipy.ndimage.gaussian_filter(stored, radius, mode="wrap", truncate=12.0)
    # The sampled kernel's transform is the continuous exp(-k^2 R^2 / 2) plus its images
    # at k -+ 2 pi / dx on each axis (Poisson summation). Against a field smoothed on s
    # cells, amplitude exp(-k^2 s^2 / 2), the image of mode k is largest at
    # exp(-(2 pi)^2 s^2 R^2 / (2 (s^2 + R^2))) (R, s in cells): 1.4e-7 for s = 2, R = 1,
    # 4.5e-13 for R = 1.5. Two images per axis, three axes: 6 times that, of max |field|.
    image = np.exp(-((2 * np.pi) ** 2) * smooth**2 * radius**2 / (2 * (smooth**2 + radius**2)))
    tolerance = (6 * image + 1e-13) * np.abs(stored).max()
    assert np.abs(got - want).max() < tolerance
    # the default radius is the paper's R = 1 Mpc at h = 2/3
    np.testing.assert_array_equal(
        tagging_field(snap, kernel="gaussian"),
        tagging_field(snap, kernel="gaussian", smoothing_radius=2.0 / 3.0),
    )


def _brute_cic_read(mesh, position, box):
    """mesh (values at the cell centres (i + 1/2) L/n) read at ``position`` by CIC."""
    n = mesh.shape[0]
    u = np.asarray(position, dtype=np.float64) * (n / box) - 0.5
    lower = np.floor(u).astype(np.int64)
    t = u - lower
    value = np.zeros(len(u))
    for corner in np.ndindex(2, 2, 2):
        step = np.array(corner)
        weight = np.prod(np.where(step == 1, t, 1 - t), axis=1)
        i, j, k = ((lower + step) % n).T
        value += weight * mesh[i, j, k]
    return value


@pytest.mark.parametrize("lpt_order, a_start", [(2, 0.3), (1, 0.3), (2, 0.05)])
def test_painted_tagging_field_is_the_a_start_particles_painted_and_read_back(
    monkeypatch, lpt_order, a_start
):
    import bullseye.sim.pm as pm
    from bullseye.sim._cic import paint
    from bullseye.sim.cosmology import PAPER_HIGH
    from bullseye.sim.ic import initial_conditions

    n, box, seed = 16, 64.0 / 3.0, 7
    painted = []  # every mesh the PM force paints
    density = pm._MeshForce.density
    monkeypatch.setattr(
        pm._MeshForce, "density", lambda self, d: painted.append(density(self, d)) or painted[-1]
    )
    config = pm.SimulationConfig(
        n_side=n, box_size=box, seed=seed, a_start=a_start, steps=1, lpt_order=lpt_order
    )
    snap = pm.simulate(PAPER_HIGH, config)
    pm_first = painted[0]
    got = tagging_field(snap, kernel="painted")
    # the mesh it paints is the PM's first one (2LPT rebuilt from the stored float32
    # delta_linear: equal to float32 rounding of the counts)
    np.testing.assert_allclose(painted[-1], pm_first, rtol=0, atol=1e-5)
    # Independently: the run's own a_start positions, painted by the plain CIC on the
    # PM's mesh (nodes half a cell off, mesh factor 1), read back by hand, over D1.
    position = initial_conditions(n, box, PAPER_HIGH, seed, a_start, lpt_order).position
    cell = box / n
    counts = paint(np.mod(position.astype(np.float64) + 0.5 * cell, box), n, box)
    read = _brute_cic_read(counts, position.astype(np.float64) + 0.5 * cell, box)
    d1 = PAPER_HIGH.growth(a_start)
    expected = (read - 1.0) / d1  # one particle per cell on average
    # float32 positions (ulp 2e-6 Mpc/h) times count gradients of a few per cell, and
    # float32 mesh sums: 1e-5 in counts, measured; allow 1e-4 counts
    np.testing.assert_allclose(got.ravel(), expected, rtol=0, atol=1e-4 / d1)
    # sigma is the rms over particles; tags where the field is clear of the threshold
    threshold = expected.mean() + expected.std()
    clear = np.abs(expected - threshold) > 1e-3 / d1
    tags = tag_particles(snap, nu=1.0, kernel="painted")
    np.testing.assert_array_equal(tags[clear], (expected > threshold)[clear])


def test_painted_tagging_needs_the_run_attributes():
    field = np.random.default_rng(33).normal(size=(8, 8, 8))
    snap = _with_attrs(field, 16.0, {"lpt_order": 2})
    snap.source = "gadget2"
    with pytest.raises(BullseyeError, match="needs the run attribute\\(s\\) a_start") as err:
        tag_particles(snap, kernel="painted")
    assert "\n" not in str(err.value)


def test_grid_tagging_is_the_stored_field_bit_for_bit():
    field = np.random.default_rng(34).normal(size=(16, 16, 16)).astype(np.float32)
    order = np.random.default_rng(35).permutation(16**3)
    snap = _snapshot(field, 21.333, order=order)
    got = tagging_field(snap, kernel="grid")
    # the implementation before issue 13: delta_linear as float64, mean + nu std
    before = np.asarray(snap.delta_linear, dtype=np.float64)
    assert got.dtype == np.float64 and np.array_equal(got, before)
    for nu in (0.5, 1.0, 1.5):
        want = (before > before.mean() + nu * before.std()).ravel()[snap.id.astype(np.int64)]
        np.testing.assert_array_equal(tag_particles(snap, nu=nu, kernel="grid"), want)


def test_the_kind_selects_the_particles_above_nu_sigma_of_a_gaussian_field():
    field = np.random.default_rng(13).normal(size=(32, 32, 32))
    snap = _snapshot(field, 64.0)
    tracers = make_tracers(snap, "lagrangian", nu=1.0, kernel="grid")
    # P(x > 1 sigma) = 0.158655; binomial sd with 32^3 cells is 2.0e-3
    assert tracers.n_tracers / snap.n_particles == pytest.approx(0.158655, abs=4 * 2.0e-3)
    tags = tag_particles(snap, nu=1.0, kernel="grid")
    np.testing.assert_array_equal(tracers.position, snap.position[tags])


def test_a_subsample_of_the_tags_keeps_their_mean_initial_overdensity():
    # Subsampling at random cannot change what the tags are: the mean tagging field over
    # the subsample equals that over all tags within its sampling error.
    field = np.random.default_rng(21).normal(size=(32, 32, 32))
    snap = _snapshot(field, 64.0)
    tags = tag_particles(snap, nu=0.5, kernel="grid")
    index = {tuple(p): i for i, p in enumerate(snap.position)}
    sub = make_tracers(snap, "lagrangian", seed=2, number_density=0.01, nu=0.5, kernel="grid")
    values = field.ravel()[[index[tuple(p)] for p in sub.position]]
    full = field.ravel()[tags]
    error = full.std() / np.sqrt(len(values))
    assert values.mean() == pytest.approx(full.mean(), abs=4 * error)
