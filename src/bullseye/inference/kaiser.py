"""The Kaiser beta of one box's tracers in redshift space, the standard estimator's summary.

Per box (a snapshot, or its tagged particles), the tracers are painted by CIC in
plane-parallel redshift space along each box axis in turn, their multipoles measured
(:func:`bullseye.fields.multipoles.power_multipoles`, CIC window divided out) and
beta = f / b found by inverting the linear Kaiser (1987) ratio P2/P0 over the shells
up to ``k_max`` (the ratio inversion, ``beta_ratio``, of
:func:`bullseye.fields.multipoles.kaiser_beta`); the box's beta is that of P2/P0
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

Each box's result is cached as ``RUN_DIR/inference/kaiser/<model>_r<r>.json``, written
atomically with the key of what it was made from (:func:`kaiser_key`); a cache entry
whose key differs is measured again. :func:`study_kaiser_betas` measures every
missing one through an executor, so the work resumes and runs in parallel.
"""

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from .._numerics import stage_version

#: Default upper end of the P2/P0 shells, h/Mpc (module docstring).
K_MAX = 0.1
#: Further k_max (h/Mpc) whose beta is stored beside the default one.
EXTRA_K_MAX = (0.15, 0.2)
#: Lines of sight of the box average.
AXES = ("x", "y", "z")
#: Names the estimator in the cache key: a change of its definition must rekey the cache
#: (the version alone does not change between commits).
ESTIMATOR = "beta_ratio of P2/P0 averaged over the lines of sight; noise off tagged sets"
#: Where a run directory keeps the cache.
CACHE_DIR = Path("inference") / "kaiser"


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
    tagged subsets: None or a tag file each), reading it and moving it to redshift space
    once per line of sight. Each result is the one :func:`box_kaiser_beta` gives alone
    (the redshift-space mapping moves each particle on its own)."""
    from ..fields.mesh import density_contrast, mesh_size, space_positions
    from ..fields.multipoles import check_k_max, kaiser_beta, power_multipoles
    from ..tracers.tracer_file import is_tracer_file, read_points

    start = time.perf_counter()
    if not axes:
        raise BullseyeError("axes: at least one line of sight")
    snapshot = read_points(snapshot_path)
    sparse = is_tracer_file(snapshot_path)  # like a tagged set: its Poisson noise comes off
    box = float(snapshot.box_size)
    check_k_max([k_max], box, name="k_max")
    extra = [k for k in EXTRA_K_MAX if k * (1 + 1e-12) >= 2 * np.pi / box]  # above k_f
    k_values = np.unique(np.array([float(k_max), *extra]))
    primary = int(np.flatnonzero(np.isclose(k_values, float(k_max), rtol=1e-12))[0])
    n_mesh = mesh_size(snapshot, cell_size)
    model_names = [None] * len(tags_paths) if model_names is None else list(model_names)
    sets = []
    for path in tags_paths:
        tags = None if path is None else read_box_tags(path, snapshot.id)
        if tags is not None and not tags.any():
            raise BullseyeError(f"{path}: no particle is tagged: the biased field is empty")
        default = tags is not None or sparse
        subtract = default if subtract_shot_noise is None else bool(subtract_shot_noise)
        sets.append((tags, subtract))
    estimates = [[] for _ in sets]
    for axis in axes:
        position = space_positions(snapshot, "redshift", axis)
        for i, (tags, subtract) in enumerate(sets):
            tracers = position if tags is None else position[tags]
            poles = power_multipoles(
                density_contrast(tracers, box, n_mesh), box, axis, n_particles=len(tracers),
                subtract_shot_noise=subtract, k_max=k_values.max(),
            )  # fmt: skip
            estimates[i].append(kaiser_beta(poles, k_values))
    seconds = round(time.perf_counter() - start, 3)
    out = []
    for (tags, subtract), per_axis, path, name in zip(
        sets, estimates, tags_paths, model_names, strict=True
    ):
        n_tracers = snapshot.n_particles if tags is None else int(np.count_nonzero(tags))
        beta_axes = [float(b["beta_ratio"][primary]) for b in per_axis]
        beta, error = _mean_ratio_beta(per_axis, primary)
        by_k_max = {f"{k:g}": _mean_ratio_beta(per_axis, i)[0] for i, k in enumerate(k_values)}
        out.append(
            {
                "beta": beta,
                "beta_error": error,
                "ratio": float(np.mean([b["ratio"][primary] for b in per_axis])),
                "beta_axes": beta_axes,
                "beta_error_axes": [float(b["beta_ratio_error"][primary]) for b in per_axis],
                "k_max": float(k_max),
                "n_modes": int(per_axis[0]["n_modes"][primary]),
                "beta_by_k_max": by_k_max,
                "n_tracers": n_tracers,
                "number_density": n_tracers / box**3,
                "box_size": box,
                "n_mesh": int(n_mesh),
                "shot_noise_subtracted": subtract,
                "axes": list(axes),
                "model": name,
                "snapshot": str(snapshot_path),
                "tags": None if path is None else str(path),
                "seconds": seconds,
            }
        )
    return out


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


def cache_path(run_dir, model, realization):
    """``RUN_DIR/inference/kaiser/<model>_r<realization>.json``."""
    return Path(run_dir) / CACHE_DIR / f"{model}_r{int(realization)}.json"


def kaiser_key(params, input_keys):
    """sha256 of the estimator, its parameters, its inputs' task keys and the
    version of its numbers (:mod:`bullseye._numerics`)."""
    text = json.dumps(
        {
            "estimator": ESTIMATOR,
            "params": params,
            "inputs": list(input_keys),
            "version": stage_version("kaiser"),
        },
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(text.encode()).hexdigest()


def read_cached(path, key):
    """The cached result at ``path`` when its key is ``key``, else None."""
    try:
        entry = json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return entry.get("result") if entry.get("key") == key else None


def measure_and_cache(snapshot_path, entries, params):
    """Measure the tracer sets of one snapshot and write each one's cache entry atomically.

    ``entries``: (cache path, key, tags path or None, model) per tracer set. Module
    level, so that an executor's worker processes can run it; returns the results.
    """
    tags_paths = [tags for _, _, tags, _ in entries]
    names = [model for _, _, _, model in entries]
    results = snapshot_kaiser_betas(snapshot_path, tags_paths, names, **params)
    for (path, key, _, _), result in zip(entries, results, strict=True):
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            text = json.dumps({"key": key, "result": result}, indent=1, sort_keys=True)
            Path(tmp).write_text(text)
    return results


def study_boxes(run_dir, config, tasks=None, models=None):
    """The boxes of a study: (model, realization) -> (snapshot path, tags path or None,
    their task keys).

    A view's boxes are those of the model it views (the same tracers), listed under the
    view's name. ``models`` restricts the list (names; default every model).
    """
    from ..study import rundir
    from ..study.tasks import plan

    tasks = plan(config) if tasks is None else tasks
    wanted = set(config.model_names if models is None else models)
    boxes = {}
    for model in config.models:
        if model.name not in wanted:
            continue
        root, own = model.root, model.particles
        for r in range(config.realizations_of(model.name)):
            snapshot = f"simulate/{own.name}/r{r}"
            if root.source == "tracers":
                snapshot = f"tracers/{root.name}/r{r}"  # the drawn tracers, not the parent
            elif snapshot not in tasks:
                snapshot = f"snapshot/{own.name}/r{r}"
            if snapshot not in tasks:
                continue
            bias = f"bias/{root.name}/r{r}" if root.source == "tag" else None
            if bias is not None and bias not in tasks:
                continue  # left out by the plan: snapshots without initial conditions
            refs = [snapshot] + ([bias] if bias else [])
            paths = [rundir.input_path(run_dir, tasks, ref) for ref in refs]
            keys = [tasks[ref].key for ref in refs]
            boxes[(model.name, r)] = (paths[0], paths[1] if bias else None, keys, root.name)
    return boxes


def study_kaiser_betas(
    run_dir, config, models=None, executor=None, k_max=K_MAX, axes=AXES, cell_size=None
):
    """The Kaiser beta of every box of a study, measuring only those not cached.

    Parameters
    ----------
    run_dir : path
        The study's run directory (its snapshots and bias outputs must exist).
    config : RunConfig
        The study.
    models : sequence of str, optional
        Only these models.
    executor : bullseye.study.executor.Executor, optional
        Where the missing boxes are measured (default this process).
    k_max, axes, cell_size
        As :func:`box_kaiser_beta` (k_max h/Mpc, cell_size Mpc/h).

    Returns
    -------
    dict
        (model, realization) -> :func:`box_kaiser_beta`'s dict. A view shares the cache
        entry of the model it views.
    """
    from ..study.executor import InlineExecutor

    executor = executor or InlineExecutor()
    params = {"k_max": float(k_max), "axes": list(axes), "cell_size": cell_size}
    found, labels, jobs = {}, {}, {}
    boxes = study_boxes(run_dir, config, None, models)
    for (model, r), (snapshot, tags, keys, root) in boxes.items():
        path = str(cache_path(run_dir, root, r))
        labels.setdefault(path, []).append((model, r))  # a view shares its model's box
        if path in found or any(path == e[0] for e in jobs.get(snapshot, ())):
            continue
        key = kaiser_key(params, keys)
        cached = read_cached(path, key)
        if cached is not None:
            found[path] = cached
        else:  # one job per snapshot: its particles and tagged subsets together
            jobs.setdefault(snapshot, []).append((path, key, tags, root))
    todo = [(snapshot, entries, params) for snapshot, entries in jobs.items()]
    for i, results in executor.map_unordered(measure_and_cache, todo):
        for entry, result in zip(todo[i][1], results, strict=True):
            found[entry[0]] = result
    return {label: found[path] for path, group in labels.items() for label in group}
