"""Tracers chosen by a bias model the calibration never saw, and how far they move the estimate.

Issue 14 asks for "a bias model that is not in the calibration": the calibration's tracers
are Lagrangian-threshold subsets (the ``lagrangian`` tracer kind). Here, on held-out
boxes, the tracers of two other kinds of the registry (:mod:`bullseye.tracers.registry`):
(a) ``fof``, the particles of friends-of-friends groups above a size (Davis et al. 1985,
ApJ 292, 371; linking length 0.2 of the mean interparticle spacing) and (b) ``density``,
the same fraction of particles of highest final real-space density, are written as
snapshots of those tracers only and estimated as any snapshot is
(:func:`alternative_bias_shifts`). Their tracer kind is refused by a calibration on
Lagrangian tags; this study estimates them on purpose and checks the rest of the setup.
"""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from ..fields.bias import measure_tracer_bias
from ..snapshots.format import read_snapshot, write_snapshot
from ..study import config as config_module
from ..study import rundir
from ..study.tasks import plan
from ..tracers.fof_members import MIN_GROUP_SIZE
from ..tracers.registry import make_tracers
from .calibration import as_calibration, model_of
from .estimate import check_setup, estimate_rows, run_dir_datasets, snapshot_run
from .posterior import growth_rate

#: Columns of the per-box rows and of the summary of :func:`alternative_bias_shifts`.
SHIFT_QUANTITIES = ("f", "omega_m")
BOX_COLUMNS = (
    "tracers",
    "box",
    "statistics",
    "b_known",
    "setup",
    "min_group_size",
    "tracer_fraction",
    "tracer_density",
    "b_measured",
    "b_inside_calibration",
    "omega_m_true",
    "sigma8_true",
    "f_true",
    *(f"{q}_{s}" for q in SHIFT_QUANTITIES for s in ("median", "lo68", "hi68", "shift", "z")),
)
SHIFT_COLUMNS = (
    "tracers",
    "statistics",
    "b_known",
    "n_boxes",
    "n_refused",
    "b_mean",
    *(f"{q}_{s}" for q in SHIFT_QUANTITIES for s in ("shift", "shift_error", "z", "z_error")),
)


def tracer_snapshot(snapshot, tracers):
    """The snapshot of a tracer set drawn from ``snapshot``: the tracers' positions and
    velocities with the parent's attributes and its tracer kind (``tracer_kind``, which
    the estimator's setup check reads)."""
    return dataclasses.replace(
        snapshot,
        position=tracers.position,
        velocity=tracers.velocity,
        id=np.arange(tracers.n_tracers, dtype=np.uint64),
        delta_linear=None,
        attrs={**snapshot.attrs, "tracer_kind": tracers.provenance["kind"]},
    )


def box_snapshots(run_dir, config, boxes=None):
    """(label, model, realization, snapshot path) of finished simulated boxes of a study.

    Default: realization 0 of every simulated model (one box per held-out node).
    """
    tasks = plan(config)
    if boxes is None:
        boxes = [(m.name, 0) for m in config.models if m.source == "simulate"]
    out = []
    for model, r in boxes:
        task = tasks.get(f"simulate/{model}/r{r}")
        if task is None:
            raise BullseyeError(f"{model} r{r}: not a simulated box of {run_dir}")
        if not rundir.is_done(run_dir, task):
            raise BullseyeError(f"{model} r{r}: its simulation is not finished in {run_dir}")
        out.append((f"{model}_r{r}", config.model(model), r, Path(run_dir) / task.output))
    return out


def _tracer_sets(path, directory, min_group_size):
    """Write (once) the FoF and density-threshold tracer snapshots of one box.

    Returns tracer kind -> (subset snapshot path, record dict: fraction, b, sizes).
    """
    record_file = directory / f"{path.stem}.json"
    files = {kind: directory / f"{path.stem}_{kind}.h5" for kind in ("fof", "density")}
    if record_file.exists() and all(f.exists() for f in files.values()):
        record = json.loads(record_file.read_text())
        if record.get("min_group_size") == int(min_group_size):
            return {kind: (files[kind], record[kind]) for kind in files}
    snapshot = read_snapshot(path, load_initial_conditions=False)
    fof = make_tracers(snapshot, "fof", min_group_size=int(min_group_size))
    fraction = fof.n_tracers / snapshot.n_particles
    sets = {"fof": fof, "density": make_tracers(snapshot, "density", fraction=fraction)}
    record = {"min_group_size": int(min_group_size)}
    for kind, tracers in sets.items():
        bias = measure_tracer_bias(snapshot, tracers)
        write_snapshot(files[kind], tracer_snapshot(snapshot, tracers))
        record[kind] = {
            "tracer_fraction": tracers.n_tracers / snapshot.n_particles,
            "b_sigma8": float(bias["b_sigma8"]),
        }
    with atomic_path(record_file) as tmp:
        Path(tmp).write_text(json.dumps(record, indent=1))
    return {kind: (files[kind], record[kind]) for kind in files}


def _truth(model, background):
    parent = model.particles
    f = float(growth_rate(np.array([parent.omega_m]), background)[0])
    return {"omega_m": parent.omega_m, "sigma8": parent.sigma8, "f": f}


def _shift_row(base, row, truth):
    """``base`` with the estimate of one statistic set and its shift from the truth."""
    out = {**base, "statistics": row["statistics"], "b_known": row["b_known"]}
    for q in SHIFT_QUANTITIES:
        sigma = 0.5 * (row[f"{q}_hi68"] - row[f"{q}_lo68"])
        out.update({f"{q}_{s}": row[f"{q}_{s}"] for s in ("median", "lo68", "hi68")})
        out[f"{q}_shift"] = row[f"{q}_median"] - truth[q]
        out[f"{q}_z"] = out[f"{q}_shift"] / sigma if sigma > 0 else math.nan
    return out


