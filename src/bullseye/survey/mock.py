"""Mock galaxy surveys from a simulation box: an observer, radial redshift-space distortions,
(RA, Dec, redshift), a footprint and a selection (docs/survey.md).

The observer sits anywhere (the box centre by default) and sees the periodic box replicated
out to ``max_distance``. **Replication repeats structure**: beyond half a box the same
galaxies appear again in other directions, so the modes of one box are counted several times
and the catalogue's statistics are not those of an independent volume that large. The number
of box replicas used is recorded in the catalogue (``REPLICAS``: an observer off centre uses
parts of several even within half a box, where no galaxy repeats) and, when ``max_distance``
exceeds half the box, so is the warning (``WARNING``).

A galaxy at real-space comoving position r (observer frame, Mpc/h) with peculiar velocity v
(km/s) is seen at s = r + (v . r_hat) / (a H(a)) r_hat (the radial distortion of
:func:`bullseye.fields.rsd.redshift_space_radial`, with its factor 1 / (a H) from
:func:`~bullseye.fields.rsd.velocity_to_distance`; H = 100 km/s per Mpc/h at a = 1 for a
low-z survey). Its observed redshift Z is the one whose radial comoving distance D_C(Z) in
the model's background (astropy.cosmology) is |s|, so that reading the catalogue back with the
same cosmology gives s again; Z_COS is that of |r| (to first order cz = 100 |r| + v_r km/s).
Galaxies with |s| <= ``min_distance`` (among them any pushed through the observer) are not
observed.

Selection is volume-limited by default: a random subsample of the particles (or of a tagged
subset) at a constant number density out to ``max_distance`` (a magnitude-limited sample
weighted by 1/selection is dominated by its noisy far parts). A tabulated n(z) instead keeps a
galaxy at redshift Z with probability n(Z) / max n; a Schechter magnitude limit
(:mod:`bullseye.survey.selection`) keeps it with the fraction phi(r) of the volume-limited
sample that is brighter than the limit at its real-space distance r.
"""

import json

import numba
import numpy as np

from .._errors import BullseyeError
from .._version import __version__
from ..fields.geometry import check_space
from ..fields.points import LSTAR_DENSITY
from ..fields.rsd import velocity_to_distance
from .catalog import CATALOG_COLUMNS, catalog_provenance
from .footprint import Footprint
from .selection import schechter_fraction
from .sky import DistanceRedshift, radec_from_cartesian, unit_vectors

#: The warning a replicated mock carries (meta ``WARNING`` and docs/survey.md).
REPLICATION_WARNING = (
    "the periodic box is replicated: structure repeats beyond half a box, so this catalogue "
    "is not an independent volume of its size"
)


def _tracer_indices(snapshot, tracers):
    """Indices of the particles that may become galaxies: all, a boolean mask, or ids."""
    n = snapshot.n_particles
    if tracers is None:
        return np.arange(n)
    tracers = np.asarray(tracers)
    if tracers.dtype == bool:
        if tracers.shape != (n,):
            raise BullseyeError(
                f"a tracer mask needs one entry per particle ({n}), got {tracers.shape}"
            )
        return np.flatnonzero(tracers)
    if not np.issubdtype(tracers.dtype, np.integer):
        raise BullseyeError(f"tracers must be a boolean mask or particle ids, got {tracers.dtype}")
    index = np.flatnonzero(np.isin(snapshot.id, tracers.astype(np.uint64)))
    if len(index) < len(np.unique(tracers)):
        raise BullseyeError(
            f"{len(np.unique(tracers)) - len(index)} tracer ids are not in the snapshot"
        )
    return index


def _subsample(candidates, box, density, rng):
    """A random subsample of the ``candidates`` (indices) at ``density`` (h/Mpc)^3 in a box of
    side ``box`` (Mpc/h): each kept with the same probability."""
    rate = density * box**3 / max(len(candidates), 1)
    if not 0 < rate <= 1:
        raise BullseyeError(
            f"number density {density:g} (h/Mpc)^3 is not in "
            f"(0, {len(candidates) / box**3:.4g}], the density of the tracers"
        )
    return candidates[rng.random(len(candidates)) < rate]


def _selection_table(n_of_z):
    """(z, n) arrays of a tabulated n(z) ((h/Mpc)^3 per redshift), checked."""
    z, n = (np.asarray(a, dtype=np.float64) for a in n_of_z)
    if z.ndim != 1 or z.shape != n.shape or len(z) < 2:
        raise BullseyeError("n(z) must be two equal 1-D arrays of at least 2 values (z, n)")
    if np.any(np.diff(z) <= 0) or z[0] < 0:
        raise BullseyeError("n(z) redshifts must be increasing and non-negative")
    if np.any(~np.isfinite(n)) or np.any(n < 0) or not n.max() > 0:
        raise BullseyeError("n(z) densities must be finite, non-negative and not all zero")
    return z, n


