"""The HOD against its analytic expectations: the mean occupation per mass bin over many
draws, the number density against the sum over the catalogue, the satellites' velocity
dispersion against alpha_s sigma_vir and their radii against NFW, the assembly-bias split,
the same galaxies for the same seed at any thread count, and one-line errors.

Statistical tolerances are 5 standard errors of the quantity compared (a false alarm
about once in 3 million runs per comparison), each derived where it is used."""

import numba
import numpy as np
import pytest
from scipy.special import erf
from scipy.stats import kstest

from bullseye import BullseyeError
from bullseye.sim.snapshot import Snapshot
from bullseye.tracers import (
    HaloCatalog,
    HODParameters,
    find_halos,
    halo_environment,
    mean_occupation,
    populate,
    solve_log_m_min,
)
from bullseye.tracers.hod import expected_number_density
from bullseye.tracers.profiles import concentration, r200m, sigma_vir

OMEGA_M = 0.3
PARAMS = HODParameters(log_m_min=12.5, sigma_log_m=0.4, log_m0=12.3, log_m1=13.3, alpha=1.1)


def _catalogue(mass, box=200.0, spacing=None):
    """Halos of the given masses (Msun/h) on a lattice (spacing Mpc/h, default the widest
    that fits), at rest."""
    mass = np.asarray(mass, dtype=np.float64)
    side = int(np.ceil(len(mass) ** (1 / 3)))
    spacing = spacing or box / side
    grid = (np.indices((side,) * 3).reshape(3, -1).T[: len(mass)] + 0.5) * spacing
    n = len(mass)
    return HaloCatalog(
        position=grid % box,
        velocity=np.zeros((n, 3)),
        mass=mass,
        n_members=np.full(n, 100),
        velocity_dispersion=np.zeros(n),
        radius=r200m(mass, OMEGA_M),
        box_size=box,
        attrs={"omega_m": OMEGA_M, "scale_factor": 1.0, "linking_length": 0.2},
    )


def _host(galaxies, halos):
    """Each galaxy's nearest halo (the lattice is far wider than any R_200m)."""
    spacing = halos.box_size / np.ceil(halos.n_halos ** (1 / 3))
    side = int(round(halos.box_size / spacing))
    index = np.floor(galaxies.position / spacing).astype(int) % side
    return (index[:, 0] * side + index[:, 1]) * side + index[:, 2]


def test_the_mean_occupation_is_zhengs():
    mass = np.logspace(11, 15.5, 50)
    centrals, satellites = mean_occupation(mass, PARAMS)
    x = (np.log10(mass) - 12.5) / 0.4
    np.testing.assert_allclose(centrals, 0.5 * (1 + erf(x)), rtol=1e-14)
    excess = np.clip(mass - 10**12.3, 0, None)
    np.testing.assert_allclose(satellites, (excess / 10**13.3) ** 1.1, rtol=1e-12)
    assert mean_occupation(10**12.5, PARAMS)[0] == pytest.approx(0.5)
    assert mean_occupation(np.array([1e12]), PARAMS)[1][0] == 0  # below M_0


@pytest.mark.parametrize("log_m", [12.0, 12.5, 13.0, 14.0])
def test_the_mean_occupation_per_mass_bin_over_many_draws(log_m):
    rng = np.random.default_rng(int(log_m * 10))
    mass = 10 ** rng.uniform(log_m - 0.1, log_m + 0.1, 1000)  # one 0.2 dex bin
    halos = _catalogue(mass)
    draws = 30
    centrals = satellites = 0
    for seed in range(draws):
        galaxies = populate(halos, PARAMS, seed)
        centrals += galaxies.provenance["n_centrals"]
        satellites += galaxies.provenance["n_satellites"]
    mean_cen, mean_sat = mean_occupation(mass, PARAMS)
    trials = draws * len(mass)
    # centrals: a sum of Bernoulli draws, variance sum p (1 - p); satellites: Poisson
    cen_error = np.sqrt(draws * np.sum(mean_cen * (1 - mean_cen)))
    assert abs(centrals - draws * mean_cen.sum()) < 5 * cen_error + 1e-9
    sat_error = np.sqrt(draws * mean_sat.sum())
    assert abs(satellites - draws * mean_sat.sum()) < 5 * sat_error + 1e-9
    assert trials == draws * halos.n_halos


