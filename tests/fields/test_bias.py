import numpy as np
import pytest

from _snapshots import lattice_snapshot as _snapshot
from bullseye import BullseyeError
from bullseye.fields.bias import (
    bias_from_meshes,
    cross_bias,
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


def test_bias_of_a_known_multiple_is_that_multiple():
    delta = linear_field(32, 200.0, Cosmology(), seed=1)
    b_sigma8, b_power = bias_from_meshes(delta, 1.8 * delta, 200.0, window=None)
    assert b_sigma8 == pytest.approx(1.8, rel=1e-12)
    assert b_power == pytest.approx(1.8, rel=1e-12)


def _poisson_tracers(delta, b, nbar_cell, seed):
    """Counts drawn per cell with mean nbar_cell (1 + b delta), as a density contrast about
    the expected mean: particles at the cell centres, so the mesh is the counts themselves
    (no assignment window), and b delta is the tracers' true field exactly."""
    mean = nbar_cell * (1 + b * delta)
    assert mean.min() > 0  # no clipping: the linear bias holds in every cell
    counts = np.random.default_rng(seed).poisson(mean)
    return counts / nbar_cell - 1, int(counts.sum())


def test_cross_bias_of_a_known_multiple_is_that_multiple():
    delta = linear_field(32, 200.0, Cosmology(), seed=1)
    b, error = cross_bias(delta, 1.8 * delta, 200.0, window=None)
    assert b == pytest.approx(1.8, rel=1e-12)  # one field, times 1.8: exact
    assert error == pytest.approx(0.0, abs=1e-12)  # no residual at all


def test_cross_bias_of_a_poisson_sample_is_unbiased_and_its_error_is_its_scatter():
    # A Gaussian field of rms 0.05 per cell (b delta never below -1) sampled at 0.5
    # tracers per cell: the shot noise 1/n dominates the tracers' low-k power.
    n, box, b = 32, 400.0, 2.0
    delta = np.random.default_rng(7).normal(size=(n, n, n))
    delta = np.fft.irfftn(np.fft.rfftn(delta) * _low_pass(n, box), s=delta.shape, axes=(0, 1, 2))
    delta *= 0.05 / delta.std()
    pulls, auto = [], []
    for seed in range(30):
        tracer, n_tracers = _poisson_tracers(delta, b, 0.5, seed)
        estimate, error = cross_bias(delta, tracer, box, k_max=0.1, window=None)
        pulls.append((estimate - b) / error)
        auto.append(bias_from_meshes(delta, tracer, box, k_max=0.1, window=None)[1])
    pulls = np.array(pulls)
    # 30 draws: the mean pull scatters by 1/sqrt(30) = 0.18 and its rms by about 0.13
    assert abs(pulls.mean()) < 3 / np.sqrt(30)
    assert 0.6 < pulls.std() < 1.4
    # The auto-power b = sqrt(P_tt / P_mm) without the noise is pushed up by it, far
    # beyond the cross b's error (shot noise is most of the tracers' power here).
    assert np.mean(auto) > b + 10 * abs(error)


def _low_pass(n, box):
    """exp(-k^2 R^2 / 2) at R = 10 Mpc/h: a smooth field whose low-k modes carry the power."""
    k = 2 * np.pi * np.fft.fftfreq(n, box / n)
    kh = 2 * np.pi * np.fft.rfftfreq(n, box / n)
    k2 = k[:, None, None] ** 2 + k[None, :, None] ** 2 + kh[None, None, :] ** 2
    return np.exp(-k2 * 50.0)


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
    assert result["b_cross"] == pytest.approx(2.0, rel=1e-5)  # the same exact multiple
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


def test_the_bias_of_a_tracer_set_is_that_of_the_same_particles_as_tags():
    from bullseye.fields.bias import measure_tracer_bias
    from bullseye.tracers import make_tracers

    n, box = 32, 128.0
    snap = _snapshot(linear_field(n, box, Cosmology(), seed=6), box, displacement_scale=1.0)
    tags = tag_particles(snap, nu=1.0)
    want = measure_bias(snap, tags)
    got = measure_tracer_bias(snap, make_tracers(snap, "lagrangian", nu=1.0))
    # the same particles painted on the same mesh: equal to the last bit
    assert (got["b_sigma8"], got["b_power"]) == (want["b_sigma8"], want["b_power"])
    assert got["n_tracers"] == tags.sum() and got["tracer_density"] == tags.sum() / box**3
    # all particles, their noise kept as the reference's is: b = 1 exactly
    every = measure_tracer_bias(snap, make_tracers(snap, "particles"), subtract_shot_noise=False)
    assert every["b_sigma8"] == pytest.approx(1.0, rel=1e-12)
    assert every["b_power"] == pytest.approx(1.0, rel=1e-12)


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
