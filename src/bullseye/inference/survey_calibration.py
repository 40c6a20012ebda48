"""The galaxy calibration in a survey's own geometry: mocks of its footprint and n(r) ->
training rows -> a :class:`~.galaxy_calibration.Calibration` per statistic set -> the
posterior of f sigma8(z_eff), f(z_eff) and Omega_m of the survey (issue 27; docs/survey.md,
"f sigma8 of a survey from mocks of its footprint").

**Rows.** Each mock of :mod:`bullseye.study.survey_mocks` is one training row: its box's
cosmology (Omega_m, sigma8 at a = 1), its HOD draw (the ``hod_scaled`` parameters, flat
prior :data:`~.design.HOD_PRIOR`), b_eff of the box's galaxies, and its summary (median
path ratios over the survey's slabs; P0, P2 where measured). Mocks of one box share it
(two observers and HOD draws a box): ``box`` carries that, so the emulator is tested by
leaving boxes out and the box effect is modelled (:mod:`bullseye.stats.box_noise`). Every
mock has the survey's n_g and volume, so n_g is no input and the volume factor is 1: the
calibration's ``box_volume`` is the survey's volume, and its noise is that of one survey.

**The epoch.** The mocks' positions are the a = 1 snapshots', their velocities rescaled to
z_eff (:func:`bullseye.survey.mocks.velocity_scaling`): a mock of a box of (Omega_m, s)
has the clustering amplitude s and the distortion f(z_eff) s. The calibration's sigma8 is
therefore read as the clustering amplitude of the sample's epoch, and

    f sigma8(z_eff) = f(z_eff; Omega_m) sigma8,

f(a) of the flat background, which depends on Omega_m(a) = Omega_m a^-3 / (Omega_m a^-3 +
1 - Omega_m) alone (the growing mode D/a of flat Lambda-CDM is a function of that ratio,
Heath 1977), so f(z_eff; Omega_m) = f(a = 1; Omega_m(a_eff)) (:func:`growth_rate_at`). The
approximation: the a = 1 field of amplitude s stands for the z_eff field of the same
amplitude (Omega_m(a) differs from Omega_m by 0.04 at z = 0.08, Omega_m 0.3, which
changes the nonlinear field little), and the fingers of God are rescaled with f
(docs/survey.md). Relabelling to sigma8(z = 0) = sigma8 D(1) / D(a_eff) assumes
Lambda-CDM growth; it is not reported.

The file (HDF5, atomic): root attributes ``format`` (:data:`FORMAT`), ``format_version``,
``bullseye_version``, ``created_utc``, ``geometry`` (JSON: the footprint sha256, the n(r)
target's sha256, range, fiducial Omega_m, z_eff, n_g, slabs, smoothing, volume), ``rows``
(JSON: mocks used, failed, with NaN); one group per statistic set in
:mod:`.galaxy_calibration`'s layout.
"""

import csv
import json
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import h5py
import numpy as np
from threadpoolctl import threadpool_limits

from .._errors import BullseyeError
from .._io import atomic_path, attribute_value
from .._version import __version__
from ..stats.sample_marginals import marginal
from ..study.survey_mocks import (
    add_multipoles,
    geometry_from_catalog,
    geometry_from_record,
    geometry_randoms,
    multipole_names,
    multipole_summary,
    plan_tasks,
    read_rows,
    run_mock_study,
    study_dir,
    summary_names,
    survey_summary,
)
from ..survey.mocks import footprint_sha256, target_density
from . import challenge
from .design import HOD_PRIOR
from .galaxy_bundle import BLOCKS, block_compression, set_columns
from .galaxy_calibration import (
    CalibrationSetup,
    build_calibration,
    read_calibration_group,
    write_calibration_group,
)
from .galaxy_estimate import Estimate, estimate_compressed
from .training import TracerFamily, TrainingSet, flat_growth_rate