def test_satellites_are_poisson_per_halo():
    halos = _catalogue(np.full(1000, 10**13.6))
    counts = np.concatenate(
        [
            np.bincount(_host(g, halos)[g.provenance["n_centrals"] :], minlength=1000)
            for g in (populate(halos, PARAMS, seed) for seed in range(10))
        ]
    )
    mean = mean_occupation(10**13.6, PARAMS)[1]
    # the index of dispersion var / mean of 10^4 Poisson counts is 1 +- sqrt(2 / 10^4)
    assert counts.var(ddof=1) / counts.mean() == pytest.approx(1.0, abs=5 * np.sqrt(2 / 1e4))
    assert counts.mean() == pytest.approx(mean, abs=5 * np.sqrt(mean / 1e4))


def test_the_number_density_is_the_sum_over_the_catalogue():
    rng = np.random.default_rng(3)
    halos = _catalogue(10 ** rng.uniform(12, 14.5, 4000))
    centrals, satellites = mean_occupation(halos.mass, PARAMS)
    volume = halos.box_size**3
    expected = (centrals.sum() + satellites.sum()) / volume
    assert expected_number_density(halos, PARAMS) == pytest.approx(expected, rel=1e-12)
    densities = [populate(halos, PARAMS, seed).number_density for seed in range(20)]
    variance = np.sum(centrals * (1 - centrals) + satellites) / volume**2
    assert np.mean(densities) == pytest.approx(expected, abs=5 * np.sqrt(variance / 20))


def test_log_m_min_is_solved_for_the_number_density():
    rng = np.random.default_rng(4)
    halos = _catalogue(10 ** rng.uniform(12, 14, 4000))
    params = HODParameters(**{**PARAMS.as_dict(), "log_m1": 14.0})
    target = 2e-4
    log_m_min = solve_log_m_min(halos, params, target)
    solved = HODParameters(**{**params.as_dict(), "log_m_min": log_m_min})
    assert expected_number_density(halos, solved) == pytest.approx(target, rel=1e-8)
    _, satellites = mean_occupation(halos.mass, params)
    floor, ceiling = np.array([satellites.sum(), satellites.sum() + 4000]) / 200.0**3
    assert floor < target < ceiling
    # below the satellites alone, or above every halo with a central
    for impossible in (0.5 * floor, 2 * ceiling):
        with pytest.raises(BullseyeError, match="no log M_min gives") as info:
            solve_log_m_min(halos, params, impossible)
        assert "\n" not in str(info.value)


def test_satellite_and_central_velocities_scatter_by_the_velocity_bias():
    mass = 10**14.0
    halos = _catalogue(np.full(500, mass))
    params = HODParameters(12.5, 0.4, 12.3, 12.8, 1.0, alpha_c=0.3, alpha_s=0.7)
    galaxies = [populate(halos, params, seed) for seed in range(4)]
    n_cen = [g.provenance["n_centrals"] for g in galaxies]
    centrals = np.concatenate([g.velocity[:n] for g, n in zip(galaxies, n_cen, strict=True)])
    satellites = np.concatenate([g.velocity[n:] for g, n in zip(galaxies, n_cen, strict=True)])
    sigma = sigma_vir(mass, OMEGA_M)
    for velocity, bias in ((centrals, 0.3), (satellites, 0.7)):
        n = velocity.size
        # a Gaussian's sample rms has relative standard error 1 / sqrt(2 n)
        rms = np.sqrt(np.mean(velocity.astype(np.float64) ** 2))
        assert rms == pytest.approx(bias * sigma, rel=5 / np.sqrt(2 * n))
        assert abs(velocity.mean()) < 5 * bias * sigma / np.sqrt(n)


