"""Galaxies in halos: the Zheng et al. (2007) occupation, with an assembly-bias option.

Mean occupation (Zheng et al. 2007, ApJ 667, 760, eqs. 2-3; masses Msun/h, log10):

    <N_cen(M)> = (1/2) [1 + erf((log M - log M_min) / sigma_logM)],
    <N_sat(M)> = ((M - M_0) / M_1)^alpha for M > M_0, else 0,

satellites independent of the central, as in Zheng et al. 2007 (halotools' ``Zheng07``
default). A halo has a central with probability <N_cen> and a Poisson number of
satellites of mean <N_sat>.

A PM run does not resolve a halo's inside (:mod:`bullseye.tracers.profiles`), so neither
do the galaxies use its member particles: the central sits at the halo's centre of mass
with the members' mean velocity plus alpha_c sigma_vir(M) N(0, 1) per component; a
satellite sits at an NFW radius (Duffy et al. 2008 concentration, truncated at R_200m) in
an isotropic direction around the centre (periodic wrap), with the halo's mean velocity
plus alpha_s sigma_vir(M) N(0, 1) per component.

Assembly bias (the decorated HOD of Hearin et al. 2016, MNRAS 460, 2552): at fixed mass
(bins of :data:`ENVIRONMENT_BIN_DEX` in log M), halos whose environment (the overdensity
around them, :func:`halo_environment`) lies above the bin's median get
<N_cen> + A_cen min(<N_cen>, 1 - <N_cen>) and <N_sat> (1 + A_sat), those below the median
<N_cen> - A_cen min(...) and <N_sat> (1 - A_sat); a bin's middle halo (odd count) keeps
the mean. The split is exactly half and half, so the bin's mean occupation is kept up to
the mass spread inside the bin. |A| <= 1.
"""

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import brentq
from scipy.special import erf

from .._errors import BullseyeError
from .._fft import irfftn, rfftn, wavenumbers
from ..sim._cic import paint
from ..sim._cic_reference import readout
from .profiles import concentration, nfw_radii, sigma_vir
from .tracer_set import TracerSet

__all__ = [
    "HODParameters",
    "halo_environment",
    "mean_occupation",
    "populate",
    "solve_log_m_min",
]

#: Width of the mass bins inside which the assembly-bias split is made, dex.
ENVIRONMENT_BIN_DEX = 0.1
#: Default smoothing radius of :func:`halo_environment`: Gaussian sigma, Mpc/h.
ENVIRONMENT_RADIUS = 4.0


@dataclass(frozen=True)
class HODParameters:
    """The Zheng et al. (2007) occupation with velocity and assembly bias.

    Attributes
    ----------
    log_m_min : float
        log10 of the mass (Msun/h) where <N_cen> = 1/2.
    sigma_log_m : float
        Width of the central step, dex (> 0).
    log_m0 : float
        log10 of the mass (Msun/h) below which there are no satellites.
    log_m1 : float
        log10 of the mass scale M_1 (Msun/h) of the satellites.
    alpha : float
        Slope of <N_sat> (>= 0).
    alpha_c : float
        Central velocity bias: the central's velocity dispersion about the halo's mean,
        in units of sigma_vir (>= 0).
    alpha_s : float
        Satellite velocity bias, units of sigma_vir (>= 0).
    a_cen, a_sat : float
        Decorated-HOD assembly bias of centrals and satellites on the environment, in
        [-1, 1] (Hearin et al. 2016); 0 is none.
    """

    log_m_min: float
    sigma_log_m: float
    log_m0: float
    log_m1: float
    alpha: float
    alpha_c: float = 0.0
    alpha_s: float = 1.0
    a_cen: float = 0.0
    a_sat: float = 0.0

    def __post_init__(self):
        for name, value in asdict(self).items():
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise BullseyeError(
                    f"HOD parameter {name} must be a number, got {value!r}"
                ) from None
            if not math.isfinite(number):
                raise BullseyeError(f"HOD parameter {name} must be finite, got {value!r}")
            object.__setattr__(self, name, number)
        if self.sigma_log_m <= 0:
            raise BullseyeError(f"HOD sigma_log_m must be positive (dex), got {self.sigma_log_m}")
        for name in ("alpha", "alpha_c", "alpha_s"):
            if getattr(self, name) < 0:
                raise BullseyeError(f"HOD {name} must be >= 0, got {getattr(self, name)}")
        for name in ("a_cen", "a_sat"):
            if abs(getattr(self, name)) > 1:
                raise BullseyeError(f"HOD {name} must lie in [-1, 1], got {getattr(self, name)}")

    def as_dict(self):
        """The parameters as a plain dict (log masses in log10 Msun/h)."""
        return asdict(self)


