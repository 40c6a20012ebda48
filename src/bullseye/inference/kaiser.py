"""The Kaiser beta of one box's tracers in redshift space, the standard estimator's summary.

Per box (a snapshot, or its tagged particles), the tracers' multipoles along each box
axis are those of :func:`bullseye.fields.box_multipoles.box_multipoles` (CIC window
divided out; in a study, the outputs of its ``multipoles`` stage,
:mod:`bullseye.study.tasks`), and beta = f / b is found by inverting the linear Kaiser
(1987) ratio P2/P0 over the shells up to ``k_max`` (the ratio inversion, ``beta_ratio``,
of :func:`bullseye.fields.multipoles.kaiser_beta`); the box's beta is that of P2/P0
averaged over the three lines of sight (one inversion, which a noisy axis's ratio
outside Kaiser's range does not turn into NaN).

``k_max`` is :data:`K_MAX` = 0.1 h/Mpc by default: the scale below which the study
measures b (:func:`bullseye.fields.bias.bias_k_max`), so that beta and b see the
same modes, and the usual upper end of linear Kaiser at z = 0. In a 170.667 Mpc/h
box that is the two shells at k_f and 2 k_f (k_f = 0.0368 h/Mpc); beta at
:data:`EXTRA_K_MAX` is kept beside it (``beta_by_k_max``) at no extra cost, so a
calibration may choose another without measuring again. The Poisson noise is
subtracted for tagged subsets only: particles that started on a lattice have far
less than Poisson noise at low k (as for the measured b, :mod:`bullseye.fields.bias`).

The multipoles are measured up to 0.2 h/Mpc (:data:`bullseye.fields.box_multipoles.K_MAX`,
the largest of :data:`EXTRA_K_MAX`), exactly as this module measured them for itself
before the stage, so every beta is the one it gave then, bit for bit. Its own cache
(``RUN_DIR/inference/kaiser/<model>_r<r>.json``, keyed by :func:`legacy_key`) held betas,
not multipoles, so the stage cannot take it over: in a run directory made before the stage,
each box whose snapshot is still there is measured once more (about a second a box at
128^3). The old keys are kept for reading only, for the boxes whose snapshots were deleted
once measured (retired anchor sets): their cached beta, made by the same code, is used;
nothing writes that cache any more.
"""

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np

from .._errors import BullseyeError

#: Default upper end of the P2/P0 shells, h/Mpc (module docstring).
K_MAX = 0.1
#: Further k_max (h/Mpc) whose beta is stored beside the default one.
EXTRA_K_MAX = (0.15, 0.2)
#: Lines of sight of the box average.
AXES = ("x", "y", "z")
#: The estimator's name and numbers' version in the keys of the old cache (read only).
LEGACY_ESTIMATOR = "beta_ratio of P2/P0 averaged over the lines of sight; noise off tagged sets"
LEGACY_VERSION = "0.5.0"
LEGACY_CACHE_DIR = Path("inference") / "kaiser"


def read_box_tags(tags_path, ids):
    """The tags of the particles ``ids`` (bool, in that order) from a tag file.

    ``tags_path`` is a study's bias output (``bias/<model>_r<r>.npz``: arrays ``tags``
    and ``id``) or a ``bullseye bias`` tag file (HDF5, :func:`bullseye.fields.bias.read_tags`).
    """
    from ..fields.bias import read_tags

    path = Path(tags_path)
    if path.suffix != ".npz":
        return read_tags(path, ids)
    try:
        with np.load(path) as f:
            tags, file_ids = f["tags"].astype(bool), f["id"].astype(np.uint64)
    except FileNotFoundError:
        raise BullseyeError(f"{path}: no such file") from None
    except (OSError, KeyError, ValueError) as exc:
        raise BullseyeError(f"{path}: not a bias output with tags and id ({exc})") from None
    ids = np.asarray(ids, dtype=np.uint64)
    if file_ids.shape == ids.shape and np.array_equal(file_ids, ids):
        return tags
    order = np.argsort(file_ids, kind="stable")
    where = np.searchsorted(file_ids[order], ids)
    where = np.minimum(where, len(order) - 1)
    if not np.array_equal(file_ids[order][where], ids):
        raise BullseyeError(f"{path}: its particle ids are not those of the snapshot")
    return tags[order][where]


