"""The one place that maps a study (:class:`~bullseye.study.config.RunConfig`) to tasks.

Each :class:`Task` has a key: the sha256 of its kind, its own parameters, the keys
of its inputs and the version of its stage's numbers (:mod:`bullseye._numerics`; an
imported snapshot's key is the hash of its bytes), so a task is redone exactly when
something that makes its output changed, and not at every release.

Per model, in the config's order:

- ``simulate/{model}/r{r}``: a PM run (simulated models), or ``snapshot/{model}/r{r}``,
  the user's file (models of snapshots);
- ``halos/{model}/{finder}/r{r}``: the FoF halos of one snapshot (``finder``: the
  halo finder's parameters, e.g. ``linking_length0.2_min_members20``), one per snapshot
  and finder, read by every
  tracer draw that needs them;
- ``bias/{model}/r{r}``: the tags of a tagged model, from its source's snapshot, with
  its tagging kernel;
- ``tracers/{model}/r{r}``: the tracers of a model of a registered kind (its
  ``[models.tracers]``), from its source's snapshot (and halos), seeded per model and
  realization; a tracer file (:mod:`bullseye.tracers.tracer_file`);
- ``points/{model}``: the Fig. 2 point map (realization 0; none for a view);
- ``slices/{model}/r{r}``: every space and line of sight of one snapshot (and tags),
  from one read, with the model's slice settings; its files are parts
  ``"{space}/{axis}"``. A view's take the snapshot (and bias task) of the model it views;
- ``statistics/{model}/{space}/{axis}/r{r}``: path lengths and percolation of one set;
- ``multipoles/{model}/r{r}``: P0, P2, P4 of the model's tracers in redshift space along
  each line of sight, up to 0.2 h/Mpc, and their b = P_tm / P_mm (none for a view: its
  tracers are those of the model it views).
"""

import dataclasses
import hashlib
import json
import logging

from .._errors import BullseyeError
from .._numerics import stage_version
from ..fields.points import LSTAR_DENSITY
from ..tracers.registry import tracer_kind
from ._schema import file_hash

STAGES = ("simulate", "halos", "bias", "tracers", "points", "slices", "statistics", "multipoles")

log = logging.getLogger("bullseye.run")


@dataclasses.dataclass
class Task:
    """One unit of work: its kind, parameters, inputs and output file.

    ``output`` is relative to the run directory, except for imported snapshots
    (kind ``external``), whose output is the user's file itself. ``inputs`` are
    task names, or ``"task name:part"`` for one of the ``files`` of a task that
    writes several. ``files`` maps part -> file (relative to the run directory)
    for such a task; its ``output`` is then the JSON index of them, written last.
    """

    kind: str
    name: str
    output: str
    params: dict = dataclasses.field(default_factory=dict)
    inputs: tuple = ()
    key: str = ""
    files: dict = dataclasses.field(default_factory=dict)


def producer(reference):
    """``(task name, part or None)`` of an input reference (see :class:`Task`)."""
    name, _, part = reference.partition(":")
    return name, part or None


def input_file(tasks, reference):
    """The file an input reference names: relative to the run directory, or the user's."""
    name, part = producer(reference)
    task = tasks[name]
    return task.output if part is None else task.files[part]


def _hash_json(obj):
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _input_key(tasks, reference):
    name, part = producer(reference)
    return tasks[name].key if part is None else f"{tasks[name].key}:{part}"


def _add(tasks, task):
    """Key ``task`` from its kind, parameters and inputs, and add it to ``tasks``."""
    task.key = _hash_json(
        {
            "kind": task.kind,
            "params": task.params,
            "inputs": [_input_key(tasks, ref) for ref in task.inputs],
            "version": stage_version(task.kind),
        }
    )
    tasks[task.name] = task


