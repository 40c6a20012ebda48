"""How far the estimator can be trusted beyond its coverage (issue 14, Validation).

Three studies of a frozen calibration, each written as a CSV by :func:`robustness`:

- :func:`precision_table`: sigma(f sigma8), sigma(f) and sigma(Omega_m) (half the 68%
  interval) of each statistic set for the paper's volume (3 boxes of 341.333 Mpc/h) and
  1 (Gpc/h)^3, from noiseless data (the emulator's mean at a fiducial point). The volume
  enters by covariance scaling only: the one-box covariance over volume / box volume,
  plus the emulator's error, which is kept (it does not shrink with volume); the same
  intervals with the emulator error removed show how much of the error is the
  emulator's. The ratios to the Kaiser beta's intervals answer "does the Bull's Eye add
  information beyond P2/P0, and how much".
- :func:`~.bias_models.alternative_bias_shifts`: tracers chosen by a rule the calibration
  never saw (friends-of-friends groups above a size; a final-density threshold) on
  held-out boxes, estimated as snapshots; the shift of f and Omega_m from the truth,
  also in units of the estimate's sigma.
- :func:`sensitivity`: d(estimate)/d(smoothing fraction) and d(estimate)/dGamma, the
  two setup quantities the calibration fixes rather than marginalises, by paired
  finite differences on the same boxes (common random numbers). The setup check is
  bypassed for that one quantity only: every other difference is still refused.
"""

import dataclasses
import math
import sys
import tomllib
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from ..study import config as config_module
from ..study.pipeline import run
from ..study.table_formats import write_csv
from . import grid as grid_module
from .bias_models import (
    BOX_COLUMNS,
    SHIFT_COLUMNS,
    SHIFT_QUANTITIES,
    alternative_bias_shifts,
    box_snapshots,
    mean_and_error,
)
from .calibration import as_calibration, default_calibration_path, model_of, study_data
from .estimate import ESTIMATES, DataSet, check_setup, estimate_rows, reordered, set_components
from .posterior import GRID_POINTS, PARAMETERS, posterior_summary
from .setup import setup_of
from .summaries import study_summaries

#: The volumes of the precision table, (Mpc/h)^3.
PRECISION_VOLUMES = {"paper: 3 boxes of 341.333 Mpc/h": 3 * 341.333**3, "1 (Gpc/h)^3": 1e9}
#: The fiducial point of the precision table (moved to the nearest inside the grid).
PRECISION_FIDUCIAL = {"omega_m": 0.3, "sigma8": 0.93, "b": 1.5}
#: The rows of the precision table: the estimate's, and the joint set with b known.
PRECISION_SETS = (*ESTIMATES, ("joint", True))
#: How the larger volumes are made, stated in every row.
SCALING_NOTE = (
    "covariance of one calibration box divided by volume_factor, plus h times it for the "
    "anchored level (h about 1 / the independent boxes near the anchors); emulator error "
    "kept (neither scales with volume)"
)
_SIGMAS = ("f_sigma8", "f", "omega_m")
PRECISION_COLUMNS = (
    "volume",
    "volume_mpc3_h3",
    "volume_factor",
    "statistics",
    "b_known",
    *(f"sigma_{q}" for q in _SIGMAS),
    *(f"sigma_{q}_no_emulator" for q in _SIGMAS),
    "ratio_f_sigma8_to_kaiser",
    "ratio_omega_m_to_kaiser",
    "ratio_f_sigma8_to_kaiser_b_known",
    "ratio_omega_m_to_kaiser_b_known",
    "omega_m_fiducial",
    "sigma8_fiducial",
    "b_fiducial",
    "scaling",
)
#: Zoom passes of a narrow posterior, and the window in 95% widths beyond each side.
ZOOM_PASSES = 3
ZOOM_MARGIN = 1.5


class _WithoutError:
    """An emulator whose predictions carry no error (its mean, sigma 0)."""

    def __init__(self, emulator):
        self._emulator = emulator

    def predict(self, params):
        mean, sigma = self._emulator.predict(params)
        return mean, np.zeros_like(sigma)


def without_emulator_error(model):
    """The :class:`~.posterior.CalibratedModel` with its emulator error set to zero."""
    return dataclasses.replace(model, emulator=_WithoutError(model.emulator))


def fiducial_point(model, fiducial=None):
    """(Omega_m, sigma8, b) of ``fiducial``, each moved to the nearest inside the ranges."""
    fiducial = {**PRECISION_FIDUCIAL, **(fiducial or {})}
    return {p: float(np.clip(fiducial[p], *model.ranges[p])) for p in PARAMETERS}