def mean_occupation(mass, params):
    """Mean number of centrals and satellites of halos of a mass (Zheng et al. 2007).

    Parameters
    ----------
    mass : array_like
        Halo mass, Msun/h (> 0).
    params : HODParameters

    Returns
    -------
    (ndarray, ndarray)
        <N_cen(M)> in [0, 1] and <N_sat(M)> >= 0, per halo.
    """
    mass = np.asarray(mass, dtype=np.float64)
    if np.any(~np.isfinite(mass)) or np.any(mass <= 0):
        raise BullseyeError("halo masses must be positive and finite (Msun/h)")
    centrals = 0.5 * (1.0 + erf((np.log10(mass) - params.log_m_min) / params.sigma_log_m))
    excess = np.clip(mass - 10.0**params.log_m0, 0.0, None) / 10.0**params.log_m1
    # alpha = 0 would give 0^0 = 1 below M_0
    satellites = np.where(excess > 0, excess**params.alpha, 0.0)
    return centrals, satellites


def _environment_split(mass, environment):
    """+1 above, -1 below the median environment of the halo's mass bin, 0 in the middle."""
    environment = np.asarray(environment, dtype=np.float64)
    if environment.shape != np.shape(mass) or not np.all(np.isfinite(environment)):
        raise BullseyeError("environment must give one finite value per halo")
    bins = np.floor(np.log10(mass) / ENVIRONMENT_BIN_DEX).astype(np.int64)
    split = np.zeros(len(mass), dtype=np.int64)
    # Rank inside each bin (by environment, ties by halo order): the lower half -1.
    order = np.lexsort((np.arange(len(mass)), environment, bins))
    sorted_bins = bins[order]
    starts = np.flatnonzero(np.r_[True, sorted_bins[1:] != sorted_bins[:-1], True])
    for lo, hi in zip(starts[:-1], starts[1:], strict=True):
        half = (hi - lo) // 2
        split[order[lo : lo + half]] = -1
        split[order[hi - half : hi]] = 1
    return split


def expected_occupation(halos, params, environment=None):
    """Per-halo mean centrals and satellites, with the assembly-bias decoration if asked.

    ``environment`` (one value per halo, e.g. :func:`halo_environment`) is needed when
    ``a_cen`` or ``a_sat`` is not 0.
    """
    centrals, satellites = mean_occupation(halos.mass, params)
    if params.a_cen == 0 and params.a_sat == 0:
        return centrals, satellites
    if environment is None:
        raise BullseyeError("an assembly-biased HOD (a_cen or a_sat not 0) needs the environment")
    split = _environment_split(halos.mass, environment)
    centrals = centrals + split * params.a_cen * np.minimum(centrals, 1.0 - centrals)
    satellites = satellites * (1.0 + split * params.a_sat)
    return centrals, satellites


def _seed_record(rng):
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng)), {"seed": int(rng)}
    if isinstance(rng, np.random.Generator):
        seed_seq = rng.bit_generator.seed_seq
        record = {"rng": type(rng.bit_generator).__name__}
        if isinstance(seed_seq, np.random.SeedSequence):
            record.update(seed=str(seed_seq.entropy), spawn_key=list(seed_seq.spawn_key))
        return rng, record
    raise BullseyeError(f"rng must be an integer seed or a numpy Generator, got {rng!r}")


def _isotropic(rng, n):
    """n unit vectors, isotropic (normalised Gaussian triples)."""
    direction = rng.standard_normal((n, 3))
    return direction / np.linalg.norm(direction, axis=1)[:, None]


def populate(halos, params, rng, environment=None):
    """Galaxies of one HOD draw in a halo catalogue.

    Parameters
    ----------
    halos : HaloCatalog
        Positions Mpc/h, velocities km/s, masses Msun/h.
    params : HODParameters
    rng : int or numpy.random.Generator
        Seed (or generator) of every random number of the draw.
    environment : (n_halos,) array, optional
        Each halo's environment (:func:`halo_environment`); needed for assembly bias.

    Returns
    -------
    TracerSet
        Centrals first (``provenance["n_centrals"]`` of them), then satellites; positions
        comoving Mpc/h in [0, box), velocities km/s (peculiar). Provenance: kind ``"hod"``,
        the parameters, the seed, ``n_centrals``, ``n_satellites`` and the halos'
        linking length, minimum membership and particle mass.
    """
    rng, seed = _seed_record(rng)
    mean_centrals, mean_satellites = expected_occupation(halos, params, environment)
    n_halos = halos.n_halos
    has_central = rng.random(n_halos) < mean_centrals
    n_satellites = rng.poisson(mean_satellites)
    omega_m = float(halos.attrs["omega_m"])
    a = float(halos.attrs.get("scale_factor", 1.0))
    dispersion = sigma_vir(halos.mass, omega_m, a) if n_halos else np.zeros(0)
    central = np.flatnonzero(has_central)
    central_velocity = halos.velocity[central] + params.alpha_c * dispersion[
        central, None
    ] * rng.standard_normal((len(central), 3))
    host = np.repeat(np.arange(n_halos), n_satellites)
    radius = nfw_radii(
        rng.random(len(host)), halos.radius[host], concentration(halos.mass[host], a)
    )
    box = float(halos.box_size)
    offset = radius[:, None] * _isotropic(rng, len(host))
    satellite_velocity = halos.velocity[host] + params.alpha_s * dispersion[
        host, None
    ] * rng.standard_normal((len(host), 3))
    position = np.concatenate([halos.position[central], halos.position[host] + offset])
    position = (position % box).astype(np.float32)
    position[position >= np.float32(box)] = 0.0
    velocity = np.concatenate([central_velocity, satellite_velocity]).astype(np.float32)
    provenance = {
        "kind": "hod",
        **params.as_dict(),
        **seed,
        "n_centrals": len(central),
        "n_satellites": len(host),
        "halos_linking_length": halos.attrs.get("linking_length"),
        "halos_min_members": halos.attrs.get("min_members"),
        "halos_particle_mass_msun_h": halos.attrs.get("particle_mass"),
    }
    return TracerSet(position, velocity, box, provenance=provenance)