def _selection_choice(n_of_z, schechter):
    """The checked n(z) table (or None); a table and a magnitude limit together raise."""
    if schechter is not None and n_of_z is not None:
        raise BullseyeError("give a tabulated n(z) or a Schechter magnitude limit, not both")
    return None if n_of_z is None else _selection_table(n_of_z)


def footprint_cap(footprint, samples=512):
    """A cone around the footprint: (unit vector of its centre, angular radius in rad), or
    None when the RA/Dec bounds are wider than half the sky in RA (no useful cone).

    The largest angle from the centre over an RA/Dec rectangle without the centre's antipode
    is reached on its boundary; the boundary is sampled ``samples`` times per side and the
    largest step between samples is added, so the cone contains the footprint."""
    if footprint.ra_width > 180.0:
        return None
    centre = unit_vectors(*footprint.centre)
    ra = footprint.ra_min + np.linspace(0.0, footprint.ra_width, samples)
    dec = np.linspace(footprint.dec_min, footprint.dec_max, samples)
    sides = [
        (ra, np.full(samples, footprint.dec_min)),
        (ra, np.full(samples, footprint.dec_max)),
        (np.full(samples, footprint.ra_min), dec),
        (np.full(samples, footprint.ra_min + footprint.ra_width), dec),
    ]
    radius = 0.0
    for side_ra, side_dec in sides:
        points = unit_vectors(side_ra, side_dec)
        angle = np.arccos(np.clip(points @ centre, -1.0, 1.0))
        step = np.arccos(np.clip(np.einsum("ij,ij->i", points[1:], points[:-1]), -1.0, 1.0))
        radius = max(radius, float(angle.max() + step.max()))
    return centre, radius


def replica_offsets(observer, box_size, reach, footprint=None, near=0.0):
    """Integer shifts (k, 3) of the periodic box whose cube [k L, (k + 1) L)^3 comes within
    ``reach`` (Mpc/h) of ``observer`` (Mpc/h): the replicas a survey of that depth touches.

    With a ``footprint``, replicas whose bounding sphere lies outside the cone of
    :func:`footprint_cap` are left out (a radial shift keeps a galaxy's direction, so no
    galaxy of theirs can be seen), and so are those wholly nearer than ``near`` (Mpc/h): a
    thin, distant wedge needs a few replicas, not all those of the sphere."""
    box = float(box_size)
    lo = np.floor((observer - reach) / box).astype(int)
    hi = np.floor((observer + reach) / box).astype(int)
    grids = np.meshgrid(*[np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)], indexing="ij")
    shifts = np.stack([g.ravel() for g in grids], axis=1)
    nearest = np.clip(observer, shifts * box, (shifts + 1) * box)
    shifts = shifts[np.linalg.norm(nearest - observer, axis=1) <= reach]
    corners = np.abs(np.stack([shifts * box - observer, (shifts + 1) * box - observer]))
    shifts = shifts[np.linalg.norm(corners.max(axis=0), axis=1) >= near]
    cap = None if footprint is None else footprint_cap(footprint)
    if cap is None:
        return shifts
    centre, radius = cap
    middle = (shifts + 0.5) * box - observer
    distance = np.linalg.norm(middle, axis=1)
    sphere = 0.5 * np.sqrt(3.0) * box
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = np.clip(middle @ centre / distance, -1.0, 1.0)
        width = np.arcsin(np.clip(sphere / distance, 0.0, 1.0))
    return shifts[(distance <= sphere) | (np.arccos(cosine) <= radius + width)]


