"""P0 and P2 of a survey catalogue against randoms, local line of sight
(bullseye.survey.multipoles): a Poisson null, a Kaiser field seen from far away against its
exact mode-sum expectation, a nearby observer with a radial distortion (local against fixed
line of sight, and a rotation of the whole survey), and bad input."""

import functools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bullseye import BullseyeError
from bullseye._fft import irfftn, rfftn, wavenumbers
from bullseye.survey.catalog import SurveyCatalog
from bullseye.survey.footprint import Footprint
from bullseye.survey.multipoles import catalog_multipoles, survey_multipoles
from bullseye.survey.sky import radec_from_cartesian


#: The Gaussian field's spectrum: a power law with a Gaussian cut-off, (Mpc/h)^3, k in h/Mpc;
#: the cut-off keeps the density contrast of a 2.5 Mpc/h cell at rms 0.3, so that 1 + delta
#: is negative in 1e-3 of the cells (set to 0 there: P is lowered by about that fraction).
def _power(k):
    with np.errstate(divide="ignore"):
        return np.where(k > 0, 1000.0 * (k / 0.1) ** -1.5 * np.exp(-((k / 0.2) ** 2)), 0.0)


BETA = 0.5
BOX = 320.0
N_GRID = 128
DENSITY = 3e-3


def _kaiser_ratio(beta):
    """P2 / P0 of the linear Kaiser (1987) spectrum."""
    return (4 / 3 * beta + 4 / 7 * beta**2) / (1 + 2 / 3 * beta + 1 / 5 * beta**2)


@functools.lru_cache(maxsize=2)
def _gaussian_field(seed, beta=0.0):
    """delta(x) on the N_GRID^3 grid of BOX (Mpc/h) with spectrum (1 + beta mu_z^2)^2 P(k),
    and its Zel'dovich displacement Psi_k = i k delta_k / k^2 (Mpc/h) of the real-space
    field; mode amplitudes exact (|delta_k|^2 = N^2 P / V), phases random."""
    rng = np.random.default_rng(seed)
    n = N_GRID
    noise_k = rfftn(rng.standard_normal((n, n, n)))
    noise_k /= np.abs(noise_k) + 1e-300  # unit modulus: a fixed-amplitude field
    k = [wavenumbers(n, BOX)[:, None, None], wavenumbers(n, BOX)[None, :, None]]
    k.append(wavenumbers(n, BOX, real=True)[None, None, :])
    k2 = k[0] ** 2 + k[1] ** 2 + k[2] ** 2
    delta_k = noise_k * np.sqrt(_power(np.sqrt(k2)) * n**6 / BOX**3)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu2 = np.where(k2 > 0, k[2] ** 2 / k2, 0.0)
        psi = [irfftn(1j * ki / np.where(k2 > 0, k2, 1.0) * delta_k, (n, n, n)) for ki in k]
    return irfftn(delta_k * (1 + beta * mu2), (n, n, n)), psi


def _poisson_galaxies(delta, seed):
    """Galaxies Poisson-sampled from DENSITY (1 + delta), uniform within each grid cell:
    positions (Mpc/h, box frame) and their cells' flat index."""
    rng = np.random.default_rng(seed)
    cell = BOX / N_GRID
    counts = rng.poisson(DENSITY * cell**3 * np.maximum(1 + delta, 0.0)).ravel()
    index = np.repeat(np.arange(counts.size), counts)
    corner = np.stack(np.unravel_index(index, delta.shape), axis=1) * cell
    return corner + cell * rng.random(corner.shape), index


def _mesh_modes(n_mesh):
    """|k|, mu_z^2 and independent-mode weight of the rfft modes of an n_mesh^3 mesh of BOX,
    and the window T(k) = prod sinc^2(k_i h / 2) of galaxies uniform in the grid's cells."""
    k = [wavenumbers(n_mesh, BOX)[:, None, None], wavenumbers(n_mesh, BOX)[None, :, None]]
    k.append(wavenumbers(n_mesh, BOX, real=True)[None, None, :])
    k2 = k[0] ** 2 + k[1] ** 2 + k[2] ** 2
    weight = np.ones(k2.shape)
    weight[:, :, [0, -1]] = 0.5  # k and -k both stored
    h = BOX / N_GRID
    window = 1.0
    for ki in k:
        window = window * np.sinc(ki * h / 2 / np.pi) ** 2
    with np.errstate(invalid="ignore"):
        mu2 = k[2] ** 2 / k2
    return np.sqrt(k2), mu2, weight, window