def test_satellite_radii_follow_nfw_and_wrap_periodically():
    mass = 10**14.5
    box = 50.0
    corner = HaloCatalog(
        position=np.array([[0.05, 49.9, 0.0]]),
        velocity=np.zeros((1, 3)),
        mass=np.array([mass]),
        n_members=np.array([1000]),
        velocity_dispersion=np.zeros(1),
        radius=r200m(np.array([mass]), OMEGA_M),
        box_size=box,
        attrs={"omega_m": OMEGA_M, "scale_factor": 1.0},
    )
    params = HODParameters(12.5, 0.4, 12.0, 11.5, 1.0)  # about 1000 satellites a draw
    offsets = []
    for seed in range(5):
        galaxies = populate(corner, params, seed)
        assert np.all((galaxies.position >= 0) & (galaxies.position < box))
        d = galaxies.position[galaxies.provenance["n_centrals"] :] - corner.position[0]
        offsets.append(d - box * np.round(d / box))
    offset = np.concatenate(offsets)
    r = np.linalg.norm(offset, axis=1)
    big_r, c = corner.radius[0], concentration(mass)

    def nfw_cdf(radius):  # written out here, independently of bullseye.tracers.profiles
        x = np.clip(radius / big_r, 0, 1) * c
        return (np.log1p(x) - x / (1 + x)) / (np.log1p(c) - c / (1 + c))

    # float32 positions move radii by < 1e-5 Mpc/h, far below the CDF's resolution here
    assert kstest(r, nfw_cdf).pvalue > 1e-4
    assert r.max() <= big_r * (1 + 1e-5)
    # isotropic: each component of the mean direction is 0 +- 1 / sqrt(3 n)
    direction = offset / r[:, None]
    assert np.all(np.abs(direction.mean(axis=0)) < 5 / np.sqrt(3 * len(r)))


def test_assembly_bias_moves_the_occupation_between_environment_halves():
    halos = _catalogue(np.full(1000, 10**13.6))
    environment = np.random.default_rng(5).standard_normal(1000)
    upper = environment > np.median(environment)
    params = HODParameters(13.6, 0.4, 12.3, 13.3, 1.1, a_cen=0.6, a_sat=1.0)
    counts = np.zeros(1000)
    n_centrals = np.zeros(1000)
    for seed in range(10):
        galaxies = populate(halos, params, seed, environment=environment)
        host = _host(galaxies, halos)
        n_cen = galaxies.provenance["n_centrals"]
        n_centrals += np.bincount(host[:n_cen], minlength=1000)
        counts += np.bincount(host[n_cen:], minlength=1000)
    # A_sat = 1: the lower half has no satellites at all, the upper half twice the mean
    assert counts[~upper].sum() == 0
    mean_sat = mean_occupation(10**13.6, PARAMS)[1]
    assert counts[upper].mean() / 10 == pytest.approx(
        2 * mean_sat, abs=5 * np.sqrt(2 * mean_sat / 5000)
    )
    # A_cen = 0.6 at <N_cen> = 1/2: 0.8 above the median, 0.2 below (binomial errors)
    for half, p in ((upper, 0.8), (~upper, 0.2)):
        trials = 10 * half.sum()
        assert n_centrals[half].sum() / trials == pytest.approx(
            p, abs=5 * np.sqrt(p * (1 - p) / trials)
        )
    with pytest.raises(BullseyeError, match="needs the environment"):
        populate(halos, params, 0)


def _clustered_snapshot():
    rng = np.random.default_rng(8)
    box = 40.0
    centres = rng.uniform(0, box, (40, 3))
    sizes = rng.integers(20, 300, len(centres))
    clumps = [c + 0.05 * rng.standard_normal((m, 3)) for c, m in zip(centres, sizes, strict=True)]
    position = np.concatenate([*clumps, rng.uniform(0, box, (20000, 3))]) % box
    n = len(position)
    return Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=OMEGA_M,
        omega_lambda=0.7,
        h=0.7,
        position=position.astype(np.float32),
        velocity=(300 * rng.standard_normal((n, 3))).astype(np.float32),
        id=np.arange(n, dtype=np.uint64),
    )