def box_kaiser_beta(
    snapshot_path,
    tags_path=None,
    model_name=None,
    k_max=K_MAX,
    axes=AXES,
    cell_size=None,
    subtract_shot_noise=None,
):
    """beta from P2/P0 of one box's tracers, averaged over lines of sight.

    Parameters
    ----------
    snapshot_path : path
        The box (:func:`bullseye.snapshots.format.read_snapshot`).
    tags_path : path, optional
        Its tags (:func:`read_box_tags`); None: all particles are tracers.
    model_name : str, optional
        Recorded in the result.
    k_max : float
        Last shell centre, h/Mpc (default :data:`K_MAX`).
    axes : sequence of {"x", "y", "z"}
        Lines of sight averaged over.
    cell_size : float, optional
        Mesh cell, Mpc/h; default the particle grid.
    subtract_shot_noise : bool, optional
        Default: for tagged subsets only (module docstring).

    Returns
    -------
    dict
        ``beta`` (dimensionless: from P2/P0 averaged over ``axes``), ``beta_error``
        (the mean of the axes' Gaussian P2/P0 errors carried through: an upper bound,
        since the axes share the box's modes), ``ratio`` (the mean P2/P0),
        ``beta_axes`` and ``beta_error_axes`` (each axis's own inversion), ``k_max``
        (h/Mpc), ``n_modes`` (independent modes per axis below k_max), ``beta_by_k_max``
        (k_max as text -> beta, at :data:`EXTRA_K_MAX` too), ``n_tracers``,
        ``number_density`` (tracers per (Mpc/h)^3), ``box_size`` (Mpc/h), ``n_mesh``,
        ``shot_noise_subtracted``, ``axes``, ``model``, ``snapshot``, ``tags``,
        ``seconds`` (wall time of the snapshot's measurement, all its tracer sets).
    """
    options = {"k_max": k_max, "axes": axes, "cell_size": cell_size}
    options["subtract_shot_noise"] = subtract_shot_noise
    return snapshot_kaiser_betas(snapshot_path, [tags_path], [model_name], **options)[0]


def snapshot_kaiser_betas(
    snapshot_path,
    tags_paths,
    model_names=None,
    k_max=K_MAX,
    axes=AXES,
    cell_size=None,
    subtract_shot_noise=None,
):
    """:func:`box_kaiser_beta` of several tracer sets of one snapshot (all particles and
    tagged subsets: None or a tag file each), reading it once. Each result is the one
    :func:`box_kaiser_beta` gives alone."""
    from ..fields.box_multipoles import K_MAX as POLES_K_MAX
    from ..fields.box_multipoles import box_multipoles
    from ..tracers.tracer_file import is_tracer_file, read_points

    start = time.perf_counter()
    snapshot = read_points(snapshot_path)
    if subtract_shot_noise is None and is_tracer_file(snapshot_path):
        subtract_shot_noise = True  # drawn tracers: like a tagged set, Poisson noise comes off
    k_values = kaiser_k_values(k_max, snapshot.box_size)
    poles_k_max = max(POLES_K_MAX, float(k_values.max()))  # 0.2 unless asked for more
    model_names = [None] * len(tags_paths) if model_names is None else list(model_names)
    measured = []
    for path in tags_paths:
        tags = None if path is None else read_box_tags(path, snapshot.id)
        if tags is not None and not tags.any():
            raise BullseyeError(f"{path}: no particle is tagged: the biased field is empty")
        options = dict(cell_size=cell_size, subtract_shot_noise=subtract_shot_noise)
        measured.append(box_multipoles(snapshot, tags, axes, poles_k_max, **options))
    seconds = round(time.perf_counter() - start, 3)
    out = []
    for box, path, name in zip(measured, tags_paths, model_names, strict=True):
        provenance = {"model": name, "snapshot": str(snapshot_path)}
        provenance.update(tags=None if path is None else str(path), seconds=seconds)
        out.append(kaiser_from_multipoles(box, k_max, provenance))
    return out


def kaiser_k_values(k_max, box_size):
    """The k_max values (h/Mpc, ascending) of one box's betas: ``k_max`` and those of
    :data:`EXTRA_K_MAX` above the box's fundamental mode (a one-line error for a
    ``k_max`` below it)."""
    from ..fields.multipoles import check_k_max

    box = float(box_size)
    check_k_max([k_max], box, name="k_max")
    extra = [k for k in EXTRA_K_MAX if k * (1 + 1e-12) >= 2 * np.pi / box]  # above k_f
    return np.unique(np.array([float(k_max), *extra]))