def test_poisson_catalogue_has_no_power():
    """Unclustered galaxies in a spherical shell: P0 (after the shot noise) and P2 within the
    Gaussian error S sqrt(V_mesh / (V_shell N_modes)) of zero in every bin up to Nyquist."""
    rng = np.random.default_rng(3)
    near, far, n = 20.0, 200.0, 1e-3
    volume = 4 / 3 * np.pi * (far**3 - near**3)
    galaxies = Footprint().random_positions(rng.poisson(n * volume), far, rng, near)
    randoms = Footprint().random_positions(10 * len(galaxies), far, rng, near)
    edges = np.arange(0.01, 0.6, 0.04)
    for interlacing in (True, False):
        poles = survey_multipoles(
            galaxies, randoms, n, n, n_mesh=64, k_edges=edges, interlacing=interlacing
        )
        alpha = len(galaxies) / len(randoms)
        assert poles.shot_noise == pytest.approx((1 + alpha) / n, rel=1e-12)
        # the error from mode counts alone, independent of the estimator's own
        sigma = poles.shot_noise * np.sqrt(poles.box_size**3 / (volume * poles.n_modes))
        z0, z2 = poles.p0 / sigma, poles.p2 / (np.sqrt(5) * sigma)
        assert np.all(np.abs(z0) < 3.5) and np.all(np.abs(z2) < 3.5)
        assert abs(z0.mean()) < 3 / np.sqrt(len(z0)) and abs(z2.mean()) < 3 / np.sqrt(len(z2))
        assert np.sqrt(np.mean(z0**2)) < 1.5 and np.sqrt(np.mean(z2**2)) < 1.5


def test_fft_estimator_against_direct_sums():
    """The FFT estimator (CIC, window divided out, interlaced, x_hat of the cells) against its
    brute-force twin: F_l(k) = sum_p w_p L_l(k_hat . x_hat_p) e^{-i k.x_p} summed directly
    over every point at every mesh mode of the low bins, each point's own line of sight,
    for a clustered cap seen from nearby. Agreement: P0 to 1e-3 (the residual aliases of
    interlaced CIC at k H / 2 < 0.2), P2 to 5e-3 of P0 (x_hat of a cell, not of the galaxy:
    an angle of up to H / 2r, H = 4.7 Mpc/h, r >= 40 Mpc/h)."""
    delta, _ = _gaussian_field(5)
    x = _poisson_galaxies(delta, 6)[0] - BOX / 2
    r = np.linalg.norm(x, axis=1)
    galaxies = x[(r > 40) & (r < 150) & (x[:, 2] > np.sin(np.radians(20)) * r)]
    rng = np.random.default_rng(8)
    randoms = Footprint(dec_min=20.0).random_positions(5 * len(galaxies), 150.0, rng, 40.0)
    edges = np.array([0.015, 0.035, 0.055, 0.075])
    poles = survey_multipoles(galaxies, randoms, DENSITY, DENSITY, n_mesh=64, k_edges=edges)

    points = np.concatenate([galaxies, randoms])
    weight = 1.0 / (1.0 + DENSITY * 1e4)  # the default P_FKP, one density: one weight
    alpha = len(galaxies) / len(randoms)
    w = np.concatenate([np.full(len(galaxies), weight), np.full(len(randoms), -alpha * weight)])
    norm = alpha * len(randoms) * DENSITY * weight**2
    assert poles.normalisation == pytest.approx(norm, rel=1e-12)
    hat = points / np.linalg.norm(points, axis=1)[:, None]
    m = np.arange(-5, 6)
    k = (
        np.stack(np.meshgrid(m, m, m, indexing="ij"), -1).reshape(-1, 3)
        * 2
        * np.pi
        / poles.box_size
    )
    for b in range(len(edges) - 1):
        modes = k[
            (np.linalg.norm(k, axis=1) >= edges[b]) & (np.linalg.norm(k, axis=1) < edges[b + 1])
        ]
        assert len(modes) == 2 * poles.n_modes[b]  # k and -k: one independent mode
        p0 = p2 = 0.0
        for kv in modes:
            phase = np.exp(-1j * (points @ kv))
            legendre = 1.5 * (hat @ kv / np.linalg.norm(kv)) ** 2 - 0.5
            f0, f2 = np.sum(w * phase), np.sum(w * legendre * phase)
            p0 += (abs(f0) ** 2 - np.sum(w**2)) / norm
            p2 += 5 * ((f2 * np.conj(f0)).real - np.sum(w**2 * legendre)) / norm
        p0, p2 = p0 / len(modes), p2 / len(modes)
        assert poles.p0[b] == pytest.approx(p0, rel=1e-3)
        assert abs(poles.p2[b] - p2) < 5e-3 * p0


