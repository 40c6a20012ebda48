import numpy as np
import pytest

from _snapshots import lattice_snapshot as _snapshot
from bullseye import BullseyeError
from bullseye.fields.bias import (
    bias_from_meshes,
    find_nu_for_bias,
    measure_bias,
    read_tags,
    sigma8_of_mesh,
    tag_particles,
    tagging_field,
    write_tags,
)
from bullseye.fields.mesh import density_contrast
from bullseye.sim.cosmology import Cosmology, tophat_window
from bullseye.sim.ic import linear_field
from bullseye.sim.snapshot import Snapshot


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


def test_bias_of_a_known_multiple_is_that_multiple():
    delta = linear_field(32, 200.0, Cosmology(), seed=1)
    b_sigma8, b_power = bias_from_meshes(delta, 1.8 * delta, 200.0, window=None)
    assert b_sigma8 == pytest.approx(1.8, rel=1e-12)
    assert b_power == pytest.approx(1.8, rel=1e-12)


def test_bias_of_a_clustered_subset_among_a_uniform_lattice():
    # Population A: an undisplaced lattice (uniform, no noise at all on the mesh).
    # Population B (tagged): a lattice moved by small displacements. CIC is
    # linear, so delta_all = delta_B * N_B / (N_A + N_B): b = (N_A + N_B) / N_B = 2.
    n, box = 16, 64.0
    field = linear_field(n, box, Cosmology(), seed=2)
    clustered = _snapshot(field, box, displacement_scale=0.3)
    uniform = _snapshot(field, box)
    both = Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=1.0,
        omega_lambda=0.0,
        h=2 / 3,
        position=np.vstack([uniform.position, clustered.position]),
        velocity=np.zeros((2 * n**3, 3), dtype=np.float32),
        id=np.arange(2 * n**3, dtype=np.uint64),
        attrs={"n_side": n},
    )
    tags = np.arange(2 * n**3) >= n**3
    result = measure_bias(both, tags, subtract_shot_noise=False, k_max=0.3)
    # float32 positions: the "uniform" lattice is exact to ~1e-7 of a cell
    assert result["b_sigma8"] == pytest.approx(2.0, rel=1e-5)
    assert result["b_power"] == pytest.approx(2.0, rel=1e-5)
    assert result["tagged_fraction"] == 0.5


def test_sigma8_of_a_linear_field_is_its_spectrum_on_the_grid():
    cosmology = Cosmology(sigma8=0.93)
    n, box = 64, 256.0
    delta = linear_field(n, box, cosmology, seed=3)
    # expectation: the discrete sum (1/V) sum_k P(k) W(8k)^2 over the grid's modes
    # (Nyquist planes excluded, as linear_field drops them)
    k1 = 2 * np.pi * np.fft.fftfreq(n, box / n)
    kk = np.sqrt(k1[:, None, None] ** 2 + k1[None, :, None] ** 2 + k1[None, None, :] ** 2)
    nyq = np.abs(np.fft.fftfreq(n) * n) == n // 2
    keep = ~(nyq[:, None, None] | nyq[None, :, None] | nyq[None, None, :])
    keep[0, 0, 0] = False
    expected = np.sqrt(
        np.sum(cosmology.linear_power(kk[keep]) * tophat_window(8 * kk[keep]) ** 2) / box**3
    )
    # sample variance of sigma8^2 from ~4000 modes dominating it: about 2%
    assert sigma8_of_mesh(delta, box, window=None) == pytest.approx(expected, rel=0.04)
    # and the grid misses the modes above its Nyquist frequency: below 0.93
    assert expected < 0.93


def test_zeldovich_peaks_are_biased_and_find_nu_inverts_measure_bias():
    n, box = 32, 128.0
    field = linear_field(n, box, Cosmology(), seed=4)
    snap = _snapshot(field, box, displacement_scale=1.0)
    tags = tag_particles(snap, nu=1.0)
    result = measure_bias(snap, tags, nu=1.0)
    assert result["nu"] == 1.0 and 0.14 < result["tagged_fraction"] < 0.18
    # linear Lagrangian bias of > 1 sigma peaks is well above 1 (about 2 here)
    assert 1.3 < result["b_sigma8"] < 3.0 and 1.3 < result["b_power"] < 3.0
    nu = find_nu_for_bias(snap, result["b_sigma8"])
    # b(nu) is a step function on a finite lattice: nu comes back to the root's tolerance
    assert nu == pytest.approx(1.0, abs=0.02)
    with pytest.raises(BullseyeError, match="outside the range"):
        find_nu_for_bias(snap, 50.0)