def zoomed_summary(model, data, components, volume_factor, fixed=None, points=GRID_POINTS):
    """:func:`~.posterior.posterior_summary` on a grid zoomed onto a narrow posterior.

    The grid spans the calibration's ranges; a posterior much narrower than its
    spacing would be quantised, so it is evaluated again on a window of each free
    parameter's 95% interval widened by ``ZOOM_MARGIN`` of its width on each side
    (about +-6 sigma for a Gaussian: the flat prior cut there removes ~1e-9 of the
    mass), clipped to the ranges, until the window stops shrinking.
    """
    priors = None
    # the first pass only finds the window: half the points
    coarse = tuple(max(5, n // 2 + 1) for n in points)
    summary = posterior_summary(model, data, components, volume_factor, fixed=fixed, points=coarse)
    for _ in range(ZOOM_PASSES):
        window, shrunk = {}, False
        for p, n in zip(PARAMETERS, coarse if priors is None else points, strict=True):
            if fixed and p in fixed:
                continue
            old = (priors or model.ranges)[p]
            # a posterior inside one cell still gets a window of a few cells
            width = max(summary[p]["hi95"] - summary[p]["lo95"], 2 * (old[1] - old[0]) / (n - 1))
            low = max(model.ranges[p][0], summary[p]["lo95"] - ZOOM_MARGIN * width)
            high = min(model.ranges[p][1], summary[p]["hi95"] + ZOOM_MARGIN * width)
            shrunk |= (high - low) < 0.7 * (old[1] - old[0])
            window[p] = (low, high)
        if not shrunk and priors is not None:
            break
        priors = {**(priors or {}), **window}
        summary = posterior_summary(
            model, data, components, volume_factor, fixed=fixed, priors=priors, points=points
        )
    return summary


def _half_width(summary, q):
    return 0.5 * (summary[q]["hi68"] - summary[q]["lo68"])


def precision_rows(model, box_size, fiducial=None, volumes=None, sets=PRECISION_SETS):
    """The rows of :data:`PRECISION_COLUMNS` (see :func:`precision_table`)."""
    volumes = PRECISION_VOLUMES if volumes is None else volumes
    point = fiducial_point(model, fiducial)
    mean, _ = model.emulator.predict(np.array([[point[p] for p in PARAMETERS]]))
    data = mean[0]
    plain = without_emulator_error(model)
    rows = []
    for label, volume in volumes.items():
        factor = float(volume) / float(box_size) ** 3
        if not factor > 0:
            raise BullseyeError(f"volume {label!r}: must be positive, got {volume}")
        block = []
        for statistic_set, b_known in sets:
            idx = model.component_indices(set_components(model.names, statistic_set))
            if not idx:
                continue
            fixed = {"b": point["b"]} if b_known else None
            kept = zoomed_summary(model, data, idx, factor, fixed)
            removed = zoomed_summary(plain, data, idx, factor, fixed)
            row = {"volume": label, "volume_mpc3_h3": float(volume), "volume_factor": factor}
            row.update(statistics=statistic_set, b_known=bool(b_known))
            for q in _SIGMAS:
                row[f"sigma_{q}"] = _half_width(kept, q)
                row[f"sigma_{q}_no_emulator"] = _half_width(removed, q)
            row.update({f"{p}_fiducial": point[p] for p in PARAMETERS}, scaling=SCALING_NOTE)
            block.append(row)
        _add_ratios(block)
        rows += block
    return rows


def _add_ratios(block):
    """sigma of each row over that of the Kaiser beta (b marginalised, and b known)."""
    reference = {r["b_known"]: r for r in block if r["statistics"] == "kaiser"}
    for row in block:
        for suffix, known in (("", False), ("_b_known", True)):
            ref = reference.get(known)
            for q in ("f_sigma8", "omega_m"):
                ratio = math.nan if ref is None else row[f"sigma_{q}"] / ref[f"sigma_{q}"]
                row[f"ratio_{q}_to_kaiser{suffix}"] = ratio


def precision_answer(rows):
    """One sentence per volume: the joint estimate's gain over the Kaiser beta alone."""
    lines = []
    for label in dict.fromkeys(r["volume"] for r in rows):
        block = {(r["statistics"], r["b_known"]): r for r in rows if r["volume"] == label}
        joint, joint_known = block.get(("joint", False)), block.get(("joint", True))
        if joint is None:
            continue
        text = (
            f"{label}: joint sigma(f sigma8) = {joint['sigma_f_sigma8']:.3g}, "
            f"{1 - joint['ratio_f_sigma8_to_kaiser']:+.0%} better than the Kaiser beta with b "
            f"marginalised; sigma(Omega_m) {1 - joint['ratio_omega_m_to_kaiser']:+.0%}"
        )
        if joint_known is not None:
            text += (
                f"; with b known, {1 - joint_known['ratio_f_sigma8_to_kaiser_b_known']:+.0%} "
                "in sigma(f sigma8) over the Kaiser beta with b known"
            )
        lines.append(text + f" ({SCALING_NOTE})")
    return lines


def precision_table(calibration, fiducial=None, volumes=None, output=None):
    """Intervals of each statistic set at large volumes, from noiseless data.

    Parameters
    ----------
    calibration : Calibration or path
    fiducial : dict, optional
        ``omega_m``, ``sigma8`` (of the mass), ``b``; default
        :data:`PRECISION_FIDUCIAL`, each moved to the nearest inside the calibration.
    volumes : dict, optional
        Label -> analysed volume in (Mpc/h)^3 (default :data:`PRECISION_VOLUMES`); the
        volume factor is volume / box_size^3 of the calibration's setup.
    output : path, optional
        CSV (:data:`PRECISION_COLUMNS`), written atomically.

    Returns
    -------
    dict
        ``rows`` (dicts of :data:`PRECISION_COLUMNS`; sigmas dimensionless) and
        ``answer`` (:func:`precision_answer`).
    """
    calibration = as_calibration(calibration)
    rows = precision_rows(model_of(calibration), calibration.setup.box_size, fiducial, volumes)
    if output is not None:
        write_csv(output, PRECISION_COLUMNS, rows)
    return {"rows": rows, "answer": precision_answer(rows)}


# --- sensitivity to what the calibration fixes --------------------------------------------

#: The smoothing fractions (lambda / r0) and spectrum shapes Gamma (h/Mpc) of the differences.
SMOOTHING_FRACTIONS = (0.4, 0.6)
GAMMAS = (0.20, 0.25)
#: The node simulated at each Gamma: Omega_m, sigma8 of the mass, tagging nu.
GAMMA_NODE = {"omega_m": 0.45, "sigma8": 0.93, "nu": 1.0}
#: Units of the derivatives, per parameter.
SENSITIVITY_UNITS = {"smoothing_fraction": "per unit lambda / r0", "gamma": "per h/Mpc"}
SENSITIVITY_COLUMNS = (
    "parameter",
    "low",
    "high",
    "statistics",
    "b_known",
    "quantity",
    "n_boxes",
    "median_low",
    "median_high",
    "derivative",
    "derivative_error",
    "units",
    "refused",
)


def finite_differences(parameter, low, high, estimates):
    """Paired finite differences d(median)/d(parameter) over boxes.

    Parameters
    ----------
    parameter : str
    low, high : float
        The two values of the parameter.
    estimates : dict
        value (``low`` or ``high``) -> {(box, statistic set, b known): {quantity: median}};
        a box counts where it has both values.

    Returns
    -------
    list of dict
        Rows of :data:`SENSITIVITY_COLUMNS`: mean over boxes of (high - low) / (high -
        low of the parameter), and its standard error (NaN for one box).
    """
    step = float(high) - float(low)
    if not step > 0:
        raise BullseyeError(f"{parameter}: need low < high, got {low}, {high}")
    rows = []
    lows, highs = estimates[low], estimates[high]
    keys = [k for k in lows if k in highs]
    for statistics, b_known in dict.fromkeys((k[1], k[2]) for k in keys):
        paired = [k for k in keys if (k[1], k[2]) == (statistics, b_known)]
        for q in SHIFT_QUANTITIES + ("f_sigma8",):
            a = np.array([lows[k][q] for k in paired], dtype=np.float64)
            b = np.array([highs[k][q] for k in paired], dtype=np.float64)
            derivative, error = mean_and_error((b - a) / step)
            rows.append(
                {
                    "parameter": parameter,
                    "low": float(low),
                    "high": float(high),
                    "statistics": statistics,
                    "b_known": b_known,
                    "quantity": q,
                    "n_boxes": len(paired),
                    "median_low": float(np.mean(a)),
                    "median_high": float(np.mean(b)),
                    "derivative": derivative,
                    "derivative_error": error,
                    "units": SENSITIVITY_UNITS.get(parameter, f"per unit {parameter}"),
                }
            )
    return rows


def _per_box_estimates(calibration, calibrated, run_dir, config, models, bypass, executor):
    """model -> {(realization, set, b known): {quantity: median}}, each box estimated alone,
    and the refusals (one line each).

    The setup check is that of :func:`bullseye.inference.estimate.check_setup` with the
    one quantity ``bypass`` taken as the calibration's (all else is still refused: such a
    model is left out and its refusal returned).
    """
    summaries = study_summaries(run_dir, config, models=models, executor=executor)
    out, refusals = {}, []
    for name in models:
        s = summaries[name]
        setup = setup_of(config, name).with_tracer_density(s.tracer_density)
        setup = dataclasses.replace(setup, **{bypass: getattr(calibration.setup, bypass)})
        values = reordered(s.values, s.names, calibration.names)
        try:
            check_setup(calibration, DataSet(name, values, None, setup))
        except BullseyeError as exc:
            refusals.append(str(exc))
            continue
        out[name] = {}
        for i, r in enumerate(np.asarray(s.realizations).tolist()):
            b = float(s.b[i]) if math.isfinite(s.b[i]) else None
            for row in estimate_rows(calibrated, values[i : i + 1], name, b=b):
                medians = {q: row[f"{q}_median"] for q in ("f", "f_sigma8", "omega_m")}
                out[name][(r, row["statistics"], row["b_known"])] = medians
    return out, refusals


def _grid_table(calibration):
    """The calibration config's ``[grid]`` table (kernel, nu, background)."""
    return tomllib.loads(calibration.provenance["config_toml"]).get("grid", {})


def _tag(value):
    return f"{value:.2f}".replace(".", "p")


def smoothing_study(calibration, boxes, fractions=SMOOTHING_FRACTIONS, nu=1.0):
    """The study re-slicing ``boxes`` (label, snapshot path) at each smoothing fraction.

    Each box is a snapshot model, tagged at ``nu`` (the calibration's kernel; None: all
    particles), with a view per smoothing fraction. Returns (RunConfig, {fraction:
    [view names]}).
    """
    kernel = _grid_table(calibration).get("kernel", "cic")
    data = study_data(calibration)
    models, views = [], {x: [] for x in fractions}
    for i, (_, path) in enumerate(boxes):
        name = f"box{i}"
        models.append({"name": name, "snapshots": [str(Path(path).resolve())]})
        tagged = name if nu is None else f"{name}_nu{_tag(nu)}"
        if nu is not None:
            models.append({"name": tagged, "tag": {"of": name, "nu": nu, "kernel": kernel}})
        for x in fractions:
            view = f"{tagged}_sf{_tag(x)}"
            models.append({"name": view, "view_of": tagged, "slicing": {"smoothing_fraction": x}})
            views[x].append(view)
    data["models"] = models
    return config_module.from_dict(data), views


def gamma_study(calibration, gammas=GAMMAS, node=None, realizations=6):
    """One node simulated at each Gamma (same seeds: common random numbers), tagged at nu.

    Returns (RunConfig, {gamma: tagged model name}).
    """
    node = {**GAMMA_NODE, **(node or {})}
    grid = _grid_table(calibration)
    flat = grid.get("background", "flat") == "flat"
    data = study_data(calibration)
    models, tagged = [], {}
    for g in gammas:
        name = f"gamma{_tag(g)}"
        models.append(
            {
                "name": name,
                "omega_m": node["omega_m"],
                "omega_lambda": round(1.0 - node["omega_m"], 12) if flat else 0.0,
                "sigma8": node["sigma8"],
                "gamma": float(g),
                "realizations": int(realizations),
                "seed_group": "sensitivity",
            }
        )
        tagged[g] = f"{name}_nu{_tag(node['nu'])}"
        kernel = grid.get("kernel", "cic")
        models.append({"name": tagged[g], "tag": {"of": name, "nu": node["nu"], "kernel": kernel}})
    data["models"] = models
    return config_module.from_dict(data), tagged


def _differences(parameter, values, per_model):
    """Re-key per-model estimates by parameter value and box; the finite differences."""
    estimates = {}
    for value, names in values.items():
        estimates[value] = {}
        for i, name in enumerate(names):
            for (r, statistics, b_known), medians in per_model.get(name, {}).items():
                estimates[value][(f"{i}/{r}", statistics, b_known)] = medians
    low, high = sorted(values)
    return finite_differences(parameter, low, high, estimates)


def sensitivity(
    calibration,
    run_dir,
    config=None,
    out_dir=None,
    n_boxes=3,
    fractions=SMOOTHING_FRACTIONS,
    gammas=GAMMAS,
    gamma_node=None,
    realizations=6,
    nu=1.0,
    executor=None,
    quiet=True,
):
    """Shift of the estimate per unit smoothing fraction and per unit Gamma.

    (a) ``n_boxes`` boxes of ``run_dir`` (realization 0 of its first simulated models),
    tagged at ``nu`` (None: all particles), re-sliced at each of ``fractions``;
    (b) :data:`GAMMA_NODE` simulated at each of ``gammas`` with ``realizations`` boxes,
    the same seeds at each Gamma. Every box is estimated alone, with the setup check
    bypassed for the varied quantity only (a box refused for anything else is left out
    and its refusal given in the ``refused`` column); the derivative is the mean over
    boxes of the paired difference of the posterior medians over the parameter step
    (:func:`finite_differences`). Both studies are ordinary resumable runs in
    ``out_dir`` (default ``<run_dir>/robustness/sensitivity``).

    Returns
    -------
    list of dict
        Rows of :data:`SENSITIVITY_COLUMNS`.
    """
    run_dir = Path(run_dir)
    config = config or config_module.load(run_dir / "config.toml")
    calibration = as_calibration(calibration)
    calibrated = model_of(calibration)
    work = Path(out_dir or run_dir / "robustness" / "sensitivity")
    boxes = [(label, path) for label, _, _, path in box_snapshots(run_dir, config)][:n_boxes]
    rows = []
    studies = (
        ("smoothing_fraction", smoothing_study(calibration, boxes, fractions, nu), "smoothing"),
        ("gamma", gamma_study(calibration, gammas, gamma_node, realizations), "gamma"),
    )
    for parameter, (study, values), directory in studies:
        run(study, work / directory, executor=executor, quiet=quiet, collect=False)
        values = {k: v if isinstance(v, list) else [v] for k, v in values.items()}
        names = [n for names in values.values() for n in names]
        per_model, refusals = _per_box_estimates(
            calibration, calibrated, work / directory, study, names, parameter, executor
        )
        new = _differences(parameter, values, per_model)
        note = f"{len(refusals)} of {len(names)} models: {refusals[0]}" if refusals else ""
        if not new:  # every box refused: one row that says so
            new = [{"parameter": parameter, "n_boxes": 0}]
        rows += [{**r, "refused": note} for r in new]
    return rows


# --- the outputs of ``bullseye validate --robustness`` -------------------------------------


def _write(path, columns, rows):
    write_csv(path, columns, [{c: r.get(c) for c in columns} for r in rows])


def held_out_dir(config_path=None, out_dir=None):
    """The run directory :func:`bullseye.inference.validate.validate` uses for its boxes."""
    if out_dir is not None:
        return Path(out_dir)
    config = grid_module.held_out_config(grid_module.load_spec(config_path))
    return Path(f"bullseye-validation-{config.hash()[:12]}")


def robustness(calibration_path, held_out_run_dir, config=None, executor=None, quiet=True):
    """Write ``validation/precision.csv``, ``alternative_bias.csv`` (and
    ``alternative_bias_boxes.csv``) and ``sensitivity.csv`` in the held-out run directory.

    Returns
    -------
    dict
        ``precision`` (with ``answer``), ``alternative_bias``, ``sensitivity``.
    """
    run_dir = Path(held_out_run_dir)
    directory = run_dir / "validation"
    directory.mkdir(parents=True, exist_ok=True)
    calibration = as_calibration(calibration_path or default_calibration_path())
    precision = precision_table(calibration, output=directory / "precision.csv")
    with atomic_path(directory / "precision.txt") as tmp:
        Path(tmp).write_text("\n".join(precision["answer"]) + "\n")
    _say("robustness: precision table written", quiet)
    shifts = alternative_bias_shifts(run_dir, config, calibration, executor=executor)
    _write(directory / "alternative_bias_boxes.csv", BOX_COLUMNS, shifts["boxes"])
    _write(directory / "alternative_bias.csv", SHIFT_COLUMNS, shifts["summary"])
    _say("robustness: alternative bias written", quiet)
    rows = sensitivity(calibration, run_dir, config, executor=executor, quiet=quiet)
    _write(directory / "sensitivity.csv", SENSITIVITY_COLUMNS, rows)
    return {"precision": precision, "alternative_bias": shifts, "sensitivity": rows}


def _say(message, quiet):
    if not quiet:
        print(message, file=sys.stderr, flush=True)
