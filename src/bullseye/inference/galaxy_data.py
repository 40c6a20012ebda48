"""A study's models as data of the galaxy calibration: family, summary vector, n_g, truth.

A finished study's model is estimable by the galaxy calibration (issue 26) when its
particles were made as the design's were (flat background, the design's mesh, box, steps
and spectrum) and its tracers are of a calibrated family:

- the particles of a simulated model, or of snapshots whose header gives their cosmology
  (other codes' too): ``matter``;
- Lagrangian tags of a model's particles (a ``tag`` table, or ``[models.tracers]`` of kind
  ``lagrangian`` with no ``number_density``: every tag above nu): ``dense``;
- ``[models.tracers]`` of kind ``lagrangian`` with a ``number_density``: ``lagrangian``;
- ``[models.tracers]`` of kind ``hod_scaled``: ``hod``.

Anything else is refused in one line naming what differs. The summary vector is the
design's (:func:`.design_run.summary_names`): the Bull's Eye ratios at the design's
filling factors and delta_phi of the redshift-space slices (sliced by the study, so by the
slicing rule at the tracers' stated density), then the P_ell band amplitudes of the
model's multipoles.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import attribute_value, open_hdf5
from ..study.tasks import plan
from .design import spectrum_label
from .design_run import FILLING_FACTORS, band_amplitudes, summary_names
from .summaries import study_summaries

#: Relative tolerance of the design's settings against a study's.
SETTINGS_TOLERANCE = 1e-6


@dataclass(frozen=True)
class ModelData:
    """One model's data for the galaxy estimator.

    Attributes
    ----------
    name, family : str
    values : ndarray, (R, d)
        Summary vectors of its R realizations (components :func:`.design_run.summary_names`).
    number_density : ndarray, (R,)
        Tracers per (Mpc/h)^3 of each realization (of its multipoles).
    truth : dict
        omega_m, sigma8 (dimensionless, a = 1) and the family's tracer parameters where
        the study sets them (nu), of the model's particles.
    spectrum : str
        The spectrum label of its particles (:func:`.design.spectrum_label`).
    settings : dict
        n_side, box_size (Mpc/h) and, where known, steps and a_start of its boxes.
    """

    name: str
    family: str
    values: np.ndarray
    number_density: np.ndarray
    truth: dict
    spectrum: str
    settings: dict


def model_family(model):
    """(family, tracer truths) of a study model, or a one-line error naming why not."""
    source = model.source
    if source in ("simulate", "snapshots"):
        return "matter", {}
    if source == "tag":
        tag = model.tag
        if tag.target_bias > 0 or tag.kernel != "cic":
            raise BullseyeError(
                f"model {model.name}: tags at a target bias or a {tag.kernel} kernel are not "
                "a calibrated family (the design tags at a fixed nu with the cic kernel)"
            )
        return "dense", {"nu": tag.nu}
    if source == "tracers":
        t = model.tracers
        if t.target_bias:
            raise BullseyeError(f"model {model.name}: tracers at a target bias are not calibrated")
        if t.kind == "hod_scaled":
            return "hod", t.parameters
        if t.kind == "lagrangian":
            family = "dense" if t.number_density is None else "lagrangian"
            return family, {"nu": t.parameters["nu"]}
        raise BullseyeError(
            f"model {model.name}: tracers of kind {t.kind!r} have no calibration "
            "(calibrated: hod_scaled, lagrangian, tags, the particles)"
        )
    raise BullseyeError(f"model {model.name}: a {source} model has no calibrated family")


def particles_of(model, config):
    """The cosmology and box settings of a model's particles: its own (simulated) or its
    snapshot's header (the first file's; snapshots of other codes carry them too).

    Returns
    -------
    dict
        ``omega_m``, ``omega_lambda``, ``sigma8`` (dimensionless, a = 1), ``spectrum``
        (:func:`.design.spectrum_label`), ``settings``: n_side, box_size (Mpc/h) and, where
        known, steps, a_start and the boxes' epoch ``a_end`` (a snapshot's scale factor).
    """
    particles = model.particles
    if particles.source == "simulate":
        sim = config.simulation
        return {
            "omega_m": particles.omega_m,
            "omega_lambda": particles.omega_lambda,
            "sigma8": particles.sigma8,
            "spectrum": spectrum_label(particles.spectrum, particles.gamma, particles.n_s),
            "settings": {
                **{k: getattr(sim, k) for k in ("n_side", "box_size", "steps", "a_start")},
                "a_end": sim.a_end,
            },
        }
    if particles.source != "snapshots":
        raise BullseyeError(f"model {model.name}: its particles have no known cosmology")
    with open_hdf5(particles.snapshots[0]) as f:
        a = {k: attribute_value(v) for k, v in f.attrs.items()}
    missing = [k for k in ("omega_m", "omega_lambda", "sigma8", "n_side", "box_size") if k not in a]
    if missing:
        raise BullseyeError(f"{particles.snapshots[0]}: no {missing[0]} in its header")
    spectrum = str(a.get("spectrum", "bbks"))
    return {
        "omega_m": float(a["omega_m"]),
        "omega_lambda": float(a["omega_lambda"]),
        "sigma8": float(a["sigma8"]),
        "spectrum": spectrum_label(spectrum, float(a.get("gamma", 0.225)), float(a.get("n_s", 1))),
        "settings": {
            **{k: a[k] for k in ("n_side", "box_size", "steps", "a_start") if k in a},
            **({"a_end": a["scale_factor"]} if "scale_factor" in a else {}),
        },
    }


def check_settings(settings, spec):
    """One-line error unless a model's boxes are the design's (same particles, box, steps,
    start and epoch; a snapshot without steps or a_start is checked on the rest)."""
    for key, got in settings.items():
        want = getattr(spec, key)
        if abs(float(got) - float(want)) > SETTINGS_TOLERANCE * abs(float(want)):
            raise BullseyeError(
                f"simulation.{key} = {got:g}, the calibration's boxes have {want:g}: "
                "the estimate would extrapolate"
            )


def model_data(run_dir, config, name, family=None):
    """The :class:`ModelData` of one finished model of a study.

    ``family``: read the model as data of that calibrated family although its tracers are
    not of it (a validation model outside the calibration, e.g. ``density`` or
    ``hod_decorated`` tracers estimated with the ``hod`` calibration); its truth is then the
    cosmology alone. Default: the model's own family (:func:`model_family`).
    """
    model = config.model(name)
    if family is None:
        family, tracer_truth = model_family(model)
    else:
        tracer_truth = {}
    particles = particles_of(model, config)
    if abs(particles["omega_m"] + particles["omega_lambda"] - 1.0) > 1e-6:
        raise BullseyeError(
            f"model {name}: Omega_m + Omega_Lambda = "
            f"{particles['omega_m'] + particles['omega_lambda']:g}; the calibration is of "
            "flat models"
        )
    summary = study_summaries(
        run_dir, config, models=[name], filling_factors=FILLING_FACTORS, kaiser=False
    )[name]
    tasks = plan(config)
    realizations = config.realizations_of(name)
    values, density = [], []
    for r in range(realizations):
        pole_file = Path(run_dir) / tasks[f"multipoles/{name}/r{r}"].output
        if not pole_file.exists():
            raise BullseyeError(f"{run_dir}: multipoles of {name} r{r} are not finished")
        with np.load(pole_file) as f:
            density.append(float(f["number_density_h3_mpc3"]))
        first = summary.values[r, : len(summary.names) - 1]  # kaiser_beta (NaN) dropped
        values.append([*first, *band_amplitudes(pole_file).values()])
    values = np.asarray(values, dtype=np.float64)
    if values.shape[1] != len(summary_names()) or not np.all(np.isfinite(values)):
        raise BullseyeError(f"{run_dir}: the summaries of {name} are not finished")
    truth = {"omega_m": particles["omega_m"], "sigma8": particles["sigma8"], **tracer_truth}
    return ModelData(
        name, family, values, np.asarray(density), truth, particles["spectrum"],
        particles["settings"],
    )  # fmt: skip