FORMAT = "bullseye-survey-calibration"
FORMAT_VERSION = 1
#: The statistic sets a survey calibration may hold (:data:`.galaxy_bundle.STATISTIC_SETS`).
SURVEY_SETS = ("bullseye", "multipoles", "joint")
#: The outputs reported, their units.
OUTPUTS = {
    "f_sigma8": "dimensionless, at z_eff: f(z_eff) times the clustering amplitude sigma8",
    "f": "dimensionless, at z_eff (flat background)",
    "omega_m": "dimensionless, a = 1",
    "sigma8": "linear rms in 8 Mpc/h spheres of the mocks' clustering (read at z_eff)",
    "b_eff": "dimensionless: P_tm / P_mm of the box's galaxies",
}
#: The challenge's outputs.
SCORED = ("f", "f_sigma8", "omega_m")
#: The slicing rule's name in the calibration setup (the data's slabs, one smoothing).
SLICING_RULE = "survey slabs of the data (place_slabs), one smoothing"
#: Spectrum of the design's boxes.
SPECTRUM = "camb_planck18"
#: At most this many compressed components (fewer where the boxes cannot support them).
MAX_COMPONENTS = 10
#: Relative slack of the one n_g a survey calibration takes.
DENSITY_SLACK = 1e-6


def omega_m_at(omega_m, scale_factor):
    """Omega_m(a) of a flat background of Omega_m (at a = 1), dimensionless."""
    x = np.asarray(omega_m, dtype=np.float64) * float(scale_factor) ** -3
    return x / (x + 1.0 - np.asarray(omega_m, dtype=np.float64))


def growth_rate_at(omega_m, redshift):
    """f = dlnD/dlna at ``redshift`` in a flat background of Omega_m (at a = 1),
    dimensionless: f(a = 1) of Omega_m(a) (module docstring; Heath 1977)."""
    return flat_growth_rate(omega_m_at(omega_m, 1.0 / (1.0 + float(redshift))))


def survey_family(hod_prior):
    """The HOD family of a survey calibration: the prior's parameters, n_g no input."""
    names = tuple(sorted(hod_prior))
    return TracerFamily("hod", names, {k: tuple(hod_prior[k]) for k in names}, False)


def training_rows(rows, hod_prior, names=None):
    """A :class:`~.training.TrainingSet` of the mock rows (:mod:`bullseye.study.survey_mocks`)
    that were made and whose every summary component of ``names`` (default all) has a
    value; and the counts left out.

    Returns
    -------
    (TrainingSet, dict)
        The rows (``box`` numbers the boxes, ``number_density`` the survey's n_g), and
        ``{"made", "used", "failed", "with_nan", "alone_in_box"}``: the failed mocks' one-line
        reasons, and the names of those left out (a NaN component; the only usable mock of
        its box, which the within-box noise fit cannot use).
    """
    made = [r for r in rows if "failed" not in r]
    failed = [f"{r['task']['name']}: {r['failed']}" for r in rows if "failed" in r]
    if not made:
        raise BullseyeError("survey calibration: no mock was made")
    names = tuple(made[0]["names"] if names is None else names)
    values = np.array([_components(r, names) for r in made], dtype=np.float64)
    finite = np.all(np.isfinite(values), axis=1) & np.isfinite([r["b_eff"] for r in made])
    kept = [r for r, ok in zip(made, finite, strict=True) if ok]
    # the box effect is estimated within boxes (:func:`bullseye.stats.box_noise.fit_box_noise`):
    # a box whose other mock failed cannot say how its mocks scatter
    per_box = {}
    for r in kept:
        per_box.setdefault(r["task"]["box"], []).append(r)
    alone = [v[0]["task"]["name"] for v in per_box.values() if len(v) < 2]
    kept = [r for r in kept if r["task"]["name"] not in alone]
    if len(kept) < 3:
        raise BullseyeError(f"survey calibration: {len(kept)} usable mocks, need at least 3")
    parameters = tuple(sorted(hod_prior))
    boxes = sorted({r["task"]["box"] for r in kept})
    density = np.array([r["number_density_h3_mpc3"] for r in kept], dtype=np.float64)
    training = TrainingSet(
        box=np.array([boxes.index(r["task"]["box"]) for r in kept]),
        seed=np.array([r["task"]["hod_seed"] for r in kept]),
        omega_m=np.array([r["task"]["omega_m"] for r in kept]),
        sigma8=np.array([r["task"]["sigma8"] for r in kept]),
        family=np.array(["hod"] * len(kept)),
        tracer_params=np.array([[r["task"]["hod"][k] for k in parameters] for r in kept]),
        number_density=density,
        b_eff=np.array([r["b_eff"] for r in kept], dtype=np.float64),
        values=np.array([_components(r, names) for r in kept], dtype=np.float64),
        tracer_names=parameters,
        names=names,
        units=tuple("(Mpc/h)^3" if n.startswith("p") else "dimensionless" for n in names),
        provenance={"survey_mocks": [r["task"]["name"] for r in kept]},
    )
    counts = {
        "made": len(made),
        "used": len(kept),
        "failed": failed,
        "with_nan": [r["task"]["name"] for r, ok in zip(made, finite, strict=True) if not ok],
        "alone_in_box": alone,
    }
    return training, counts


