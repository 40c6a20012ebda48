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

A catalogue's posterior with its calibration: :mod:`.survey_estimate`; the challenge of
held-out mocks: :mod:`.survey_challenge`.
"""

import json
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import h5py
import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path, attribute_value, open_readable_hdf5
from .._version import __version__
from ..study.survey_geometry import geometry_from_catalog
from ..study.survey_mocks import (
    add_multipoles,
    plan_tasks,
    read_rows,
    run_mock_study,
    study_dir,
)
from .design import HOD_PRIOR
from .galaxy_bundle import BLOCKS, block_compression, set_columns
from .galaxy_calibration import (
    CalibrationSetup,
    build_calibration,
    read_calibration_group,
    write_calibration_group,
)
from .training import TracerFamily, TrainingSet, flat_growth_rate

FORMAT = "bullseye-survey-calibration"
FORMAT_VERSION = 1
#: The statistic sets a survey calibration may hold (:data:`.galaxy_bundle.STATISTIC_SETS`).
SURVEY_SETS = ("bullseye", "multipoles", "joint")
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
        :meth:`bullseye.study.survey_geometry.SurveyGeometry.record`.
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
    f = open_readable_hdf5(path)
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
        The sample (:func:`bullseye.study.survey_geometry.catalog_sample`; Mpc/h).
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
        :func:`~bullseye.study.survey_geometry.geometry_from_catalog`'s defaults.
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
