"""Tests of bullseye.sim.ic: the Gaussian field's normalisation against the
spectrum it was drawn from (within cosmic variance), determinism, independence,
and the LPT displacements against analytic plane-wave solutions."""

import numba
import numpy as np
import pytest

from bullseye import BullseyeError, _fft
from bullseye.sim import _cic, ic
from bullseye.sim.cosmology import PAPER_HIGH, PAPER_LOW, tophat_window
from bullseye.sim.ic import InitialConditions, initial_conditions, linear_field, lpt_displacements


def _mode_grid(n, box):
    k = 2 * np.pi * np.fft.fftfreq(n, box / n)
    kk = np.sqrt(k[:, None, None] ** 2 + k[None, :, None] ** 2 + k[None, None, :] ** 2)
    nyq = np.zeros(n, dtype=bool)
    nyq[n // 2] = True
    kept = ~(nyq[:, None, None] | nyq[None, :, None] | nyq[None, None, :])
    kept[0, 0, 0] = False
    return k, kk, kept


@pytest.fixture(scope="module")
def realisations():
    n, box, seeds = 32, 256.0, range(6)
    fields = [linear_field(n, box, PAPER_HIGH, s) for s in seeds]
    return n, box, fields


def test_field_spectrum_matches_input_within_cosmic_variance(realisations):
    # Shell-averaged |F_k|^2 V / N^2 against the mean of P over the same modes.
    # The modes k and -k are one complex Gaussian, so the variance of a shell sum
    # over the full grid is 2 sum P^2 (|F_k|^2 exponential); 4.5 sigma per shell
    # and a chi^2 over all shells bound the agreement without fitting anything.
    n, box, fields = realisations
    _, kk, kept = _mode_grid(n, box)
    power = PAPER_HIGH.linear_power(kk)
    measured = np.mean([np.abs(np.fft.fftn(f)) ** 2 for f in fields], axis=0) * box**3 / n**6
    edges = np.linspace(0, kk[kept].max() + 1e-9, 9)
    chi2 = 0.0
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = kept & (kk >= lo) & (kk < hi)
        expected = power[sel].mean()
        error = np.sqrt(2 * np.sum(power[sel] ** 2) / len(fields)) / sel.sum()
        pull = (measured[sel].mean() - expected) / error
        assert abs(pull) < 4.5
        chi2 += pull**2
    assert chi2 < 8 * 3  # 8 shells; P(chi^2_8 > 24) = 0.2%
    # k = 0 and Nyquist removed: only float32 rounding (amplitude ~1e-7) is left.
    assert np.all(measured[~kept] < 1e-12 * power.max())


def test_box_sigma8_from_its_own_modes(realisations):
    # sigma8^2 of the box = (1/N^2) sum_k |F_k|^2 W(8k)^2, against the
    # discrete-mode prediction (1/V) sum_k P(k) W(8k)^2 over the same modes;
    # error from the exponential scatter of |F_k|^2 (see above).
    n, box, fields = realisations
    _, kk, kept = _mode_grid(n, box)
    w2 = tophat_window(8 * kk) ** 2
    terms = PAPER_HIGH.linear_power(kk) * w2 * kept / box**3
    predicted = terms.sum()
    measured = [np.sum(np.abs(np.fft.fftn(f)) ** 2 * w2) / n**6 for f in fields]
    error = np.sqrt(2 * np.sum(terms**2) / len(fields))
    assert abs(np.mean(measured) - predicted) < 4 * error
    # Cell variance: (1/V) sum_k P(k) over the kept modes.
    variance = np.mean([f.var() for f in fields])
    cell_terms = PAPER_HIGH.linear_power(kk) * kept / box**3
    assert abs(variance - cell_terms.sum()) < 4 * np.sqrt(2 * np.sum(cell_terms**2) / len(fields))
    # The box misses k < 2 pi / 256 and k > k_Nyquist: its sigma8 is below the
    # continuum 0.93, but not far below at this resolution (W(8 k_Nyq) = 0.03).
    assert 0.7 * 0.93 < np.sqrt(predicted) < 0.93


def test_seeds_independent(realisations):
    # Whitened cross-correlation of two seeds over the modes: mean zero with
    # standard deviation 1/sqrt(number of independent complex modes).
    n, box, fields = realisations
    _, kk, kept = _mode_grid(n, box)
    white = [np.fft.fftn(f)[kept] / np.sqrt(PAPER_HIGH.linear_power(kk[kept])) for f in fields]
    n_modes = kept.sum() / 2
    for a in range(len(white)):
        for b in range(a + 1, len(white)):
            r = np.vdot(white[a], white[b]).real / np.sqrt(
                np.vdot(white[a], white[a]).real * np.vdot(white[b], white[b]).real
            )
            assert abs(r) < 5 / np.sqrt(n_modes)


@pytest.mark.parametrize("lpt_order", [1, 2])
def test_same_seed_bit_identical_for_any_thread_count(lpt_order):
    # FFT workers and numba threads (the Fourier multiplier) both varied.
    saved = _fft.workers(), numba.get_num_threads()
    try:
        out = []
        for threads in (1, 2, 1):
            _fft.set_workers(threads)
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            ic = initial_conditions(16, 50.0, PAPER_LOW, 7, 0.05, lpt_order)
            out.append((ic.delta_linear, ic.psi1, ic.psi2, ic.position, ic.velocity))
    finally:
        _fft.set_workers(saved[0])
        numba.set_num_threads(saved[1])
    for run in out[1:]:
        for x, y in zip(out[0], run, strict=True):
            assert x.tobytes() == y.tobytes()
    other = initial_conditions(16, 50.0, PAPER_LOW, 8, 0.05, lpt_order)
    assert not np.array_equal(other.delta_linear, out[0][0])


def test_linear_field_matches_delta_linear():
    field = linear_field(16, 60.0, PAPER_LOW, 3)
    ic = initial_conditions(16, 60.0, PAPER_LOW, 3, 0.1)
    assert field.dtype == np.float64 and ic.delta_linear.dtype == np.float32
    np.testing.assert_array_equal(ic.delta_linear, field.astype(np.float32))
    assert abs(field.mean()) < 1e-6 * field.std()


def _fourier_gradient(field, box, axis):
    n = field.shape[0]
    k = 2 * np.pi * np.fft.fftfreq(n, box / n)
    shape = [1, 1, 1]
    shape[axis] = n
    return np.fft.ifftn(1j * k.reshape(shape) * np.fft.fftn(field)).real


def test_divergence_of_psi1_is_minus_delta():
    n, box = 24, 90.0
    ic = initial_conditions(n, box, PAPER_HIGH, 11, 0.02)
    psi = ic.psi1.astype(np.float64).reshape(n, n, n, 3)
    div = sum(_fourier_gradient(psi[..., d], box, d) for d in range(3))
    # float32 transforms: relative rounding ~1e-6 of the field's rms.
    assert np.abs(div + ic.delta_linear).max() < 2e-5 * ic.delta_linear.std()
    # psi1 is a gradient: its curl vanishes.
    curl_z = _fourier_gradient(psi[..., 1], box, 0) - _fourier_gradient(psi[..., 0], box, 1)
    assert np.abs(curl_z).max() < 2e-5 * ic.delta_linear.std()
    # k = 0 removed: no net displacement, hence no net momentum.
    assert np.abs(ic.psi1.astype(np.float64).mean(axis=0)).max() < 1e-6 * ic.psi1.std()
    assert np.abs(ic.psi2.astype(np.float64).mean(axis=0)).max() < 1e-6 * ic.psi2.std()


def _lattice(n, box):
    q = (np.arange(n) + 0.5) * box / n
    return np.meshgrid(q, q, q, indexing="ij")


def test_single_plane_wave_has_no_second_order_displacement():
    # One oblique plane wave delta = A cos(k.q): psi1 = -A k sin(k.q) / k^2, and
    # phi1_ij = A k_i k_j / k^2 cos(k.q) makes every 2x2 minor vanish: psi2 = 0.
    n, box, amp = 16, 40.0, 0.3
    kvec = 2 * np.pi / box * np.array([1.0, 2.0, -3.0])
    qx, qy, qz = _lattice(n, box)
    phase = kvec[0] * qx + kvec[1] * qy + kvec[2] * qz
    psi1, psi2 = lpt_displacements(amp * np.cos(phase), box)
    expected = -amp * np.sin(phase)[..., None] * kvec / kvec.dot(kvec)
    scale = amp / np.sqrt(kvec.dot(kvec))
    np.testing.assert_allclose(psi1.reshape(n, n, n, 3), expected, atol=1e-6 * scale)
    assert np.abs(psi2).max() < 1e-6 * scale**2 / box


def test_two_crossed_waves_match_the_analytic_2lpt_displacement():
    # delta = A cos(k1.q) + B cos(k2.q). The source
    # mu2 = sum_{i<j} phi_ii phi_jj - phi_ij^2 = A B (1 - mu^2) cos(k1.q) cos(k2.q),
    # mu = k1.k2 / |k1||k2| (off-diagonal phi_ij included), so
    # psi2 = grad phi2 = A B (1 - mu^2)/2 [k+ sin(k+.q)/k+^2 + k- sin(k-.q)/k-^2].
    n, box, amp_a, amp_b = 16, 40.0, 0.3, 0.2
    k1 = 2 * np.pi / box * np.array([1.0, 2.0, 0.0])
    k2 = 2 * np.pi / box * np.array([0.0, 1.0, -2.0])
    qx, qy, qz = _lattice(n, box)

    def phase(k):
        return k[0] * qx + k[1] * qy + k[2] * qz

    delta = amp_a * np.cos(phase(k1)) + amp_b * np.cos(phase(k2))
    _, psi2 = lpt_displacements(delta, box)
    mu2 = k1.dot(k2) ** 2 / (k1.dot(k1) * k2.dot(k2))
    coeff = amp_a * amp_b * (1 - mu2) / 2
    expected = np.zeros((n, n, n, 3))
    for k in (k1 + k2, k1 - k2):
        expected += coeff * np.sin(phase(k))[..., None] * k / k.dot(k)
    scale = np.abs(expected).max()
    assert scale > 0.01  # the test is not vacuous
    np.testing.assert_allclose(psi2.reshape(n, n, n, 3), expected, atol=2e-6 * scale)
    # Zel'dovich order only: psi2 is returned as zeros.
    _, zeros = lpt_displacements(delta, box, lpt_order=1)
    assert not zeros.any()


def test_2lpt_of_a_random_field_matches_a_float64_twin():
    # Independent implementation: full complex numpy FFTs in float64, the
    # Hessian phi1_ij = k_i k_j delta_k / k^2, source, phi2, gradient, with the
    # same modes dropped (k = 0, Nyquist planes). float32 rounding in the code
    # under test (accumulated over ~10 operations of ~6e-8 each) bounds the
    # difference at ~1e-6 of each value plus ~1e-6 of the rms.
    n, box = 16, 48.0
    delta = linear_field(n, box, PAPER_HIGH, 21)
    psi1, psi2 = lpt_displacements(delta, box)
    k, kk, kept = _mode_grid(n, box)
    kvec = np.meshgrid(k, k, k, indexing="ij")
    inv_k2 = np.where(kept, 1.0 / np.where(kk > 0, kk, 1.0) ** 2, 0.0)
    delta_k = np.fft.fftn(delta) * kept

    def hessian(i, j):
        return np.fft.ifftn(kvec[i] * kvec[j] * inv_k2 * delta_k).real

    h = [[hessian(i, j) for j in range(3)] for i in range(3)]
    source = sum(h[i][i] * h[j][j] - h[i][j] ** 2 for i in range(3) for j in range(i + 1, 3))
    phi2_k = -np.fft.fftn(source) * inv_k2
    for axis in range(3):
        twin1 = np.fft.ifftn(1j * kvec[axis] * inv_k2 * delta_k).real.reshape(-1)
        twin2 = np.fft.ifftn(1j * kvec[axis] * phi2_k).real.reshape(-1)
        np.testing.assert_allclose(psi1[:, axis], twin1, rtol=2e-6, atol=2e-6 * twin1.std())
        np.testing.assert_allclose(psi2[:, axis], twin2, rtol=2e-6, atol=2e-6 * twin2.std())


def test_2lpt_gives_spherical_collapse_at_second_order():
    # At the centre of a cubic-symmetric overdensity phi1_ij = (delta_c / 3) I,
    # so the Lagrangian density 1/det(I + D grad psi1 + D2 grad psi2) - 1 must be
    # D delta_c + (17/21) D^2 delta_c^2 + O(D^3) in Einstein-de Sitter (spherical
    # collapse; Bernardeau et al. 2002, Phys. Rep. 367, 1, sec. 2.4.2). The
    # opposite sign convention of psi2 or D2 would give 11/21. The Jacobian is
    # taken from the code's displacements by spectral differentiation; the O(D)
    # correction is removed by Richardson extrapolation from D = 1e-3, 2e-3.
    n, box, width = 32, 32.0, 3.0
    q = (np.arange(n) + 0.5) * box / n
    qx, qy, qz = _lattice(n, box)
    centre = q[n // 2]
    delta = np.exp(-((qx - centre) ** 2 + (qy - centre) ** 2 + (qz - centre) ** 2) / width**2 / 2)
    psi1, psi2 = lpt_displacements(delta - delta.mean(), box)

    def jacobian_at_centre(psi):
        grid = psi.astype(np.float64).reshape(n, n, n, 3)
        return np.array(
            [
                [_fourier_gradient(grid[..., i], box, j)[n // 2, n // 2, n // 2] for j in range(3)]
                for i in range(3)
            ]
        )

    grad1, grad2 = jacobian_at_centre(psi1), jacobian_at_centre(psi2)
    delta_c = -np.trace(grad1)
    np.testing.assert_allclose(grad1, -delta_c / 3 * np.eye(3), atol=1e-6)

    def second_order_coefficient(d):
        jac = np.eye(3) + d * grad1 + PAPER_HIGH.growth2(d) * grad2
        return (1 / np.linalg.det(jac) - 1 - d * delta_c) / (d * delta_c) ** 2

    extrapolated = 2 * second_order_coefficient(1e-3) - second_order_coefficient(2e-3)
    assert extrapolated == pytest.approx(17 / 21, abs=2e-4)


@pytest.mark.parametrize("cosmo", [PAPER_HIGH, PAPER_LOW], ids=["high", "low"])
def test_positions_velocities_consistent(cosmo):
    # v = a dx/dt = a^2 H dx/da: compare with a central difference of the
    # positions in a (relative step 1e-3: truncation ~1e-6; float32 rounding of
    # the displacements ~1e-7 / 1e-3 = 1e-4 of the rms velocity).
    n, box, a = 16, 64.0, 0.1
    ic = initial_conditions(n, box, cosmo, 5, a)
    step = 1e-3 * a
    dx = ic.displacement_at(a + step).astype(np.float64) - ic.displacement_at(a - step)
    v_fd = a**2 * cosmo.hubble(a) * dx / (2 * step)
    v = ic.velocity
    assert np.abs(v - v_fd).max() < 1e-3 * v.std()
    # Positions: lattice + displacement, wrapped into [0, box).
    pos = ic.position
    assert pos.dtype == np.float32 and pos.min() >= 0 and pos.max() < box
    qx, qy, qz = _lattice(n, box)
    q = np.stack([qx, qy, qz], axis=-1).reshape(-1, 3)
    wrapped = (pos - q - ic.displacement + box / 2) % box - box / 2
    assert np.abs(wrapped).max() < 1e-4
    assert np.array_equal(ic.id, np.arange(n**3, dtype=np.uint64))
    # 2LPT part enters with D2 < 0.
    d1, d2 = cosmo.growth(a), cosmo.growth2(a)
    assert d2 < 0
    np.testing.assert_allclose(ic.displacement, d1 * ic.psi1 + d2 * ic.psi2, rtol=1e-5, atol=1e-6)


def test_unperturbed_lattice_sits_on_cell_centres():
    n, box = 8, 20.0
    zeros = np.zeros((n**3, 3), dtype=np.float32)
    ic = InitialConditions(
        n_side=n,
        box_size=box,
        a_start=0.1,
        cosmology=PAPER_HIGH,
        lpt_order=2,
        delta_linear=np.zeros((n, n, n), np.float32),
        psi1=zeros,
        psi2=zeros,
    )
    pos = ic.position
    assert np.array_equal(pos.reshape(n, n, n, 3)[1, 2, 3], (np.array([1, 2, 3]) + 0.5) * box / n)
    # id i*n^2 + j*n + k sits in CIC cell (i, j, k): painting gives exactly one per cell.
    assert np.array_equal(_cic.paint(pos, n, box), np.ones((n, n, n)))


def test_wrap_never_returns_box_size():
    # A position rounding up to box_size in float32 is wrapped to 0.
    n, box = 2, 10.0
    psi = np.zeros((n**3, 3), dtype=np.float32)
    psi[0, 0] = -2.5 - 1e-9  # q = 2.5: x = -1e-9 -> box - 1e-9 -> rounds to 10.0
    ic = InitialConditions(n, box, 1.0, PAPER_HIGH, 1, np.zeros((n, n, n), np.float32), psi, psi)
    assert 0 <= ic.position.min() and ic.position.max() < box


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"n_side": 0}, "n_side"),
        ({"n_side": 3.5}, "n_side"),
        ({"box_size": -1.0}, "box_size"),
        ({"box_size": "big"}, "box_size"),
        ({"seed": -1}, "seed"),
        ({"a_start": 0.0}, "a_start"),
        ({"a_start": 1.5}, "a_start"),
        ({"lpt_order": 3}, "lpt_order"),
    ],
)
def test_bad_arguments(kwargs, message):
    args = {"n_side": 4, "box_size": 10.0, "seed": 0, "a_start": 0.1, "lpt_order": 2}
    args.update(kwargs)
    with pytest.raises(BullseyeError, match=message):
        initial_conditions(cosmology=PAPER_HIGH, **args)


