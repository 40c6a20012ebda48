"""The posterior of a survey's f sigma8(z_eff), f(z_eff) and Omega_m from its
:class:`~.survey_calibration.SurveyCalibration` (issue 27; docs/survey.md, "f sigma8 of a
survey from mocks of its footprint").

**The estimate.** Each statistic set's calibration gives the posterior of Omega_m, sigma8 and
the HOD parameters at a = 1; :func:`epoch_estimate` reads it at z_eff (the calibration's
sigma8 is the clustering amplitude of the sample's epoch, f sigma8(z_eff) = f(z_eff;
Omega_m) sigma8: :mod:`.survey_calibration`, "The epoch").

**A catalogue.** Before any measuring, :func:`data_geometry` checks that the catalogue is
the calibration's survey (footprint, fiducial Omega_m, n(r), z_eff; each a one-line
refusal); its summary is then measured as the mocks' were (:func:`data_summary`), and the
outputs written as a table (:func:`estimate_rows`, :func:`write_estimate_csv`).
"""

import csv

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from .._version import __version__
from ..stats.sample_marginals import marginal
from ..study.survey_geometry import geometry_from_record
from ..study.survey_mocks import (
    geometry_randoms,
    multipole_names,
    multipole_summary,
    summary_names,
    survey_summary,
)
from ..survey.mocks import footprint_sha256, target_density
from .galaxy_estimate import Estimate, estimate_compressed
from .survey_calibration import growth_rate_at

#: The outputs reported, their units.
OUTPUTS = {
    "f_sigma8": "dimensionless, at z_eff: f(z_eff) times the clustering amplitude sigma8",
    "f": "dimensionless, at z_eff (flat background)",
    "omega_m": "dimensionless, a = 1",
    "sigma8": "linear rms in 8 Mpc/h spheres of the mocks' clustering (read at z_eff)",
    "b_eff": "dimensionless: P_tm / P_mm of the box's galaxies",
}


def epoch_estimate(estimate, calibration, z_eff):
    """An :class:`~.galaxy_estimate.Estimate` of :data:`OUTPUTS` at z_eff from one at a = 1:
    the same posterior samples, f and f sigma8 recomputed at z_eff (:mod:`.survey_calibration`,
    "The epoch")."""
    omega_m, sigma8 = estimate.samples["omega_m"], estimate.samples["sigma8"]
    f = growth_rate_at(omega_m, z_eff)
    samples = {
        "f_sigma8": f * sigma8,
        "f": f,
        "omega_m": omega_m,
        "sigma8": sigma8,
        "b_eff": estimate.samples["b_eff"],
    }
    om = calibration.prior["omega_m"]
    bounds = {
        "f_sigma8": (None, None),
        "f": tuple(float(v) for v in growth_rate_at(np.array(om), z_eff)),
        "omega_m": tuple(om),
        "sigma8": tuple(calibration.prior["sigma8"]),
        "b_eff": (None, None),
    }
    marginals = {k: marginal(v, bounds[k]) for k, v in samples.items()}
    return Estimate(samples, marginals, estimate.ess)


def estimate_values(survey, values, seed, sets=None):
    """{set: Estimate at z_eff} of N data sets' raw summaries (N, d) in the geometry's
    components (the full vector the mocks have; each set takes its own)."""
    values = np.atleast_2d(np.asarray(values, dtype=np.float64))
    n_g = float(survey.geometry["number_density_h3_mpc3"])
    out = {}
    for name in sets or survey.calibrations:
        cal = survey.get(name)
        names = tuple(cal.training.names)
        columns = [list(survey_names(survey)).index(n) for n in names]
        part = values[:, columns]
        if not np.all(np.isfinite(part)):
            raise BullseyeError(
                f"survey estimate: the data's {name} summary has no value in some component "
                "(no slab with a path there)"
            )
        data = cal.compression.apply(part)
        found = estimate_compressed(cal, data, np.full(len(part), n_g), 1.0, seed)
        out[name] = [epoch_estimate(e, cal, survey.z_eff) for e in found]
    return out


def survey_names(survey):
    """The full summary's components: the widest set's names, in the mocks' order."""
    return tuple(max((c.training.names for c in survey.calibrations.values()), key=len))


# ------------------------------------------------------------------------- a catalogue


#: The n(r) check: a catalogue's count in each of :data:`DENSITY_SHELLS` equal-volume shells
#: of the range within :data:`DENSITY_TOLERANCE` (relative) of the target's.
DENSITY_SHELLS = 4
DENSITY_TOLERANCE = 0.15
#: z_eff of the data within this of the calibration's.
Z_EFF_TOLERANCE = 0.01