def _components(row, names):
    """A mock row's summary in the components ``names`` (NaN where it has none)."""
    known = dict(zip(row["names"], row["values"], strict=True))
    return [known.get(n, float("nan")) for n in names]


def with_survey_density(rows, number_density):
    """Rows with the survey's n_g as each row's (the mocks are thinned to it)."""
    return [dict(r, number_density_h3_mpc3=float(number_density)) for r in rows]


@dataclass(frozen=True)
class SurveyCalibration:
    """The calibrations of one survey geometry, one per statistic set.

    Attributes
    ----------
    geometry : dict
        :meth:`bullseye.study.survey_mocks.SurveyGeometry.record`.
    calibrations : dict of str to Calibration
    rows : dict
        The mocks' counts (:func:`training_rows`) of the first set, and ``per_set``: the
        mocks each set used.
    """

    geometry: dict
    calibrations: dict
    rows: dict = field(default_factory=dict)

    @property
    def z_eff(self):
        return float(self.geometry["z_eff"])

    def get(self, statistic_set):
        if statistic_set not in self.calibrations:
            have = ", ".join(self.calibrations)
            raise BullseyeError(f"survey calibration: no set {statistic_set!r} (it has {have})")
        return self.calibrations[statistic_set]

    def check(self, geometry):
        """Refuse (one line) data of another geometry: footprint, n(r), range, slabs."""
        mine, theirs = self.geometry, geometry
        checks = (
            ("footprint_sha256", "footprint"),
            ("target_sha256", "n(r) target"),
            ("omega_m_fiducial", "fiducial Omega_m"),
            ("min_distance_mpch", "near edge"),
            ("max_distance_mpch", "depth"),
            ("slabs", "slabs"),
            ("smoothing_mpch", "smoothing"),
        )
        for key, what in checks:
            if key == "slabs" and _same_slabs(mine[key], theirs[key]):
                continue
            if mine[key] != theirs[key]:
                a, b = ((str(v)[:16] if "sha" in key else v) for v in (theirs[key], mine[key]))
                if key == "slabs":
                    a, b = f"{len(theirs[key])} slabs", f"{len(mine[key])}"
                raise BullseyeError(
                    f"survey calibration: the data's {what} ({a}) is not the calibration's ({b})"
                )