def has_initial_conditions(path):
    """True when a snapshot file carries ``ic/delta_linear`` (what tagging reads)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return "ic/delta_linear" in f
    except OSError as exc:
        raise BullseyeError(f"{path}: not an HDF5 snapshot ({exc})") from None


def plan(config):
    """All tasks of a study, in stage order, with their keys.

    Returns
    -------
    dict
        Task name -> :class:`Task`.
    """
    tasks = {}
    snapshots = _snapshot_tasks(config, tasks)
    runs = _bias_tasks(config, tasks, snapshots)
    runs = _tracer_tasks(config, tasks, snapshots, runs)
    for c in config.comparisons:
        for model in (c.model_a, c.model_b):
            if model not in runs:
                raise BullseyeError(f"comparisons: model {model!r} has no particles to compare")
    _points_tasks(config, tasks, runs)
    _slice_tasks(config, tasks, runs)
    _multipole_tasks(config, tasks, runs)
    return tasks


def simulate_params(config, model, realization):
    """Parameters of one PM run: the model's cosmology and the study's PM settings."""
    settings = dataclasses.replace(config.simulation, seed=config.seed_for(model.name, realization))
    params = {
        "cosmology": model.cosmology_params(),
        "simulation": settings.record(),
    }
    if model.spectrum_file is not None:
        params["spectrum_file_sha256"] = file_hash(model.spectrum_file)
    return params


def _snapshot_tasks(config, tasks):
    """Simulations and imported files: model name -> [(realization, task name)]."""
    snapshots = {}
    for model in config.models:
        if model.source == "snapshots":
            for r, path in enumerate(model.snapshots):
                name = f"snapshot/{model.name}/r{r}"
                tasks[name] = Task("external", name, path, {"path": path}, key=file_hash(path))
                snapshots.setdefault(model.name, []).append((r, name))
    simulated = [m for m in config.models if m.source == "simulate"]
    count = {m.name: config.realizations_of(m.name) for m in simulated}
    for r in range(max(count.values(), default=0)):
        for model in simulated:
            if r < count[model.name]:
                name = f"simulate/{model.name}/r{r}"
                params = simulate_params(config, model, r)
                _add(tasks, Task("simulate", name, f"snapshots/{model.name}_r{r}.h5", params))
                snapshots.setdefault(model.name, []).append((r, name))
    return snapshots


def bias_params(model, realization):
    """Parameters of one tagging: the threshold, the kernel and its radius (Mpc/h or None)."""
    tag = model.tag
    return {
        "nu": tag.nu,
        "target_bias": tag.target_bias,
        "kernel": tag.kernel,
        "radius": tag.radius,
        "realization": realization,
    }


def _bias_tasks(config, tasks, snapshots):
    """The tags of each tagged model: model name -> [(r, snapshot task, bias task or None)].

    A tagged model of snapshots without ``ic/delta_linear`` is left out (with a warning):
    there is no linear density to tag. A view has the runs of the model it views (and is
    left out with it), in the config's order.
    """
    runs = {}
    for model in config.models:
        if model.source in ("view", "tracers"):
            continue  # a model of tracers: _tracer_tasks
        if model.source != "tag":
            runs[model.name] = [(r, snap, None) for r, snap in snapshots[model.name]]
            continue
        source = snapshots[model.tag.of.name]
        external = [tasks[snap].output for _, snap in source if tasks[snap].kind == "external"]
        if not all(has_initial_conditions(path) for path in external):
            log.warning(
                "%s snapshots without ic/delta_linear: no %s model", model.tag.of.name, model.name
            )
            continue
        runs[model.name] = []
        for r, snap in source:
            name = f"bias/{model.name}/r{r}"
            params = bias_params(model, r)
            _add(tasks, Task("bias", name, f"bias/{model.name}_r{r}.npz", params, (snap,)))
            runs[model.name].append((r, snap, name))
    ordered = {}
    for model in config.models:
        if model.root.name in runs:
            ordered[model.name] = runs[model.root.name]
        elif model.source == "view" and model.root.source != "tracers":
            log.warning("%s is left out: no %s model to view", model.name, model.root.name)
    return ordered


def tracers_params(config, model, realization):
    """Parameters of one tracer draw: the kind, all its parameters, n_g, the seed.

    The seed is derived from the study's base seed, the model's name and the
    realization (:func:`bullseye.study.models.derive_seed`), so two models of tracers
    of one run draw independently and adding realizations keeps the earlier draws.
    """
    from .models import derive_seed

    spec = model.tracers
    return {
        "kind": spec.kind,
        "parameters": spec.parameters,
        "number_density": spec.number_density,
        "target_bias": spec.target_bias,
        "seed": derive_seed(config.seed, f"tracers:{model.name}", realization),
        "realization": realization,
    }


def _halo_task(tasks, model, realization, snap, kind, params):
    """The halos task of one snapshot and finder (added once, shared by every draw)."""
    finder = {k: params[k] for k in tracer_kind(kind).halo_parameters}
    label = "_".join(f"{k}{v:g}" for k, v in sorted(finder.items())) or "default"
    name = f"halos/{model}/{label}/r{realization}"
    if name not in tasks:
        output = f"halos/{model}_{label}_r{realization}.h5"
        params = {**finder, "realization": realization}
        _add(tasks, Task("halos", name, output, params, (snap,)))
    return name


def _tracer_tasks(config, tasks, snapshots, runs):
    """The tracers of each model of a registered kind (and the halos they need).

    Returns ``runs`` with, for each such model, ``(r, tracers task, None)``: the tracer
    file takes the place of the snapshot in the slices and points tasks. The views of
    such a model are added after it, in the config's order.
    """
    drawn = {}
    for model in config.models:
        if model.source != "tracers":
            continue
        needs_halos = tracer_kind(model.tracers.kind).needs_halos
        drawn[model.name] = []
        for r, snap in snapshots[model.tracers.of.name]:
            inputs = (snap,)
            if needs_halos:
                spec = model.tracers
                halos = _halo_task(tasks, spec.of.name, r, snap, spec.kind, spec.parameters)
                inputs = (snap, halos)
            name = f"tracers/{model.name}/r{r}"
            params = tracers_params(config, model, r)
            _add(tasks, Task("tracers", name, f"tracers/{model.name}_r{r}.h5", params, inputs))
            drawn[model.name].append((r, name, None))
    if not drawn:
        return runs
    ordered = {}
    for model in config.models:
        if model.name in runs:
            ordered[model.name] = runs[model.name]
        elif model.root.name in drawn:
            ordered[model.name] = drawn[model.root.name]
    return ordered


def _points_tasks(config, tasks, runs):
    """The Fig. 2 point maps: realization 0, redshift space along x, the first plane.

    A view has none: its points are those of the model it views.
    """
    for model, realizations in runs.items():
        if config.model(model).source == "view":
            continue
        _, snap, bias = realizations[0]
        inputs = (snap,) if bias is None else (snap, bias)
        params = {
            "axis": "x",
            "cell_size": config.slices.cell_size,
            "number_density": LSTAR_DENSITY,
            "seed": 0,
        }
        output = f"figures/data/points_{model}.npz"
        _add(tasks, Task("points", f"points/{model}", output, params, inputs))


def tracer_density(config, model):
    """The stated number density of a model's tracers, (h/Mpc)^3, or None.

    A model of tracers of a registered kind (``[models.tracers]``, or a view of one) with a
    ``number_density`` gives it. None for the rest: all the particles of a run started on a
    lattice (their noise is far below Poisson) and tags are counted only once made, so their
    slices keep the paper's setup (the slicing rule's dense limit) and their task keys; so
    does a kind drawn without a target density (its count is known only once drawn).
    """
    root = config.model(model).root
    if root.source != "tracers":
        return None
    return root.tracers.number_density


def slice_rule_params(sl, cell_size, number_density=None):
    """The thickness (cells) and smoothing of a slices task: the model's slice settings ``sl``,
    raised where the slicing rule at its tracers' density asks for more
    (:func:`bullseye.fields.slicing_rule.slicing_rule`, on ``cell_size`` Mpc/h cells): the
    thicker of the two, and the rule's extra smoothing (Mpc/h), set only when not zero.

    Without a density, or at one above the rule's dense limit, these are the settings as
    they were, so the task keys of such models do not change.
    """
    from ..fields.geometry import whole_cells
    from ..fields.slicing_rule import slicing_rule

    params = {"thickness": sl.thickness, "smoothing_fraction": sl.smoothing_fraction}
    if number_density is None:
        return params
    rule = slicing_rule(number_density, cell_size, smoothing_fraction=sl.smoothing_fraction)
    options = rule.slice_options()
    params["thickness"] = whole_cells(max(sl.thickness, options["thickness"]))
    if "extra_smoothing" in options:
        params["extra_smoothing"] = options["extra_smoothing"]
    return params


def _slice_tasks(config, tasks, runs):
    """One slices task per model and realization, then the statistics of each of its sets.

    A slices task reads its snapshot (and tags) once and writes the sets of every space
    and line of sight, sharing the real-space mesh (fields.slices.slice_ensembles), at
    the model's own slice settings (:meth:`~bullseye.study.config.RunConfig.slices_of`).
    """
    st = config.statistics
    for model, realizations in runs.items():
        sl = config.slices_of(model)
        for r, snap, bias in realizations:
            inputs = (snap,) if bias is None else (snap, bias)
            params = {
                "model": model,
                "realization": r,
                "spaces": list(sl.spaces),
                "axes": list(sl.axes),
                "stride": sl.stride,
                "cell_size": sl.cell_size,
                **slice_rule_params(sl, config.cell_size, tracer_density(config, model)),
            }
            files = {
                f"{space}/{axis}": f"slices/{model}_{space}_{axis}_r{r}.h5"
                for space in sl.spaces
                for axis in sl.axes
            }
            slices = f"slices/{model}/r{r}"
            output = f"slices/{model}_r{r}.json"
            _add(tasks, Task("slices", slices, output, params, inputs, files=files))
            for part in files:
                space, axis = part.split("/")
                params = {
                    "model": model,
                    "realization": r,
                    "space": space,
                    "axis": axis,
                    "filling_factors": list(st.filling_factors),
                    "path_stride": st.path_stride,
                }
                name = f"statistics/{model}/{space}/{axis}/r{r}"
                output = f"statistics/{model}_{space}_{axis}_r{r}.npz"
                _add(tasks, Task("statistics", name, output, params, (f"{slices}:{part}",)))


def _multipole_tasks(config, tasks, runs):
    """One multipoles task per model and realization: its tracers (all particles, the
    bias task's tags, or the tracers task's draw with its parent snapshot) in redshift
    space along x, y and z, on the particle grid (what the Kaiser beta of
    :mod:`bullseye.inference.kaiser` always measured; for a snapshot file that is not a
    particle grid, on the slices' cell). A view has none."""
    from ..fields.box_multipoles import AXES, K_MAX

    for model, realizations in runs.items():
        if config.model(model).source == "view":
            continue
        for r, snap, bias in realizations:
            inputs = (snap,) if bias is None else (snap, bias)
            if tasks[snap].kind == "tracers":  # drawn tracers, and their parent for b_cross
                inputs = (snap, tasks[snap].inputs[0])
            params = {
                "model": model,
                "realization": r,
                "space": "redshift",
                "axes": list(AXES),
                "k_max": K_MAX,
                "cell_size": None,
            }
            if config.model(model).particles.source == "snapshots":
                # a user's file need not be a particle grid: then the slices' cell (Mpc/h)
                params["cell_size_off_grid"] = config.slices_of(model).cell_size
            output = f"multipoles/{model}_r{r}.npz"
            _add(tasks, Task("multipoles", f"multipoles/{model}/r{r}", output, params, inputs))