def _estimate_tracers(label, kind, path, record, truth, calibration, calibrated, work, executor):
    """The rows of one tracer snapshot (one per statistic set; one refused row if refused)."""
    work_dir = work / f"{label}_{kind}"
    run_dir = snapshot_run([path], calibration, work_dir, executor, tracer_kind=False)
    dataset = run_dir_datasets(run_dir, calibration, ["data"], executor, tracer_kind=False)[0]
    density = dataset.setup.tracer_density
    low, high = calibrated.ranges["b"]
    base = {
        "tracers": kind,
        "box": label,
        "tracer_fraction": record["tracer_fraction"],
        "tracer_density": density[0] if density else math.nan,
        "b_measured": record["b_sigma8"],
        # outside the nodes' b the prior stops at the edge and the emulator would extrapolate
        "b_inside_calibration": low <= record["b_sigma8"] <= high,
        **{f"{q}_true": truth[q] for q in ("omega_m", "sigma8", "f")},
    }
    try:
        # these tracers' kind is not the calibration's by design; the rest must match
        check_setup(calibration, dataset, tracer_kind=False)
    except BullseyeError as exc:
        return [{**base, "statistics": "", "b_known": False, "setup": f"refused: {exc}"}]
    rows = estimate_rows(calibrated, dataset.values, label, b=record["b_sigma8"])
    return [_shift_row({**base, "setup": "accepted"}, row, truth) for row in rows]


def shift_summary(rows):
    """Per (tracers, statistic set, b known): mean shift of f and Omega_m and its error."""
    out = []
    keys = dict.fromkeys((r["tracers"], r["statistics"], r["b_known"]) for r in rows)
    for tracers, statistics, b_known in keys:
        group = [
            r
            for r in rows
            if (r["tracers"], r["statistics"], r["b_known"]) == (tracers, statistics, b_known)
        ]
        accepted = [r for r in group if r["setup"] == "accepted"]
        row = {"tracers": tracers, "statistics": statistics, "b_known": b_known}
        row.update(n_boxes=len(accepted), n_refused=len(group) - len(accepted))
        row["b_mean"] = float(np.mean([r["b_measured"] for r in group]))
        for q in SHIFT_QUANTITIES:
            for column in ("shift", "z"):
                values = np.array([r[f"{q}_{column}"] for r in accepted], dtype=np.float64)
                mean, error = mean_and_error(values)
                row[f"{q}_{column}"], row[f"{q}_{column}_error"] = mean, error
        out.append(row)
    return out


def mean_and_error(values):
    values = values[np.isfinite(values)]
    if not len(values):
        return math.nan, math.nan
    error = values.std(ddof=1) / math.sqrt(len(values)) if len(values) > 1 else math.nan
    return float(values.mean()), float(error)


def alternative_bias_shifts(
    held_out_run_dir,
    config,
    calibration,
    out_dir=None,
    boxes=None,
    min_group_size=MIN_GROUP_SIZE,
    executor=None,
):
    """Shifts of f and Omega_m for tracers of a bias model the calibration never saw.

    On each box (default: realization 0 of every held-out node), (a) the particles of
    friends-of-friends groups of at least ``min_group_size`` members (linking length
    :data:`bullseye.tracers.fof_members.LINKING_LENGTH` of the mean interparticle
    spacing) and (b) the same fraction of particles of highest final real-space density
    (:func:`bullseye.tracers.density.density_tracers`), both tracer kinds of the registry,
    are written as snapshots of those tracers only, sliced and measured with the
    calibration's settings (:func:`bullseye.inference.estimate.snapshot_run`) and
    estimated; b is measured (sigma8 ratio, :func:`bullseye.fields.bias.measure_tracer_bias`)
    and used for the b-known rows. A tracer set whose setup the calibration refuses
    (e.g. a tracer density outside its range) gets one row saying so and no estimate.
    Resumable: the tracer files and their run directories are kept in ``out_dir``.

    Parameters
    ----------
    held_out_run_dir : path
        The held-out study's run directory (its simulations finished).
    config : RunConfig or None
        The held-out study (default: the run directory's ``config.toml``).
    calibration : Calibration or path
    out_dir : path, optional
        Default ``<held_out_run_dir>/robustness/alternative_bias``.
    boxes : list of (model, realization), optional
    min_group_size : int
        Particles.
    executor : Executor, optional

    Returns
    -------
    dict
        ``boxes``: rows of :data:`BOX_COLUMNS`; ``summary``: rows of
        :data:`SHIFT_COLUMNS` (shifts dimensionless; z in units of the estimate's
        half 68% width).
    """
    run_dir = Path(held_out_run_dir)
    config = config or config_module.load(run_dir / "config.toml")
    calibration = as_calibration(calibration)
    calibrated = model_of(calibration)
    work = Path(out_dir or run_dir / "robustness" / "alternative_bias")
    (work / "tracers").mkdir(parents=True, exist_ok=True)
    rows = []
    for label, model, _, path in box_snapshots(run_dir, config, boxes):
        truth = _truth(model, calibrated.background)
        for kind, (file, record) in _tracer_sets(path, work / "tracers", min_group_size).items():
            new = _estimate_tracers(
                label, kind, file, record, truth, calibration, calibrated, work, executor
            )
            rows += [{**r, "min_group_size": int(min_group_size)} for r in new]
    return {"boxes": rows, "summary": shift_summary(rows)}