def kaiser_from_multipoles(box, k_max=K_MAX, provenance=None):
    """The Kaiser beta of one box from its multipoles along each line of sight.

    Parameters
    ----------
    box : dict
        :func:`bullseye.fields.box_multipoles.box_multipoles`'s result: ``poles`` (axis ->
        Multipoles) measured up to ``k_max`` (h/Mpc), at least the largest
        :func:`kaiser_k_values`, and ``n_tracers``, ``number_density``, ``box_size``,
        ``n_mesh``, ``shot_noise_subtracted``.
    k_max : float
        Last shell centre of the beta, h/Mpc.
    provenance : dict, optional
        Added to the result (``model``, ``snapshot``, ``tags``, ``seconds``).

    Returns
    -------
    dict
        As :func:`box_kaiser_beta`.
    """
    from ..fields.multipoles import kaiser_beta

    k_values = kaiser_k_values(k_max, box["box_size"])
    primary = int(np.flatnonzero(np.isclose(k_values, float(k_max), rtol=1e-12))[0])
    if k_values.max() > box["k_max"] * (1 + 1e-12):
        raise BullseyeError(
            f"k_max {k_values.max():g} h/Mpc: the multipoles were kept up to {box['k_max']:g} h/Mpc"
        )
    per_axis = [kaiser_beta(poles, k_values, fit=False) for poles in box["poles"].values()]
    beta, error = _mean_ratio_beta(per_axis, primary)
    result = {
        "beta": beta,
        "beta_error": error,
        "ratio": float(np.mean([b["ratio"][primary] for b in per_axis])),
        "beta_axes": [float(b["beta_ratio"][primary]) for b in per_axis],
        "beta_error_axes": [float(b["beta_ratio_error"][primary]) for b in per_axis],
        "k_max": float(k_max),
        "n_modes": int(per_axis[0]["n_modes"][primary]),
        "beta_by_k_max": {
            f"{k:g}": _mean_ratio_beta(per_axis, i)[0] for i, k in enumerate(k_values)
        },
        "n_tracers": int(box["n_tracers"]),
        "number_density": float(box["number_density"]),
        "box_size": float(box["box_size"]),
        "n_mesh": int(box["n_mesh"]),
        "shot_noise_subtracted": bool(box["shot_noise_subtracted"]),
        "axes": list(box["poles"]),
    }
    result.update(provenance or {})
    return result


def _mean_ratio_beta(per_axis, i):
    """(beta, error) from P2/P0 averaged over the lines of sight (row ``i`` of each
    axis's :func:`~bullseye.fields.multipoles.kaiser_beta`). The error is the mean of the
    axes' P2/P0 errors carried through the Kaiser relation: an upper bound, since the
    axes share the box's modes. NaN when the mean ratio is outside Kaiser's range."""
    from ..fields.multipoles import beta_from_ratio, kaiser_ratio

    ratio = float(np.mean([b["ratio"][i] for b in per_axis]))
    ratio_error = float(np.mean([b["ratio_error"][i] for b in per_axis]))
    beta = float(beta_from_ratio(ratio))
    if not np.isfinite(beta):
        return math.nan, math.nan
    step = 1e-6 * max(1.0, abs(beta))  # d(P2/P0)/d(beta), central difference
    slope = float(kaiser_ratio(beta + step) - kaiser_ratio(beta - step)) / (2 * step)
    return beta, ratio_error / slope


def study_multipole_tasks(config, tasks=None, models=None):
    """(model, realization) -> the name of the multipoles task of its tracers.

    A view's boxes are those of the model it views (the same tracers, one task), listed
    under the view's name. ``models`` restricts the list (names; default every model).
    """
    from ..study.tasks import plan

    tasks = plan(config) if tasks is None else tasks
    wanted = set(config.model_names if models is None else models)
    boxes = {}
    for model in config.models:
        if model.name not in wanted:
            continue
        for r in range(config.realizations_of(model.name)):
            name = f"multipoles/{model.root.name}/r{r}"
            if name in tasks:  # else left out by the plan (no initial conditions to tag)
                boxes[(model.name, r)] = name
    return boxes