@numba.njit(cache=True, nogil=True)
def _observe(separation, velocity, offset, shift, reach, min_distance, max_distance):
    """One replica: indices, real-space distances (Mpc/h) and observed positions s (Mpc/h) of
    the galaxies seen between ``min_distance`` and ``max_distance``.

    ``separation`` is position minus observer (Mpc/h), ``offset`` the replica's shift (Mpc/h);
    s = r + shift (v . r_hat) r_hat with ``shift`` = 1 / (a H) (0 in real space). Galaxies
    farther than ``reach`` in real space cannot be seen and are skipped before the shift."""
    n = separation.shape[0]
    index = np.empty(n, dtype=np.int64)
    real = np.empty(n)
    seen = np.empty((n, 3))
    m = 0
    reach2 = reach * reach
    for i in range(n):
        x = separation[i, 0] + offset[0]
        y = separation[i, 1] + offset[1]
        z = separation[i, 2] + offset[2]
        r2 = x * x + y * y + z * z
        if r2 > reach2 or r2 == 0.0:
            continue
        r = np.sqrt(r2)
        radial = (velocity[i, 0] * x + velocity[i, 1] * y + velocity[i, 2] * z) / r
        s = r + shift * radial
        if s <= min_distance or s > max_distance:
            continue
        index[m] = i
        real[m] = r
        scale = s / r
        seen[m, 0] = x * scale
        seen[m, 1] = y * scale
        seen[m, 2] = z * scale
        m += 1
    return index[:m].copy(), real[:m].copy(), seen[:m].copy()


def _check_survey(snapshot, observer, max_distance, min_distance):
    box = float(snapshot.box_size)
    observer = np.full(3, box / 2) if observer is None else np.asarray(observer, dtype=np.float64)
    if observer.shape != (3,) or not np.all(np.isfinite(observer)):
        raise BullseyeError(f"observer must be three finite coordinates (Mpc/h), got {observer}")
    max_distance = 0.5 * box if max_distance is None else float(max_distance)
    if not max_distance > float(min_distance) >= 0:
        raise BullseyeError(
            f"need 0 <= min_distance < max_distance, got {min_distance} and {max_distance} Mpc/h"
        )
    return observer, max_distance


def _replicated_view(snapshot, chosen, observer, max_distance, min_distance, footprint, space):
    """The chosen particles as the observer sees them in the replicated box: (RA, Dec,
    distance, real-space distance, observer-frame position, particle index) arrays, and the
    number of replicas used."""
    box = float(snapshot.box_size)
    separation = snapshot.position[chosen].astype(np.float64) - observer
    velocity = snapshot.velocity[chosen].astype(np.float64)
    shift = velocity_to_distance(snapshot.scale_factor, snapshot.cosmology())
    speed = float(np.abs(velocity).max(initial=0.0)) * np.sqrt(3)
    reach = max_distance + (shift * speed if space == "redshift" else 0.0)
    if space == "real":
        shift = 0.0
    parts, used = [], 0
    near = min_distance - (shift * speed if space == "redshift" else 0.0)
    for offset in replica_offsets(observer, box, reach, footprint, near):
        near, real_distance, seen = _observe(
            separation, velocity, offset * box, shift, reach, min_distance, max_distance
        )
        ra, dec, distance = radec_from_cartesian(seen)
        keep = footprint.contains(ra, dec)
        # A replica counts when it holds galaxies inside the survey's real-space sphere; the
        # ones only peculiar velocities bring in are the periodic images of the box's own.
        if np.any(keep & (real_distance < max_distance)):
            used += 1
        if keep.any():
            parts.append(
                (
                    ra[keep],
                    dec[keep],
                    distance[keep],
                    real_distance[keep],
                    seen[keep],
                    chosen[near[keep]],
                )
            )
    if not parts:
        raise BullseyeError("empty mock: no galaxy falls inside the footprint and distance range")
    return [np.concatenate(c) for c in zip(*parts, strict=True)], used