@pytest.mark.parametrize("threads", sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}))
def test_the_same_seed_gives_the_same_galaxies_at_any_thread_count(threads):
    snapshot = _clustered_snapshot()
    params = HODParameters(12.0, 0.3, 11.5, 12.5, 1.0, alpha_c=0.2, a_cen=0.5, a_sat=0.5)

    def draw():
        halos = find_halos(snapshot)
        environment = halo_environment(snapshot, halos, radius=3.0)
        return populate(halos, params, 42, environment=environment)

    reference = draw()
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        galaxies = draw()
    finally:
        numba.set_num_threads(before)
    assert reference.n_tracers > 100
    np.testing.assert_array_equal(galaxies.position, reference.position)
    np.testing.assert_array_equal(galaxies.velocity, reference.velocity)
    assert galaxies.provenance == reference.provenance
    assert galaxies.provenance["kind"] == "hod" and galaxies.provenance["seed"] == 42
    other = populate(find_halos(snapshot), params, 43, environment=np.zeros(40))
    assert not np.array_equal(other.position, reference.position)  # another seed: others


def test_the_environment_of_a_point_mass_is_its_gaussian():
    box, n_side, radius = 32.0, 32, 2.0
    lattice = (np.indices((n_side,) * 3).reshape(3, -1).T + 0.5) * (box / n_side)
    clump = np.full((2000, 3), 16.0) + 1e-4 * np.random.default_rng(2).standard_normal((2000, 3))
    position = np.concatenate([lattice, clump])
    snapshot = Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=OMEGA_M,
        omega_lambda=0.7,
        h=0.7,
        position=position.astype(np.float32),
        velocity=np.zeros_like(position, np.float32),
        id=np.arange(len(position), dtype=np.uint64),
    )
    halos = _catalogue([1e14, 1e14], box=box)
    halos = HaloCatalog(
        **{**halos.__dict__, "position": np.array([[16.0, 16.0, 16.0], [0.5, 0.5, 0.5]])}
    )
    delta = halo_environment(snapshot, halos, radius=radius, n_mesh=128)
    n_bar = len(position) / box**3
    # the clump's mass, Gaussian-smoothed (the lattice is uniform: delta = -2000 / N beside);
    # the CIC window (cell 0.25 Mpc/h) widens sigma^2 by cell^2 / 6 per axis: < 1% here
    peak = 2000 / n_bar / (2 * np.pi * radius**2) ** 1.5 - 2000 / len(position)
    assert delta[0] == pytest.approx(peak, rel=0.02)
    assert delta[1] == pytest.approx(-2000 / len(position), abs=1e-6)


def test_bad_hod_input_is_one_line():
    for kwargs, match in (
        ({"sigma_log_m": 0.0}, "sigma_log_m"),
        ({"alpha": -1.0}, "alpha"),
        ({"a_cen": 1.5}, "a_cen"),
        ({"log_m1": float("nan")}, "log_m1"),
        ({"log_m0": "x"}, "log_m0"),
    ):
        with pytest.raises(BullseyeError, match=match) as info:
            HODParameters(**{**PARAMS.as_dict(), **kwargs})
        assert "\n" not in str(info.value)
    halos = _catalogue([1e13])
    with pytest.raises(BullseyeError, match="rng"):
        populate(halos, PARAMS, "seed")
    with pytest.raises(BullseyeError, match="one finite value per halo"):
        populate(halos, HODParameters(**{**PARAMS.as_dict(), "a_sat": 0.5}), 0, np.zeros(3))
    with pytest.raises(BullseyeError, match="positive"):
        solve_log_m_min(halos, PARAMS, -1.0)