def test_kaiser_field_seen_from_far_away():
    """A Gaussian field with the Kaiser distortion (1 + beta mu^2)^2 along z, Poisson galaxies
    filling the periodic box, uniform randoms, the observer 1e5 Mpc/h away along -z (local
    lines of sight within 1.6e-3 rad of z) and the mesh the box itself (a trivial window):
    P0, P2 and P4 against their exact expectation, the mode sum of (2l + 1) L_l(mu)
    (1 + beta mu^2)^2 P(k) T(k) over each bin's modes (T the window of galaxies uniform in
    the field's cells), chi^2 with the Gaussian variance of each mode; the mode-weighted
    P2 / P0 against the Kaiser ratio; and the local-LOS estimator equal to the fixed-axis one
    to 1e-2 sigma."""
    delta, _ = _gaussian_field(5, BETA)
    positions, _ = _poisson_galaxies(delta, 6)
    randoms = np.random.default_rng(7).random((5 * len(positions), 3)) * BOX
    observer = np.array([BOX / 2, BOX / 2, -1e5])
    edges = np.arange(0.01, 0.26, 0.02)
    options = dict(n_mesh=64, box_size=BOX, box_origin=-observer, k_edges=edges, fkp_power=0)
    options.update(hexadecapole=True)
    local = survey_multipoles(positions - observer, randoms - observer, DENSITY, DENSITY, **options)
    fixed = survey_multipoles(
        positions - observer,
        randoms - observer,
        DENSITY,
        DENSITY,
        line_of_sight=[0, 0, 1],
        **options,
    )

    k, mu2, weight, window = _mesh_modes(64)
    spectrum = _power(k) * (1 + BETA * mu2) ** 2 * window
    which = np.digitize(k, edges) - 1
    legendres = {0: np.ones_like(k), 2: 1.5 * mu2 - 0.5, 4: (35 * mu2**2 - 30 * mu2 + 3) / 8}
    for ell in (0, 2, 4):
        legendre = legendres[ell]
        measured, reference = getattr(local, f"p{ell}"), getattr(fixed, f"p{ell}")
        model, sigma = np.zeros(len(edges) - 1), np.zeros(len(edges) - 1)
        for b in range(len(edges) - 1):
            m = (which == b) & (k > 0)
            w = weight[m]
            model[b] = np.sum(w * (2 * ell + 1) * legendre[m] * spectrum[m]) / w.sum()
            total = spectrum[m] + local.shot_noise
            sigma[b] = np.sqrt(np.sum(w * ((2 * ell + 1) * legendre[m] * total) ** 2)) / w.sum()
        chi2 = np.sum(((measured - model) / sigma) ** 2)
        assert chi2 < 26.2  # 12 bins: p = 0.01
        assert np.all(np.abs(measured - reference) < 1e-2 * sigma)
    ratio = np.sum(local.n_modes * local.p2) / np.sum(local.n_modes * local.p0)
    ratio_error = np.sqrt(np.sum((local.n_modes * local.p2_error) ** 2)) / np.sum(
        local.n_modes * local.p0
    )
    assert abs(ratio - _kaiser_ratio(BETA)) < 3 * ratio_error