def test_odd_grid_has_no_nyquist_and_works():
    ic = initial_conditions(9, 30.0, PAPER_LOW, 2, 0.05)
    assert ic.psi1.shape == (729, 3) and np.isfinite(ic.psi2).all()
    psi = ic.psi1.astype(np.float64).reshape(9, 9, 9, 3)
    div = sum(_fourier_gradient(psi[..., d], 30.0, d) for d in range(3))
    assert np.abs(div + ic.delta_linear).max() < 2e-5 * ic.delta_linear.std()


@pytest.mark.parametrize("n", [6, 7])
def test_amplitude_kernel_equals_its_numpy_twin(n):
    # The fused kernel of linear_field_k against the slab-by-slab numpy form of
    # the same rule: F_k *= A(|k|^2) on kept modes, * 0 on k = 0 and the Nyquist planes.
    rng = np.random.default_rng(n)
    field_k = rng.standard_normal((n, n, n // 2 + 1)) + 1j * rng.standard_normal((n, n, n // 2 + 1))
    field_k = field_k.astype(np.complex64)
    sq_full, sq_half = ic._mode_integers(n)
    amplitude = rng.uniform(0.5, 2.0, 3 * (n // 2) ** 2 + 1).astype(np.float32)
    amplitude[0] = 0.0
    keep_full, keep_half = ic._kept_modes(n)
    expected = field_k.copy()
    for i in range(n):
        m = sq_full[i] + sq_full[:, None] + sq_half[None, :]
        mask = keep_full[i] & keep_full[:, None] & keep_half[None, :]
        expected[i] *= np.where(mask, amplitude[m], np.float32(0.0))
    ic._apply_amplitude(field_k, sq_full, sq_half, amplitude, keep_full, keep_half)
    assert np.array_equal(field_k, expected)