def legacy_key(k_max, axes, input_keys):
    """The old cache's key of a box: sha256 of the estimator, its parameters (k_max h/Mpc,
    lines of sight, the particle grid's cell), its inputs' task keys and its version."""
    params = {"k_max": float(k_max), "axes": list(axes), "cell_size": None}
    text = json.dumps(
        {
            "estimator": LEGACY_ESTIMATOR,
            "params": params,
            "inputs": list(input_keys),
            "version": LEGACY_VERSION,
        },
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(text.encode()).hexdigest()


def legacy_cached_beta(run_dir, tasks, task, k_max=K_MAX, axes=AXES):
    """The old cache's beta of the box of multipoles task ``task``, or None when there is
    none of its key (module docstring)."""
    p = task.params
    path = Path(run_dir) / LEGACY_CACHE_DIR / f"{p['model']}_r{int(p['realization'])}.json"
    try:
        entry = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    key = legacy_key(k_max, axes, [tasks[ref].key for ref in task.inputs])
    return entry.get("result") if entry.get("key") == key else None


def run_missing(run_dir, tasks, names, executor=None):
    """Run the tasks ``names`` that are not done in ``run_dir`` (their inputs must be),
    through ``executor`` (default this process), as :func:`bullseye.study.pipeline.run`
    runs a stage; returns the names run."""
    from ..study import rundir
    from ..study.executor import InlineExecutor

    executor = executor or InlineExecutor()
    todo = [tasks[n] for n in dict.fromkeys(names) if not rundir.is_done(run_dir, tasks[n])]
    items = [
        (str(run_dir), t, [rundir.input_path(run_dir, tasks, r) for r in t.inputs], None)
        for t in todo
    ]
    for i, record in executor.map_unordered(rundir.execute_task, items):
        rundir.write_record(run_dir, todo[i], record)  # here, never in a worker
    return [t.name for t in todo]


def study_kaiser_betas(run_dir, config, models=None, executor=None, k_max=K_MAX, axes=AXES):
    """The Kaiser beta of every box of a study, from its ``multipoles`` stage.

    Parameters
    ----------
    run_dir : path
        The study's run directory (its snapshots and bias outputs must exist).
    config : RunConfig
        The study.
    models : sequence of str, optional
        Only these models.
    executor : bullseye.study.executor.Executor, optional
        Where the multipoles tasks not yet done are run (default this process).
    k_max : float
        As :func:`box_kaiser_beta`, h/Mpc; at most the stage's 0.2 h/Mpc.
    axes : sequence of {"x", "y", "z"}
        Lines of sight averaged over (of the stage's three).

    Returns
    -------
    dict
        (model, realization) -> :func:`box_kaiser_beta`'s dict. A view shares the
        multipoles of the model it views.
    """
    from ..fields.box_multipoles import read_box_multipoles
    from ..study import rundir
    from ..study.tasks import plan

    tasks = plan(config)
    boxes = study_multipole_tasks(config, tasks, models)
    found, runnable = {}, []
    for name in dict.fromkeys(boxes.values()):
        task = tasks[name]
        if rundir.is_done(run_dir, task) or all(
            rundir.is_done(run_dir, tasks[ref]) for ref in task.inputs
        ):
            runnable.append(name)
        elif (cached := legacy_cached_beta(run_dir, tasks, task, k_max, axes)) is not None:
            found[name] = cached
        else:
            raise BullseyeError(f"{name}: its snapshot or tags are gone, and no beta is cached")
    run_missing(run_dir, tasks, runnable, executor)
    for name in runnable:
        task = tasks[name]
        output = Path(run_dir) / task.output
        poles, scalars = read_box_multipoles(output)
        missing = [a for a in axes if a not in poles]
        if missing:
            raise BullseyeError(f"axes: {', '.join(missing)} not among the stage's {list(poles)}")
        box = {
            "poles": {a: poles[a] for a in axes},
            "n_tracers": scalars["n_tracers"],
            "number_density": scalars["number_density_h3_mpc3"],
            "box_size": scalars["box_size_mpc_h"],
            "n_mesh": scalars["n_mesh"],
            "shot_noise_subtracted": scalars["shot_noise_subtracted"],
            "k_max": scalars["k_max_h_mpc"],
        }
        inputs = [rundir.input_path(run_dir, tasks, r) for r in task.inputs]
        record = rundir.read_record(rundir.record_path(output)) or {}
        provenance = {"model": task.params["model"], "snapshot": inputs[0]}
        provenance.update(tags=inputs[1] if len(inputs) > 1 else None)
        provenance["seconds"] = record.get("seconds")
        found[name] = kaiser_from_multipoles(box, k_max, provenance)
    return {label: found[name] for label, name in boxes.items()}