def test_no_initial_conditions_is_a_user_error():
    snap = _snapshot(np.zeros((4, 4, 4)), 8.0)
    snap.delta_linear = None
    with pytest.raises(BullseyeError, match="tags from a file"):
        tag_particles(snap)


def test_tag_file_round_trip_by_id(tmp_path):
    ids = np.random.default_rng(17).permutation(1000).astype(np.uint64)
    tags = np.random.default_rng(18).random(1000) < 0.3
    write_tags(tmp_path / "t.h5", ids, tags)
    query = np.arange(1000, dtype=np.uint64)[::-1]
    got = read_tags(tmp_path / "t.h5", query)
    lookup = dict(zip(ids.tolist(), tags.tolist(), strict=True))
    np.testing.assert_array_equal(got, [lookup[i] for i in query.tolist()])
    with pytest.raises(BullseyeError, match="have no tag"):
        read_tags(tmp_path / "t.h5", np.array([5000], dtype=np.uint64))
    write_tags(tmp_path / "dup.h5", np.array([1, 1], dtype=np.uint64), np.array([True, False]))
    with pytest.raises(BullseyeError, match="more than once"):
        read_tags(tmp_path / "dup.h5", np.array([1], dtype=np.uint64))
    with pytest.raises(BullseyeError, match="no such file"):
        read_tags(tmp_path / "none.h5", query)


def test_density_contrast_mean_is_zero_for_tagged_mesh():
    # guards the normalisation measure_bias relies on
    position = np.random.default_rng(19).uniform(0, 10.0, size=(5000, 3))
    assert density_contrast(position, 10.0, 8).mean() == pytest.approx(0.0, abs=1e-12)


# --- the k_max of the power ratio (issue 11) ----------------------------------------


def test_bias_k_max_is_0_1_or_the_lowest_shells_of_a_small_box():
    from bullseye.fields.bias import bias_k_max

    # the paper's box has hundreds of modes below 0.1 h/Mpc: the rule keeps 0.1
    assert bias_k_max(341.333) == 0.1
    # 64 Mpc/h (the tiny preset): 1.5 k_f = 3 pi / 64 h/Mpc
    assert bias_k_max(64.0) == pytest.approx(1.5 * 2 * np.pi / 64.0, rel=1e-15)
    assert bias_k_max(64.0) == pytest.approx(0.147262, abs=1e-6)
    # up to 1.5 k_f holds the |k| = k_f and sqrt(2) k_f modes, not sqrt(3) k_f
    k_f = 2 * np.pi / 40.0
    assert k_f * np.sqrt(2) <= bias_k_max(40.0) < k_f * np.sqrt(3)
    with pytest.raises(BullseyeError, match="box size"):
        bias_k_max(0.0)


def test_search_and_measurement_share_the_k_max_of_a_40_mpc_box(monkeypatch):
    import bullseye.fields.bias as bias

    n, box = 20, 40.0  # no mode below 0.1 h/Mpc: k_f = 0.157 h/Mpc
    snap = _snapshot(linear_field(n, box, Cosmology(), seed=6), box, displacement_scale=1.0)
    built = []
    meter = bias._BiasMeter

    class Recording(meter):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            built.append(self.k_max)

    monkeypatch.setattr(bias, "_BiasMeter", Recording)
    result = measure_bias(snap, tag_particles(snap, nu=1.0), nu=1.0)
    assert result["k_max"] == bias.bias_k_max(box) and built == [result["k_max"]]
    nu = find_nu_for_bias(snap, result["b_sigma8"])
    assert nu == pytest.approx(1.0, abs=0.05)
    assert built == [bias.bias_k_max(box)] * 2
    # an explicit k_max reaches the search's meter too
    find_nu_for_bias(snap, result["b_sigma8"], k_max=0.3)
    assert built[-1] == 0.3


# --- the tagging kernels (issue 13) ----------------------------------------------------


def _with_attrs(delta_linear, box, attrs):
    snap = _snapshot(delta_linear, box)
    snap.attrs.update(attrs)
    return snap


def test_cic_tagging_field_is_the_windowed_fourier_series_summed_by_hand():
    from bullseye.fields.bias import _cic_window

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