@functools.lru_cache(maxsize=1)
def _radial_survey(seed, far=155.0, near=10.0):
    """Galaxies of the Gaussian field seen from the box centre, in real space and with the
    linear radial distortion s = x + f (Psi . r_hat) r_hat (f = BETA, bias 1), each kept
    where it lies between ``near`` and ``far`` (Mpc/h), observer-frame positions."""
    delta, psi = _gaussian_field(seed)
    positions, cell = _poisson_galaxies(delta, seed + 1)
    x = positions - BOX / 2
    r = np.linalg.norm(x, axis=1)
    radial = sum(psi[i].ravel()[cell] * x[:, i] for i in range(3)) / r
    s = x + (BETA * radial / r)[:, None] * x
    rs = np.linalg.norm(s, axis=1)
    return x[(r > near) & (r < far)], s[(rs > near) & (rs < far)]


def _ratio(poles):
    """Mode-weighted P2 / P0 over the bins and its Gaussian error."""
    p0 = np.sum(poles.n_modes * poles.p0)
    return np.sum(poles.n_modes * poles.p2) / p0, np.sqrt(
        np.sum((poles.n_modes * poles.p2_error) ** 2)
    ) / p0


def test_local_line_of_sight_sees_a_radial_distortion():
    """A full sphere of 155 Mpc/h around a nearby observer, the same galaxies in real space
    and with the radial distortion. The sphere's window gives the local-LOS estimator a P2 of
    its own in real space (missing pairs along the line of sight near the edge; ~0.2 P0 here),
    the same fraction of P0 in redshift space: the difference of the two P2 / P0 is the
    distortion's, the Kaiser ratio 0.585 (within 0.1: wide-angle terms of order 1 / (k r)).
    Along a fixed axis the sphere's lines of sight average L2 to zero: the distortion adds
    nothing to P2 / P0 there (within 0.1)."""
    real, redshift = _radial_survey(5)
    rng = np.random.default_rng(7)
    randoms = Footprint().random_positions(10 * len(redshift), 155.0, rng, 10.0)
    options = dict(n_mesh=64, k_edges=np.arange(0.05, 0.26, 0.04), fkp_power=0)
    ratios = {}
    for name, z_axis in (("local", None), ("fixed", [0, 0, 1])):
        for space, galaxies in (("real", real), ("redshift", redshift)):
            poles = survey_multipoles(
                galaxies, randoms, DENSITY, DENSITY, line_of_sight=z_axis, **options
            )
            ratios[name, space] = _ratio(poles)
    local = ratios["local", "redshift"][0] - ratios["local", "real"][0]
    fixed = ratios["fixed", "redshift"][0] - ratios["fixed", "real"][0]
    assert abs(local - _kaiser_ratio(BETA)) < 0.1
    assert abs(fixed) < 0.1
    # alone, the local one detects the distortion beyond its cosmic-variance error
    value, error = ratios["local", "redshift"]
    assert value > 3 * error


def test_rotating_the_survey_leaves_the_local_multipoles():
    """A cap (Dec > 30 deg) of the radially distorted galaxies and its randoms, rotated about
    the observer. By 90 deg about x, which maps mesh axes onto mesh axes: the local-LOS P0
    and P2 are the same to rounding (1e-9 sigma). By a random rotation: they change by less
    than 0.5 sigma per bin (measured: 0.13 for P0, which has no line of sight, 0.22 for P2;
    the mesh's modes sample a rotated survey differently). The fixed-axis P2, which the
    cap's orientation sets, changes by more than 1 sigma rms (measured: 1.8 and 1.5)."""
    _, redshift = _radial_survey(5)
    galaxies = redshift[redshift[:, 2] > 0.5 * np.linalg.norm(redshift, axis=1)]
    rng = np.random.default_rng(7)
    randoms = Footprint(dec_min=30.0).random_positions(10 * len(galaxies), 155.0, rng, 10.0)
    options = dict(n_mesh=64, k_edges=np.arange(0.03, 0.26, 0.03))
    z_axis = [0, 0, 1]
    before = survey_multipoles(galaxies, randoms, DENSITY, DENSITY, **options)
    fixed_before = survey_multipoles(
        galaxies, randoms, DENSITY, DENSITY, line_of_sight=z_axis, **options
    )
    quarter, random = Rotation.from_euler("x", 90, degrees=True), Rotation.random(random_state=1)
    for rotation, tolerance in ((quarter, 1e-9), (random, 0.5)):
        turn = rotation.as_matrix().T
        after = survey_multipoles(galaxies @ turn, randoms @ turn, DENSITY, DENSITY, **options)
        fixed_after = survey_multipoles(
            galaxies @ turn, randoms @ turn, DENSITY, DENSITY, line_of_sight=z_axis, **options
        )
        change0 = (after.p0 - before.p0) / before.p0_error
        change2 = (after.p2 - before.p2) / before.p2_error
        change_fixed = (fixed_after.p2 - fixed_before.p2) / before.p2_error
        assert np.all(np.abs(change0) < tolerance) and np.all(np.abs(change2) < tolerance)
        assert np.sqrt(np.mean(change_fixed**2)) > 1.0