def mock_catalog(
    snapshot,
    observer=None,
    max_distance=None,
    number_density=LSTAR_DENSITY,
    footprint=None,
    seed=0,
    space="redshift",
    tracers=None,
    n_of_z=None,
    min_distance=0.0,
    source="",
    schechter=None,
):
    """A mock galaxy catalogue as an observer in (a replication of) the box sees it.

    Parameters
    ----------
    snapshot : Snapshot
        The particles (positions Mpc/h, peculiar velocities km/s).
    observer : (3,) array_like, optional
        Observer position in box coordinates, Mpc/h; default the box centre.
    max_distance : float, optional
        Depth of the volume-limited sample, comoving Mpc/h (in the catalogue's own space);
        default half the box (no replication).
    number_density : float
        Galaxies per (Mpc/h)^3 (default the L* density 0.037 of the paper's Fig. 2).
    footprint : Footprint, optional
        The sky covered; default the whole sky.
    seed : int
        Seed of the random subsample.
    space : {"redshift", "real"}
        Positions and Z with (redshift) or without (real, the null) peculiar velocities.
    tracers : (N,) bool array or array of particle ids, optional
        Sample only these particles (a tagged subset); default all.
    n_of_z : (z, n) pair of arrays, optional
        A tabulated n(z) in (h/Mpc)^3 (linear, zero outside) instead of ``number_density``.
    min_distance : float
        Galaxies nearer than this (Mpc/h) are not observed.
    source : str
        The snapshot's path, for the provenance.
    schechter : Schechter, optional
        A magnitude limit (:mod:`bullseye.survey.selection`, not with ``n_of_z``): each galaxy
        kept with the fraction phi at its real-space distance (:func:`_flux_limited`).

    Returns
    -------
    astropy.table.Table
        Columns of :data:`bullseye.survey.catalog.CATALOG_COLUMNS`; meta ``PROVENANCE``
        (JSON), ``REPLICAS`` and, beyond half a box, ``WARNING``.
    """
    check_space(space)
    footprint = footprint or Footprint()
    observer, max_distance = _check_survey(snapshot, observer, max_distance, min_distance)
    table = _selection_choice(n_of_z, schechter)
    density_max = float(number_density) if table is None else float(table[1].max())
    rng = np.random.default_rng(seed)
    candidates = _tracer_indices(snapshot, tracers)
    chosen = _subsample(candidates, float(snapshot.box_size), density_max, rng)
    view, used = _replicated_view(
        snapshot, chosen, observer, max_distance, float(min_distance), footprint, space
    )
    relation = DistanceRedshift(snapshot.omega_m, snapshot.omega_lambda)
    kept = _selected(snapshot, view, (table, density_max, schechter, seed, rng))
    ra, dec, distance, real_distance, seen, ids, redshift = kept
    settings = {
        "space": space,
        "observer_mpch": observer.tolist(),
        "max_distance_mpch": max_distance,
        "min_distance_mpch": float(min_distance),
        "number_density_h3_mpc3": None if table is not None else float(number_density),
        "n_of_z": None if table is None else [t.tolist() for t in table],
        "schechter": None if schechter is None else schechter.attributes(),
        "footprint": footprint.attributes(),
        "seed": seed,
        "tracers": "all particles" if tracers is None else f"{len(candidates)} tagged particles",
    }
    provenance = _mock_provenance(snapshot, source, settings, used)
    z_cos = relation.redshift(real_distance)
    return _catalog_table(ra, dec, redshift, z_cos, distance, seen, ids, provenance)


def _rows(keep, *arrays):
    return [a[keep] for a in arrays]


def _selected(snapshot, view, selection):
    """The galaxies of a replicated view (arrays of :func:`_replicated_view`) that the
    selection keeps, with their ids and observed redshifts: all (volume-limited), by the
    magnitude limit at their real-space distance, or with probability n(z) / max n."""
    table, density_max, schechter, seed, rng = selection
    ra, dec, distance, real_distance, seen, index = view
    if schechter is not None:
        keep = _flux_limited(snapshot, index, real_distance, schechter, seed)
        ra, dec, distance, real_distance, seen, index = _rows(
            keep, ra, dec, distance, real_distance, seen, index
        )
    ids = snapshot.id[index]
    redshift = DistanceRedshift(snapshot.omega_m, snapshot.omega_lambda).redshift(distance)
    if table is not None:  # keep each with probability n(z) / max n
        keep = rng.random(len(redshift)) < np.interp(redshift, *table, 0, 0) / density_max
        return _rows(keep, ra, dec, distance, real_distance, seen, ids, redshift)
    return ra, dec, distance, real_distance, seen, ids, redshift


def _flux_limited(snapshot, index, real_distance, schechter, seed):
    """True for the galaxies (particle ``index``, real-space distance in Mpc/h) that the
    magnitude limit keeps: a uniform draw per particle, from its own stream, below phi(r).
    Flux is set by the true distance, and the same draw in both spaces makes a real-space
    null keep the same galaxies."""
    uniform = np.random.default_rng([int(seed), 1]).random(snapshot.n_particles)
    fraction = schechter_fraction(
        np.maximum(real_distance, 1e-6), schechter, snapshot.omega_m, snapshot.omega_lambda
    )
    return uniform[index] < fraction


def _mock_provenance(snapshot, source, settings, used):
    """The provenance of a mock: version, settings, replication, the snapshot's own."""
    box = float(snapshot.box_size)
    return {
        "bullseye_version": __version__,
        "kind": "mock catalogue",
        **settings,
        "omega_m": float(snapshot.omega_m),
        "omega_lambda": float(snapshot.omega_lambda),
        "replicated": used,
        # Nearest images of a sphere narrower than the box never repeat a particle.
        "replication_warning": (
            REPLICATION_WARNING if settings["max_distance_mpch"] > box / 2 else ""
        ),
        "snapshot": _snapshot_provenance(snapshot, source),
    }