def data_geometry(survey, catalog, footprint):
    """The calibration's geometry for a catalogue, after the checks that it is the
    calibration's survey (each a one-line refusal): the footprint's sha256, the fiducial
    Omega_m, the n(r) (counts in :data:`DENSITY_SHELLS` equal-volume shells within
    :data:`DENSITY_TOLERANCE` of the target's) and z_eff (within :data:`Z_EFF_TOLERANCE`).

    Returns
    -------
    SurveyGeometry
        The calibration's slabs, range, smoothing and target, the catalogue's footprint.
    """
    record = survey.geometry
    sha = footprint_sha256(footprint)
    if sha != record["footprint_sha256"]:
        raise BullseyeError(
            f"survey calibration: the catalogue's footprint (sha256 {sha[:16]}) is not the "
            f"calibration's ({record['footprint_sha256'][:16]})"
        )
    if not np.isclose(float(catalog.omega_m), record["omega_m_fiducial"]):
        raise BullseyeError(
            f"survey calibration: the catalogue is read at Omega_m {catalog.omega_m:g}, the "
            f"calibration at {record['omega_m_fiducial']:g}"
        )
    near, far = record["min_distance_mpch"], record["max_distance_mpch"]
    inside = footprint.contains(catalog.ra, catalog.dec)
    r = catalog.distance[inside & (catalog.distance >= near) & (catalog.distance <= far)]
    edges = (near**3 + (far**3 - near**3) * np.linspace(0, 1, DENSITY_SHELLS + 1)) ** (1 / 3)
    counts, _ = np.histogram(r, edges)
    target = record_target(record)
    expected = np.array(
        [shell_expectation(target, footprint.solid_angle(), a, b) for a, b in pairwise(edges)]
    )
    worst = int(np.argmax(np.abs(counts / expected - 1)))
    if abs(counts[worst] / expected[worst] - 1) > DENSITY_TOLERANCE:
        raise BullseyeError(
            f"survey calibration: the catalogue's n(r) is not the calibration's: "
            f"{counts[worst]} galaxies between {edges[worst]:.1f} and {edges[worst + 1]:.1f} "
            f"Mpc/h, the target {expected[worst]:.0f}"
        )
    z_eff = float(
        np.mean(catalog.redshift[inside & (catalog.distance >= near) & (catalog.distance <= far)])
    )
    if abs(z_eff - record["z_eff"]) > Z_EFF_TOLERANCE:
        raise BullseyeError(
            f"survey calibration: the catalogue's z_eff {z_eff:.4f} is not the "
            f"calibration's {record['z_eff']:.4f}"
        )
    geometry = geometry_from_record(record, footprint)
    survey.check(geometry.record())
    return geometry


def pairwise(edges):
    return list(zip(edges[:-1], edges[1:], strict=True))


def record_target(record):
    """The n(r) target (edges Mpc/h, densities (h/Mpc)^3) of a geometry record."""
    return (
        np.asarray(record["target"]["edges_mpch"]),
        np.asarray(record["target"]["density_h3_mpc3"]),
    )


def shell_expectation(target, solid_angle, near, far, points=257):
    """Galaxies the target expects between ``near`` and ``far`` (Mpc/h) over ``solid_angle``
    (sr): the integral of n(r) r^2 dr (trapezoid on ``points`` radii) times the solid angle."""
    r = np.linspace(near, far, points)
    return float(solid_angle * np.trapezoid(target_density(r, target) * r**2, r))


def estimate_catalog(survey, catalog, footprint, seed=0, sets=None):
    """The posterior of a catalogue with its survey calibration.

    Parameters
    ----------
    survey : SurveyCalibration
    catalog : SurveyCatalog
        The sample, read in the calibration's fiducial background.
    footprint : Footprint
        Its footprint (the same rule that made the calibration's).
    seed : int
    sets : sequence of str, optional
        Default every set of the calibration.

    Returns
    -------
    (dict of str to Estimate, ndarray, SurveyGeometry)
        Each set's posterior at z_eff, the data's summary, the geometry measured in.
    """
    geometry = data_geometry(survey, catalog, footprint)
    values = data_summary(catalog, geometry, survey_names(survey))
    return (
        {k: v[0] for k, v in estimate_values(survey, values, seed, sets).items()},
        values,
        geometry,
    )


def data_summary(catalog, geometry, names):
    """The data's summary in the components ``names``, measured as the mocks' were: the
    path ratios in the slabs, and P0, P2 against the geometry's randoms where asked."""
    values, _ = survey_summary(catalog, geometry)
    known = dict(zip(summary_names(geometry.filling_factors), values, strict=True))
    if any(n in multipole_names() for n in names):
        poles = multipole_summary(catalog, geometry, geometry_randoms(geometry))
        known.update(zip(multipole_names(), poles, strict=True))
    missing = [n for n in names if n not in known]
    if missing:
        raise BullseyeError(f"survey estimate: no measurement of {', '.join(missing)}")
    return np.array([known[n] for n in names])


#: Columns of the estimate table, and their units (the CSV's comment line).
CSV_KEYS = ("median", "mean", "std", "lo68", "hi68", "lo95", "hi95")


def estimate_rows(estimates, survey, n_galaxies):
    """One row per statistic set: the outputs' median, mean, sd and 68%/95% intervals."""
    rows = []
    for name, e in estimates.items():
        summary = e.summary()
        row = {
            "statistics": name,
            "z_eff": survey.z_eff,
            "n_galaxies": int(n_galaxies),
            "number_density_h3_mpc3": survey.geometry["number_density_h3_mpc3"],
            "volume_mpch3": survey.geometry["volume_mpch3"],
            "mocks": survey.rows.get("used"),
        }
        for output in OUTPUTS:
            row[f"{output}_median"] = float(e.marginals[output].quantile([0.5])[0])
            for key in CSV_KEYS[1:]:
                row[f"{output}_{key}"] = summary[output][key]
            row[f"{output}_prior_edge"] = summary[output]["edge"] or ""
        rows.append(row)
    return rows


def write_estimate_csv(path, rows):
    """Write the rows atomically after a comment line of units."""
    units = "; ".join(f"{k}: {v}" for k, v in OUTPUTS.items())
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        f.write(
            f"# bullseye {__version__} survey estimate; number_density (h/Mpc)^3, volume "
            f"(Mpc/h)^3; {units}; lo/hi68, lo/hi95: equal-tailed intervals\n"
        )
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path