def _same_slabs(a, b):
    """Whether two slab records are the same slabs (normals, axes to 1e-9; the rest exactly):
    a record rebuilt into slabs and written again differs in the last rounded digit."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        if set(x) != set(y) or any(x[k] != y[k] for k in x if k not in ("normal", "axis_u")):
            return False
        if not all(np.allclose(x[k], y[k], rtol=0, atol=1e-9) for k in ("normal", "axis_u")):
            return False
    return True


def build_survey_calibration(rows, geometry, hod_prior, seed, sets=SURVEY_SETS):
    """Fit a :class:`SurveyCalibration` on mock rows.

    Parameters
    ----------
    rows : list of dict
        Mock rows (:func:`bullseye.study.survey_mocks.run_mock_study`).
    geometry : dict
        The mocks' geometry record.
    hod_prior : dict
        {name: (lo, hi)} the HOD draws came from.
    seed : int
        Seeds the GP optimisers.
    sets : sequence of str
        The statistic sets to fit; those whose components the rows lack are skipped.
    """
    n_g = float(geometry["number_density_h3_mpc3"])
    rows = with_survey_density(rows, n_g)
    setup = CalibrationSetup(
        family="hod",
        slicing_rule=SLICING_RULE,
        density_range=(n_g * (1 - DENSITY_SLACK), n_g * (1 + DENSITY_SLACK)),
        box_volume=float(geometry["volume_mpch3"]),
        spectrum=SPECTRUM,
    )
    family = survey_family(hod_prior)
    made = [r for r in rows if "failed" not in r]
    every = tuple(max((r["names"] for r in made), key=len)) if made else ()
    calibrations, counts, skipped = {}, {}, {}
    for statistic_set in sets:
        try:
            columns = set_columns(every, statistic_set)
        except BullseyeError:
            continue
        if statistic_set == "joint" and len(columns) == len(set_columns(every, "bullseye")):
            continue  # no multipoles: the joint set would be the Bull's Eye set again
        try:
            part, counts[statistic_set] = training_rows(
                rows, hod_prior, tuple(every[i] for i in columns)
            )
        except BullseyeError as exc:
            skipped[statistic_set] = str(exc)
            continue
        # the Hartlap factor of the box count needs n_boxes > components + 2
        most = min(MAX_COMPONENTS, len(np.unique(part.box)) - 3)
        compression = block_compression(part, statistic_set) if most >= MAX_COMPONENTS else None
        if most < 1 or (statistic_set in BLOCKS and compression is None):
            # the joint set's blocks (6 and 4 components) need 13 boxes
            skipped[statistic_set] = f"{len(np.unique(part.box))} boxes are too few"
            continue
        calibrations[statistic_set] = build_calibration(
            part, setup, family, seed, max_components=most, compression=compression
        )
    if not calibrations:
        reasons = "; ".join(f"{k}: {v}" for k, v in skipped.items())
        raise BullseyeError(f"survey calibration: no statistic set could be calibrated ({reasons})")
    first = counts[next(iter(calibrations))]
    per_set = {k: v["used"] for k, v in counts.items() if k in calibrations}
    counts = {**first, "per_set": per_set, "skipped": skipped}
    return SurveyCalibration(dict(geometry), calibrations, counts)


def write_survey_calibration(path, calibration):
    """Write a :class:`SurveyCalibration` to ``path`` (HDF5, atomically; module docstring)."""
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["bullseye_version"] = __version__
        f.attrs["created_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
        f.attrs["geometry"] = json.dumps(calibration.geometry, sort_keys=True)
        f.attrs["geometry_units"] = "in the keys' names; the target and range fiducial Mpc/h"
        f.attrs["rows"] = json.dumps(calibration.rows, sort_keys=True)
        for name, cal in calibration.calibrations.items():
            write_calibration_group(f.create_group(name), cal)
    return path


def read_survey_calibration(path):
    """The :class:`SurveyCalibration` of a file (one-line errors for other files)."""
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise BullseyeError(f"{path}: not a readable HDF5 file ({exc.strerror or exc})") from None
    with f:
        if attribute_value(f.attrs.get("format", "")) != FORMAT:
            raise BullseyeError(f"{path}: not a bullseye survey calibration")
        version = attribute_value(f.attrs.get("format_version", 0))
        if version != FORMAT_VERSION:
            raise BullseyeError(f"{path}: survey calibration v{version}; this reads v1")
        geometry = json.loads(attribute_value(f.attrs["geometry"]))
        rows = json.loads(attribute_value(f.attrs["rows"]))
        calibrations = {n: read_calibration_group(f[n]) for n in SURVEY_SETS if n in f}
    return SurveyCalibration(geometry, calibrations, rows)


# ------------------------------------------------------------------------- the estimate


def epoch_estimate(estimate, calibration, z_eff):
    """An :class:`~.galaxy_estimate.Estimate` of :data:`OUTPUTS` at z_eff from one at a = 1:
    the same posterior samples, f and f sigma8 recomputed at z_eff (module docstring)."""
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


# ------------------------------------------------------------------------- the challenge


def true_epoch_outputs(omega_m, sigma8, z_eff):
    """The truths of mocks of boxes at (Omega_m, sigma8): f and f sigma8 at z_eff."""
    omega_m, sigma8 = np.asarray(omega_m, float), np.asarray(sigma8, float)
    f = growth_rate_at(omega_m, z_eff)
    return {"f": f, "f_sigma8": f * sigma8, "omega_m": omega_m, "sigma8": sigma8}


def _prior_widths(cal, z_eff, seed, draws=20_000):
    unit = np.random.default_rng(seed).uniform(size=(draws, len(cal.parameter_names)))
    theta = cal.from_unit(unit)
    truth = true_epoch_outputs(theta[:, 0], theta[:, 1], z_eff)
    return {k: challenge.prior_width(truth[k]) for k in SCORED}


def score(estimates, truth, reference, reference_truth, prior):
    """The box challenge's criteria (:func:`.challenge.score`'s, from its parts) with the
    truths at z_eff: per output of :data:`SCORED` the coverages, SBC ranks, mean and rms z,
    the thirds against the reference and the width."""
    summaries = [e.summary() for e in estimates]
    ref_summaries = [e.summary() for e in reference]
    n = len(summaries)
    out = {}
    for name in SCORED:
        mean = np.array([s[name]["mean"] for s in summaries])
        sd = np.array([s[name]["std"] for s in summaries])
        z = challenge.z_scores(mean, sd, truth[name])
        ref_mean = np.array([s[name]["mean"] for s in ref_summaries])
        ref_sd = np.array([s[name]["std"] for s in ref_summaries])
        z_ref = challenge.z_scores(ref_mean, ref_sd, reference_truth[name])
        samples = np.array([e.samples[name] for e in estimates])
        row = {
            f"coverage{int(100 * level)}": challenge.coverage(
                truth[name], *challenge.interval_bounds(summaries, name, level), level
            )
            for level in challenge.LEVELS
        }
        ranks = challenge.sbc_ranks(samples, truth[name])
        row["ranks"] = challenge.rank_uniformity(ranks, samples.shape[1])
        row["mean_z"] = {"value": float(z.mean()), "limit": 2 / np.sqrt(n), "noise": 1 / np.sqrt(n)}
        rms = float(np.sqrt(np.mean(z**2)))
        row["rms_z"] = {"value": rms, "band": (1 - 2 / np.sqrt(2 * n), 1 + 2 / np.sqrt(2 * n))}
        for key in ("omega_m", "sigma8"):
            bounds = prior["bounds"][key]
            row[f"thirds_{key}"] = challenge.compare_thirds(
                z,
                z_ref,
                challenge.thirds(truth[key], bounds),
                challenge.thirds(reference_truth[key], bounds),
            )
        widths = challenge.interval_bounds(summaries, name, 0.68)
        row["width"] = challenge.median_width(*widths, prior["widths"][name])
        out[name] = row
    return out


def run_challenge(survey, rows, statistic_set, seed):
    """Estimate held-out mocks (rows of :mod:`bullseye.study.survey_mocks`, made from boxes
    the calibration never saw) and score them (:func:`score`); beside them, data drawn from
    the calibration's own model at the same truths (the reference of the thirds).

    Returns
    -------
    dict
        ``scores``, ``passed`` (per output, :func:`.challenge.passed`), ``n``, per mock
        ``name``, ``truth``, ``summary`` and ``cdf`` (each output's posterior CDF at its
        truth), and the rows left out (failed, or NaN in the set's components).
    """
    cal = survey.get(statistic_set)
    n_g = float(survey.geometry["number_density_h3_mpc3"])
    names = tuple(cal.training.names)
    made = [r for r in rows if "failed" not in r]
    values = np.array(
        [
            [dict(zip(r["names"], r["values"], strict=True)).get(n, np.nan) for n in names]
            for r in made
        ],
        dtype=np.float64,
    )
    ok = np.all(np.isfinite(values), axis=1)
    used = [r for r, good in zip(made, ok, strict=True) if good]
    if len(used) < 2:
        raise BullseyeError(f"challenge: {len(used)} usable held-out mocks")
    values = values[ok]
    omega_m = np.array([r["task"]["omega_m"] for r in used])
    sigma8 = np.array([r["task"]["sigma8"] for r in used])
    z_eff = survey.z_eff
    with threadpool_limits(1):
        data = cal.compression.apply(values)
        found = estimate_compressed(cal, data, np.full(len(used), n_g), 1.0, seed)
        estimates = [epoch_estimate(e, cal, z_eff) for e in found]
        hod = np.array([[r["task"]["hod"][k] for k in cal.parameter_names[2:]] for r in used])
        theta = np.column_stack([omega_m, sigma8, hod])
        drawn = cal.draw_data(theta, np.full(len(used), n_g), np.ones(len(used)), seed + 1)
        reference = [
            epoch_estimate(e, cal, z_eff)
            for e in estimate_compressed(cal, drawn, np.full(len(used), n_g), 1.0, seed)
        ]
    truth = true_epoch_outputs(omega_m, sigma8, z_eff)
    prior = {
        "widths": _prior_widths(cal, z_eff, seed),
        "bounds": {k: cal.prior[k] for k in ("omega_m", "sigma8")},
    }
    scores = score(estimates, truth, reference, truth, prior)
    return {
        "statistic_set": statistic_set,
        "n": len(used),
        "boxes": len({r["task"]["box"] for r in used}),
        "left_out": [r["task"]["name"] for r in rows if r not in used],
        "scores": scores,
        "passed": {k: challenge.passed(v) for k, v in scores.items()},
        "name": [r["task"]["name"] for r in used],
        "truth": {k: v.tolist() for k, v in truth.items()},
        "summary": [e.summary() for e in estimates],
        "cdf": {k: [e.cdf(k, t) for e, t in zip(estimates, truth[k], strict=True)] for k in SCORED},
    }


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


def calibrate_catalog(
    catalog,
    footprint,
    min_distance,
    max_distance,
    design_dir,
    out,
    *,
    mocks_dir=None,
    n_mocks=None,
    density=None,
    smoothing=None,
    seed=2701,
    multipoles=True,
    progress=None,
):
    """Mocks of a catalogue's geometry from a design's boxes, and their calibration.

    Parameters
    ----------
    catalog, footprint, min_distance, max_distance
        The sample (:func:`bullseye.study.survey_mocks.catalog_sample`; Mpc/h).
    design_dir : path
        A design run with snapshots (and FoF halos) of its boxes.
    out : path
        The calibration file (HDF5).
    mocks_dir : path, optional
        The mock studies' root (default ``<out without suffix>_mocks`` beside it); the
        geometry's key names the study in it, so another catalogue of the same geometry
        reuses its mocks.
    n_mocks : int, optional
        Default two per box of the design.
    density, smoothing : float, optional
        The target n_g ((h/Mpc)^3) and the wedges' sigma (Mpc/h):
        :func:`~bullseye.study.survey_mocks.geometry_from_catalog`'s defaults.
    seed : int
        Seeds the mocks' draws (plan) and the GP optimisers.
    multipoles : bool
        Also P0 and P2 of every mock (:func:`~bullseye.study.survey_mocks.add_multipoles`):
        the ``multipoles`` and ``joint`` sets beside the Bull's Eye one.

    Returns
    -------
    SurveyCalibration
    """
    geometry = geometry_from_catalog(
        catalog, footprint, min_distance, max_distance, density=density, smoothing=smoothing
    )
    out = Path(out)
    root = Path(mocks_dir) if mocks_dir is not None else out.with_name(f"{out.stem}_mocks")
    tasks = plan_tasks(design_dir, HOD_PRIOR, n_mocks, seed)
    where = study_dir(root, geometry, "design")
    run_mock_study(design_dir, geometry, tasks, where, progress)
    if multipoles:
        add_multipoles(where, geometry, tasks, progress)
    rows = read_rows(where, tasks, multipoles=multipoles)
    survey = build_survey_calibration(rows, geometry.record(), HOD_PRIOR, seed)
    write_survey_calibration(out, survey)
    return survey