def expected_number_density(halos, params, environment=None):
    """Mean galaxies per volume of the HOD in a catalogue, (h/Mpc)^3."""
    centrals, satellites = expected_occupation(halos, params, environment)
    return float(centrals.sum() + satellites.sum()) / float(halos.box_size) ** 3


def solve_log_m_min(halos, params, number_density, environment=None):
    """log10 M_min (Msun/h) at which the HOD's mean galaxy density is ``number_density``.

    The other parameters are kept. The mean density falls monotonically with log M_min,
    from every halo with a central (plus the satellites) to the satellites alone.

    Parameters
    ----------
    halos : HaloCatalog
    params : HODParameters
    number_density : float
        Wanted mean galaxy density, (h/Mpc)^3.
    environment : array, optional
        As for :func:`populate`.

    Returns
    -------
    float
        log10 M_min, Msun/h. Raises :class:`BullseyeError` when no M_min reaches it.
    """
    target = float(number_density)
    if not math.isfinite(target) or target <= 0:
        raise BullseyeError(f"number density must be positive, (h/Mpc)^3; got {number_density}")
    if halos.n_halos == 0:
        raise BullseyeError("cannot solve log M_min in a catalogue without halos")
    log_mass = np.log10(halos.mass)
    margin = 6.0 * params.sigma_log_m + 1.0
    lo, hi = float(log_mass.min() - margin), float(log_mass.max() + margin)

    def excess(log_m_min):
        trial = HODParameters(**{**params.as_dict(), "log_m_min": log_m_min})
        return expected_number_density(halos, trial, environment) - target

    most, least = excess(lo) + target, excess(hi) + target
    if not least < target < most:
        raise BullseyeError(
            f"no log M_min gives n_g = {target:.3g} (h/Mpc)^3: these halos and satellite "
            f"parameters give {least:.3g} to {most:.3g}"
        )
    return float(brentq(excess, lo, hi, xtol=1e-10))


def halo_environment(snapshot, halos, radius=ENVIRONMENT_RADIUS, n_mesh=None):
    """The matter overdensity around each halo, Gaussian-smoothed on a few Mpc/h.

    The particles' CIC density contrast on an ``n_mesh``^3 mesh (default: cells of at most
    radius / 2), smoothed by a Gaussian of sigma ``radius`` (Mpc/h) and read at the halo
    centres by CIC. It includes the halo's own mass; at fixed mass (the assembly-bias
    split of :func:`populate`) that adds the same to every halo of a bin.

    Parameters
    ----------
    snapshot : Snapshot
        The halos' snapshot (positions comoving Mpc/h).
    halos : HaloCatalog
    radius : float
        Gaussian smoothing sigma, comoving Mpc/h.
    n_mesh : int, optional
        Cells per side.

    Returns
    -------
    (n_halos,) float64
        delta_R at each halo centre (dimensionless).
    """
    if not math.isfinite(radius) or radius <= 0:
        raise BullseyeError(f"environment radius must be positive (Mpc/h), got {radius}")
    box = float(snapshot.box_size)
    n = int(n_mesh or math.ceil(2.0 * box / radius))
    mesh = paint(snapshot.position, n, box)
    mesh *= n**3 / snapshot.n_particles
    mesh -= 1.0
    k = wavenumbers(n, box)
    kz = wavenumbers(n, box, real=True)
    k2 = k[:, None, None] ** 2 + k[None, :, None] ** 2 + kz[None, None, :] ** 2
    smoothed = irfftn(rfftn(mesh) * np.exp(-0.5 * k2 * radius**2), mesh.shape)
    return readout(np.ascontiguousarray(smoothed), halos.position, box)