def _snapshot_provenance(snapshot, source):
    out = {
        "source": str(source) or snapshot.source,
        "box_size_mpch": float(snapshot.box_size),
        "scale_factor": float(snapshot.scale_factor),
        "omega_m": float(snapshot.omega_m),
        "omega_lambda": float(snapshot.omega_lambda),
        "h": float(snapshot.h),
        "n_particles": int(snapshot.n_particles),
    }
    out.update(
        {
            k: v.item() if isinstance(v, np.generic) else v
            for k, v in snapshot.attrs.items()
            if isinstance(v, str | int | float | bool | np.generic)
        }
    )
    return out


def _catalog_table(ra, dec, redshift, redshift_cos, distance, position, ids, provenance):
    """The catalogue as an astropy Table with units and provenance meta."""
    from astropy.table import Table

    values = {
        "RA": ra,
        "DEC": dec,
        "Z": redshift,
        "Z_COS": redshift_cos,
        "DIST_MPCH": distance,
        "X_MPCH": position[:, 0],
        "Y_MPCH": position[:, 1],
        "Z_MPCH": position[:, 2],
    }
    if ids is not None:
        values["ID"] = np.asarray(ids, dtype=np.uint64)
    out = Table()
    for name, data in values.items():
        unit, description = CATALOG_COLUMNS[name]
        out[name] = data
        out[name].unit = unit
        out[name].description = description
    out.meta["PROVENANCE"] = json.dumps(provenance)
    out.meta["REPLICAS"] = int(provenance["replicated"])
    if provenance["replication_warning"]:
        out.meta["WARNING"] = provenance["replication_warning"]
    return out


def _stored_schechter(provenance):
    """The Schechter selection a mock's provenance records, or None."""
    from .selection import Schechter

    stored = provenance.get("schechter")
    return None if stored is None else Schechter(**stored)


def mock_randoms(catalog, factor=10, seed=1, footprint=None):
    """Randoms with a mock catalogue's selection and footprint: uniform in volume inside the
    footprint and distance range, thinned by its n(z) or its Schechter magnitude limit if it
    has one.

    Parameters
    ----------
    catalog : astropy.table.Table
        A catalogue from :func:`mock_catalog` (its ``PROVENANCE`` meta).
    factor : float
        Randoms per galaxy.
    seed : int
        Random seed.
    footprint : Footprint, optional
        The footprint (needed when the mock used a HEALPix mask, which is not stored);
        default the catalogue's RA/Dec bounds.

    Returns
    -------
    astropy.table.Table
        The catalogue's columns but ID; Z = Z_COS (no peculiar velocities).
    """
    provenance = catalog_provenance(catalog)
    bounds = provenance["footprint"]
    if footprint is None:
        if bounds.get("healpix_nside") is not None:
            raise BullseyeError("the mock used a HEALPix mask: pass its footprint to the randoms")
        footprint = Footprint(
            bounds["ra_min"], bounds["ra_max"], bounds["dec_min"], bounds["dec_max"]
        )
    if not factor > 0:
        raise BullseyeError(f"randoms per galaxy must be positive, got {factor}")
    relation = DistanceRedshift(provenance["omega_m"], provenance["omega_lambda"])
    wanted = int(np.ceil(factor * len(catalog)))
    rng = np.random.default_rng(seed)
    table = None if provenance["n_of_z"] is None else _selection_table(provenance["n_of_z"])
    schechter = _stored_schechter(provenance)
    parts, have = [], 0
    while have < wanted:
        p = footprint.random_positions(
            max(wanted - have, 1024),
            provenance["max_distance_mpch"],
            rng,
            provenance["min_distance_mpch"],
        )
        if table is not None:
            z = relation.redshift(np.linalg.norm(p, axis=1))
            p = p[rng.random(len(p)) < np.interp(z, *table, 0, 0) / table[1].max()]
        if schechter is not None:
            fraction = schechter_fraction(
                np.linalg.norm(p, axis=1), schechter, relation.omega_m, relation.omega_lambda
            )
            p = p[rng.random(len(p)) < fraction]
        parts.append(p)
        have += len(p)
    position = np.concatenate(parts)[:wanted]
    ra, dec, distance = radec_from_cartesian(position)
    redshift = relation.redshift(distance)
    provenance = dict(provenance, kind="mock randoms", randoms_per_galaxy=factor, seed=seed)
    return _catalog_table(ra, dec, redshift, redshift, distance, position, None, provenance)
