import numpy as np
import pytest
from scipy.integrate import quad

from _fields import gaussian_field, kaiser_power
from bullseye import BullseyeError
from bullseye.fields.multipoles import (
    COLUMNS,
    beta_from_ratio,
    kaiser_beta,
    kaiser_ratio,
    power_multipoles,
    read_multipoles_csv,
    write_multipoles,
)
from bullseye.sim._cic import paint


def test_n_modes_counts_each_independent_mode_once():
    n, box = 8, 100.0
    poles = power_multipoles(np.random.default_rng(0).normal(size=(n, n, n)), box, "z", window=None)
    # brute force over the full complex FFT grid: one count per pair {k, -k}
    k = np.fft.fftfreq(n) * n
    shell = np.floor(np.sqrt(k[:, None, None] ** 2 + k[None, :, None] ** 2 + k**2) + 0.5)
    pairs = {}
    for i, j, m in np.ndindex(n, n, n):
        key = min((i, j, m), ((-i) % n, (-j) % n, (-m) % n))
        pairs[key] = int(shell[i, j, m])
    counts = np.bincount([b for b in pairs.values() if 1 <= b <= n // 2])
    assert list(poles.n_modes) == list(counts[1:])
    np.testing.assert_allclose(poles.k / poles.fundamental, np.arange(1, 5), atol=0.35)


def test_kaiser_ratio_is_the_legendre_integral_and_inverts():
    for beta in (0.1, 0.5, 1.3):
        p0 = quad(lambda mu, b=beta: (1 + b * mu**2) ** 2, 0, 1)[0]
        p2 = 5 * quad(lambda mu, b=beta: (1 + b * mu**2) ** 2 * (1.5 * mu**2 - 0.5), 0, 1)[0]
        assert kaiser_ratio(beta) == pytest.approx(p2 / p0, rel=1e-12)
        assert beta_from_ratio(kaiser_ratio(beta)) == pytest.approx(beta, rel=1e-10)
    assert np.isnan(beta_from_ratio(3.0))  # above the limit 20/7
    # the closed form over the whole range, negative beta and the top included
    for beta in np.concatenate([np.linspace(-0.89, 2.0, 50), [10.0, 50.0, 99.0]]):
        assert beta_from_ratio(kaiser_ratio(beta)) == pytest.approx(beta, rel=1e-12, abs=1e-14)


def test_isotropic_field_has_zero_quadrupole_within_its_noise():
    n, box = 32, 200.0
    field = gaussian_field(n, box, lambda k, mu2: 1e4 * k / (1 + (k / 0.05) ** 2.5), seed=1)
    poles = power_multipoles(field, box, "y", window=None)
    pull = poles.p2 / np.sqrt(poles.covariance[:, 1, 1])
    # 16 shells of Gaussian noise: chi^2 with 16 dof is below 39 with probability 0.999
    assert np.sum(pull**2) < 39.0
    assert abs(np.sum(poles.n_modes * poles.p2)) < 3.5 * np.sqrt(
        np.sum(poles.n_modes**2 * poles.covariance[:, 1, 1])
    )


def test_fixed_amplitude_monopole_is_the_input_power():
    n, box = 32, 200.0
    shape = lambda k, mu2: 1e4 * k / (1 + (k / 0.05) ** 2.5)  # noqa: E731
    field = gaussian_field(n, box, shape, fixed_amplitude=True)
    poles = power_multipoles(field, box, "z", window=None)
    # every mode carries exactly shape(k): the monopole is its shell average, which
    # for a shell of width k_f lies within 10% of shape(mean k) here
    np.testing.assert_allclose(poles.p0[2:], shape(poles.k[2:], 0), rtol=0.1)


@pytest.mark.parametrize("damping", ["lorentzian", "gaussian"])
@pytest.mark.parametrize("beta, sigma_p", [(0.5, 0.0), (0.5, 4.0), (1.0, 2.0)])
def test_kaiser_field_returns_its_beta_and_dispersion(beta, sigma_p, damping):
    n, box = 32, 200.0
    field = gaussian_field(n, box, kaiser_power(beta, sigma_p, damping), fixed_amplitude=True)
    poles = power_multipoles(field, box, "z", window=None)
    est = kaiser_beta(poles, [0.25, 0.45], damping=damping)
    # Constant real-space power and exact mode amplitudes: the fit's model is the
    # field, so it must land on it up to the optimiser's tolerance.
    np.testing.assert_allclose(est["beta_fit"], beta, atol=2e-4)
    np.testing.assert_allclose(est["sigma_p"], sigma_p, atol=0.05)
    assert np.all(est["chi2"] < 1e-6)
    if sigma_p == 0:
        # no damping: P2/P0 is Kaiser's, up to the uneven mu of the shells' modes
        np.testing.assert_allclose(est["beta_ratio"], beta, rtol=0.03)


def test_kaiser_beta_without_the_fit_keeps_the_ratio_columns():
    """fit=False (the Kaiser estimator's path): the ratio inversion's columns bit for bit
    those of the full call, every fit column NaN."""
    n, box = 32, 200.0
    field = gaussian_field(n, box, kaiser_power(0.5, 2.0), seed=3)
    poles = power_multipoles(field, box, "z", window=None)
    full = kaiser_beta(poles, [0.1, 0.3])
    ratio_only = kaiser_beta(poles, [0.1, 0.3], fit=False)
    for name in ("k_max", "n_modes", "ratio", "ratio_error", "beta_ratio", "beta_ratio_error"):
        np.testing.assert_array_equal(ratio_only[name], full[name])
    assert np.all(np.isfinite(full["beta_fit"]))
    for name in ("beta_fit", "beta_fit_error", "sigma_p", "sigma_p_error", "chi2", "dof"):
        assert np.all(np.isnan(ratio_only[name]))


def test_beta_errors_match_the_scatter_of_realizations():
    n, box, beta = 32, 200.0, 0.5
    estimates = [
        kaiser_beta(
            power_multipoles(
                gaussian_field(n, box, kaiser_power(beta), seed=seed), box, "z", window=None
            ),
            [0.4],
        )
        for seed in range(30)
    ]
    ratio = np.array([e["beta_ratio"][0] for e in estimates])
    error = np.array([e["beta_ratio_error"][0] for e in estimates])
    # unbiased: mean within 3 standard errors; errors right to the precision 30
    # realizations give a scatter (about +-13%, so the band 0.7-1.4)
    assert abs(ratio.mean() - beta) < 3 * ratio.std() / np.sqrt(len(ratio))
    assert 0.7 < ratio.std() / error.mean() < 1.4


def test_poisson_particles_have_only_shot_noise_after_deconvolution():
    n, box, count = 32, 100.0, 200_000
    position = np.random.default_rng(2).uniform(0, box, size=(count, 3))
    delta = paint(position, n, box) * (n**3 / count) - 1
    raw = power_multipoles(delta, box, "x", n_particles=count)
    clean = power_multipoles(delta, box, "x", n_particles=count, subtract_shot_noise=True)
    assert raw.shot_noise == pytest.approx(box**3 / count)
    error = np.sqrt(raw.covariance[:, 0, 0])
    # The deconvolved noise is C(k) / (nbar W^2) (Jing 2005), which grows above
    # 1/nbar towards the Nyquist frequency: subtracting it leaves only noise about 0.
    pull = clean.p0 / error
    assert np.all(np.abs(pull) < 4.0) and abs(pull.mean()) < 3 / np.sqrt(len(pull))
    assert raw.p0[-1] > 1.2 * raw.shot_noise  # the window matters at high k
    with pytest.raises(BullseyeError):
        power_multipoles(delta, box, "x", subtract_shot_noise=True)


def test_k_max_limits_the_shells():
    field = np.random.default_rng(3).normal(size=(16, 16, 16))
    poles = power_multipoles(field, 100.0, "z", window=None, k_max=0.2)
    assert poles.k.max() < 0.2 + poles.fundamental / 2
    full = power_multipoles(field, 100.0, "z", window=None)
    np.testing.assert_array_equal(poles.p0, full.p0[: len(poles.p0)])


def test_csv_has_the_contract_columns_and_units(tmp_path):
    field = np.random.default_rng(4).normal(size=(16, 16, 16))
    poles = power_multipoles(field, 100.0, "z", n_particles=4096)
    write_multipoles(tmp_path / "p.csv", poles)
    text = (tmp_path / "p.csv").read_text()
    assert "h/Mpc" in text and "(Mpc/h)^3" in text
    assert [line for line in text.splitlines() if not line.startswith("#")][0] == ",".join(COLUMNS)
    back = read_multipoles_csv(tmp_path / "p.csv")
    np.testing.assert_allclose(back["p2"], poles.p2, rtol=1e-9)
    np.testing.assert_array_equal(back["n_modes"], poles.n_modes)


@pytest.mark.slow
def test_simulated_redshift_space_quadrupole_is_kaiser_with_sample_variance_cancelled():
    """A PM box of the paper's size (64^3 in 341 Mpc/h, Omega_m = 1, f = 1).

    Each low-k mode of the redshift-space mesh is compared with the same seed's
    linear field times (1 + f mu^2), mu that mode's own: the random amplitudes
    cancel, so the 40 modes below 0.05 h/Mpc test Kaiser to about 1% instead of
    the ~25% of a plain P2/P0 comparison.
    """
    from bullseye.fields.mesh import snapshot_mesh
    from bullseye.fields.multipoles import mode_power
    from bullseye.sim.cosmology import Cosmology
    from bullseye.sim.pm import SimulationConfig, simulate

    cosmology = Cosmology()
    f = float(cosmology.growth_rate(1.0))
    snap = simulate(
        cosmology, SimulationConfig(n_side=64, box_size=1024 / 3, seed=7, a_start=0.05, steps=10)
    )
    mesh, _ = snapshot_mesh(snap, "redshift", "z")
    k_max = 0.05
    measured = mode_power(mesh, snap.box_size, "z", k_max=k_max)
    linear = mode_power(snap.delta_linear, snap.box_size, "z", window=None, k_max=k_max)
    low = measured["k"] <= k_max
    measured = {key: value[low] for key, value in measured.items() if key != "shot_noise"}
    linear = {key: value[low] for key, value in linear.items() if key != "shot_noise"}
    mu2, weight = measured["mu2"], measured["weight"]
    legendre2 = 1.5 * mu2 - 0.5
    kaiser = (1 + f * mu2) ** 2
    p2_measured = np.sum(weight * measured["power"] * legendre2)
    p2_predicted = np.sum(weight * linear["power"] * kaiser * legendre2)
    p0_measured = np.sum(weight * measured["power"])
    p0_predicted = np.sum(weight * linear["power"] * kaiser)
    assert np.sum(weight) == 40  # independent modes below k_max
    # Left after the cancellation: mode coupling and the Fingers of God, which at
    # k = 0.05 h/Mpc and sigma8 = 0.93 take a few per cent off (they take 20% at
    # k = 0.08), and the PM growth error (under 1%). Tolerance 5%.
    assert p2_measured / p2_predicted == pytest.approx(1.0, abs=0.05)
    assert p0_measured / p0_predicted == pytest.approx(1.0, abs=0.05)
    # the same with f free: regress Re(delta_s delta_lin*) = A |delta_lin|^2 (1 + f mu^2)
    x = weight * linear["power"]
    y = weight * np.real(measured["delta_k"] * np.conj(linear["delta_k"])) / snap.box_size**3
    amplitude, slope = np.linalg.lstsq(np.stack([x, x * mu2], 1), y, rcond=None)[0]
    assert slope / amplitude == pytest.approx(f, abs=0.05)


def _multipoles_from_mode_arrays(delta, box, axis, **options):
    """The per-mode twin: shell sums by numpy.bincount over mode_power's arrays."""
    from bullseye.fields.multipoles import _smoothed_ratios, mode_power

    modes = mode_power(delta, box, axis, **options)
    shell, weight, mu2 = modes["shell"], modes["weight"], modes["mu2"]
    n_shells = int(shell.max()) + 1
    legendre = np.stack([np.ones_like(mu2), 1.5 * mu2 - 0.5, (35 * mu2**2 - 30 * mu2 + 3) / 8])
    counts = np.bincount(shell, weights=weight, minlength=n_shells)
    norm = np.where(counts > 0, counts, 1.0)
    ell = np.array([1.0, 5.0, 9.0])
    poles = np.stack(
        [
            np.bincount(shell, weights=weight * modes["power"] * leg, minlength=n_shells)
            for leg in legendre
        ]
    )
    poles = ell[:, None] * poles / norm
    ratios = _smoothed_ratios(poles, counts)
    total = poles[0, shell] * (1 + ratios[0, shell] * legendre[1] + ratios[1, shell] * legendre[2])
    if options.get("subtract_shot_noise"):
        total += modes["noise"]
    covariance = np.empty((n_shells, 3, 3))
    for i in range(3):
        for j in range(3):
            s = np.bincount(
                shell, weights=weight * total**2 * legendre[i] * legendre[j], minlength=n_shells
            )
            covariance[:, i, j] = ell[i] * ell[j] * s / norm**2
    keep = counts > 0
    k = np.bincount(shell, weights=weight * modes["k"], minlength=n_shells) / norm
    return k[keep], poles[:, keep], counts[keep], covariance[keep]


@pytest.mark.parametrize("n", [8, 9, 16])
@pytest.mark.parametrize(
    "options",
    [
        {},
        {"n_particles": 1000},
        {"n_particles": 1000, "subtract_shot_noise": True},
        {"n_particles": 500, "subtract_shot_noise": True, "window": None},
        {"n_particles": 100, "k_max": 0.6},
    ],
)
def test_one_pass_multipoles_match_the_per_mode_twin(n, options):
    # The compiled one-pass sums against numpy over mode_power's per-mode arrays;
    # the only differences are libm vs numpy rounding (~1e-16 relative per term).
    delta = np.random.default_rng(n).standard_normal((n, n, n))
    for axis in "xyz":
        poles = power_multipoles(delta, 50.0, axis, **options)
        k, twin, counts, covariance = _multipoles_from_mode_arrays(delta, 50.0, axis, **options)
        np.testing.assert_allclose(poles.k, k, rtol=1e-14)
        assert np.array_equal(poles.n_modes, np.rint(counts).astype(np.int64))
        scale = np.abs(twin[0]).max()
        for row, name in enumerate(("p0", "p2", "p4")):
            np.testing.assert_allclose(getattr(poles, name), twin[row], rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(
            poles.covariance, covariance, rtol=0, atol=1e-13 * np.abs(covariance).max()
        )


def test_k_max_below_the_fundamental_is_a_user_error_not_a_nan_row():
    n, box = 16, 40.0  # k_f = 0.157 h/Mpc
    poles = power_multipoles(np.random.default_rng(5).normal(size=(n, n, n)), box, "z")
    with pytest.raises(BullseyeError, match=r"k_max 0\.1 h/Mpc is below the box's fundamental"):
        kaiser_beta(poles, [0.1, 0.3])
    with pytest.raises(BullseyeError, match=r"2 pi / L = 0\.157 h/Mpc"):
        kaiser_beta(poles, [0.05])
    # k_max = k_f itself keeps the first shell
    at_fundamental = kaiser_beta(poles, [poles.fundamental])
    # shell 1, 0.5 <= |k| / k_f < 1.5: 6 + 12 modes of |k| = k_f, sqrt(2) k_f, in pairs
    assert at_fundamental["n_modes"][0] == poles.n_modes[0] == 9
    assert np.isfinite(at_fundamental["ratio"][0])
    # the default k_max values of a small box skip those below its fundamental
    default = kaiser_beta(poles)
    assert default["k_max"].min() >= poles.fundamental
    assert np.all(default["n_modes"] > 0) and np.all(np.isfinite(default["ratio"]))