def _small_survey():
    rng = np.random.default_rng(0)
    return Footprint().random_positions(200, 100.0, rng, 10.0), Footprint().random_positions(
        2000, 100.0, rng, 10.0
    )


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(randoms=np.empty((0, 3))), "randoms: none given"),
        (dict(galaxies=np.empty((0, 3))), "galaxies: none given"),
        (dict(galaxy_density=0.0), "galaxy number density"),
        (dict(random_density=-1e-3), "random number density"),
        (dict(galaxy_density=np.full(3, 1e-3)), "one value per point"),
        (dict(galaxies=np.full((5, 3), np.nan)), "not finite"),
        (dict(galaxies=np.ones((5, 2))), "(N, 3)"),
        (dict(random_weight=-np.ones(2000)), "random weight"),
        (dict(fkp_power=-1.0), "fkp_power"),
        (dict(n_mesh=63), "n_mesh"),
        (dict(box_size=50.0), "does not hold"),
        (dict(k_edges=[0.1, 0.05]), "k_edges"),
        (dict(line_of_sight=[0, 0, 0]), "line_of_sight"),
    ],
)
def test_bad_input_is_one_line(change, message):
    galaxies, randoms = _small_survey()
    arguments = dict(galaxies=galaxies, randoms=randoms, galaxy_density=1e-3, random_density=1e-3)
    arguments.update(change)
    with pytest.raises(BullseyeError, match=message) as caught:
        survey_multipoles(n_mesh=arguments.pop("n_mesh", 16), **arguments)
    assert "\n" not in str(caught.value)


def test_catalog_multipoles_reads_n_of_r_from_the_catalogue():
    """A volume-limited Poisson catalogue in a cap: n(r) from the catalogue's own shells
    (shell_density) is its constant n to the Poisson error of the shells, so the
    normalisation and P0, P2 equal those of the true n to 2%, and P0 is still zero within
    its error."""
    rng = np.random.default_rng(4)
    cap, near, far, n = Footprint(dec_min=0.0), 10.0, 200.0, 1e-3
    volume = cap.solid_angle() * (far**3 - near**3) / 3
    position = cap.random_positions(rng.poisson(n * volume), far, rng, near)
    ra, dec, distance = radec_from_cartesian(position)
    weight = np.ones(len(ra))
    catalog = SurveyCatalog(ra, dec, np.zeros(len(ra)), distance, position, weight, 0.3)
    randoms = cap.random_positions(10 * len(ra), far, rng, near)
    options = dict(n_mesh=32, k_edges=np.arange(0.02, 0.3, 0.04))
    measured = catalog_multipoles(
        catalog, randoms, cap, max_distance=far, min_distance=near, **options
    )
    true = survey_multipoles(position, randoms, n, n, **options)
    assert measured.normalisation == pytest.approx(true.normalisation, rel=0.02)
    np.testing.assert_allclose(measured.p0, true.p0, atol=0.02 * true.p0_error.max())
    np.testing.assert_allclose(measured.p2, true.p2, atol=0.02 * true.p2_error.max())
    assert np.all(np.abs(measured.p0) < 3.5 * measured.p0_error)