def test_unknown_kernel_and_misplaced_radius_are_one_line_errors():
    snap = _snapshot(np.zeros((4, 4, 4)), 8.0)
    with pytest.raises(BullseyeError, match="cic, painted, gaussian, grid") as err:
        tag_particles(snap, kernel="tophat")
    assert "\n" not in str(err.value)
    with pytest.raises(BullseyeError, match="gaussian tagging kernel, not to 'cic'"):
        tagging_field(snap, smoothing_radius=1.0)
    with pytest.raises(BullseyeError, match="unknown tagging kernel"):
        find_nu_for_bias(snap, 1.8, kernel="sinc")
    with pytest.raises(BullseyeError, match="smoothing radius must be >= 0"):
        tagging_field(snap, kernel="gaussian", smoothing_radius=-1.0)


def _fraction_error(field, p, nu):
    """Sampling error (a bound) of the fraction above mean + nu sigma of a Gaussian field.

    cov(I(x), I(y)) = phi(nu)^2 sum_{n >= 1} He_{n-1}(nu)^2 rho^n / n! (Hermite expansion
    of the bivariate normal; every coefficient >= 0, and they sum to p (1 - p)). A
    threshold at the field's own mean + nu sigma removes, to leading order, the n = 1 and
    n = 2 terms (the fluctuations of the mean and of the variance), so
    var <= (p (1 - p) - phi^2 (1 + nu^2 / 2)) sum_r |rho(r)|^3 / N, rho from the field.
    """
    phi = np.exp(-0.5 * nu**2) / np.sqrt(2 * np.pi)
    contrast = field - field.mean()
    rho = np.fft.ifftn(np.abs(np.fft.fftn(contrast)) ** 2).real / (field.size * contrast.var())
    bound = (p * (1 - p) - phi**2 * (1 + 0.5 * nu**2)) * np.sum(np.abs(rho) ** 3)
    return np.sqrt(bound / field.size)


def test_smoothed_kernels_tag_fewer_small_scale_peaks_and_raise_b():
    from bullseye.sim.cosmology import PAPER_HIGH
    from bullseye.sim.pm import SimulationConfig, simulate

    snap = simulate(PAPER_HIGH, SimulationConfig(n_side=48, box_size=64.0, seed=36, steps=8))
    b = {}
    for kernel in ("grid", "cic", "gaussian", "painted"):
        field = tagging_field(snap, kernel=kernel)
        tags = tag_particles(snap, nu=1.0, kernel=kernel)
        measured = measure_bias(snap, tags, nu=1.0)
        b[kernel] = measured["b_sigma8"]
        # P(x > 1 sigma) = 0.158655 for a Gaussian field; the painted one at a_start = 0.05
        # is near Gaussian (its skewness changes P(> 1 sigma) only at second order).
        # The error (1e-3 to 3e-3 here) is well below the 0.024 that a threshold 0.1 sigma
        # off would move the fraction by.
        error = _fraction_error(field, 0.158655, 1.0)
        assert error < 4e-3
        assert measured["tagged_fraction"] == pytest.approx(0.158655, abs=3 * error), kernel
    # smoothing removes the small-scale peaks that a point sample tags: b rises
    # (measured here: grid 1.48, cic 1.65, gaussian 1.71, painted 1.85)
    assert b["cic"] > b["grid"] + 0.1 and b["gaussian"] > b["grid"] + 0.1
    assert b["painted"] > b["grid"] + 0.1


def test_a_bias_below_that_of_nu_zero_is_found_at_negative_nu():
    n, box = 32, 128.0
    snapshot = _snapshot(linear_field(n, box, Cosmology(), seed=4), box, displacement_scale=1.0)
    b0 = measure_bias(snapshot, tag_particles(snapshot, nu=0.0))["b_sigma8"]
    target = 1.0 + 0.5 * (b0 - 1.0)
    nu = find_nu_for_bias(snapshot, target)
    assert nu < 0
    b = measure_bias(snapshot, tag_particles(snapshot, nu=nu))["b_sigma8"]
    assert b == pytest.approx(target, abs=0.01)


def test_a_damaged_tag_file_is_one_line_naming_the_dataset(tmp_path):
    # Issue 23: tag files carry fletcher32 checksums; zeroed bytes are found, not read as tags.
    from _damage import zero_dataset_bytes
    from bullseye import BullseyeError
    from bullseye.fields.bias import read_tags, write_tags

    ids = np.arange(300_000, dtype=np.uint64)
    path = tmp_path / "tags.h5"
    write_tags(path, ids, ids % 3 == 0)
    assert np.array_equal(read_tags(path, ids), ids % 3 == 0)
    zero_dataset_bytes(path, "id", 100_000)
    with pytest.raises(BullseyeError, match=r"tags.h5: dataset id is corrupt \(.*\): the file"):
        read_tags(path, ids)
