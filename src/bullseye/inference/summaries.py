"""The summary vector of each realization: the estimator's data (docs/estimate.md).

A realization (one box) is the independent unit (docs/science.md sec. 6). Its
summary vector has, in this order (:func:`SUMMARY_NAMES`):

- ``void_ratio_phi{phi}`` and then ``structure_ratio_phi{phi}`` at each filling factor:
  the median over all the box's redshift-space slices (every line of sight) of the
  ratio of mean path lengths, line of sight over transverse (Thomas et al. 2003,
  sec. 2.1, eq. 2);
- ``delta_phi``: the median over the same slices of phi_L - phi_T, the difference of
  the filling factors at which the largest cluster spans along and across the line of
  sight (sec. 2.2);
- ``kaiser_beta``: beta from P2/P0 of the same box's tracers (:mod:`.kaiser`).

All are dimensionless (:func:`summary_units`). :data:`STATISTIC_SETS` groups them into
the estimates the issue asks for, each statistic alone and jointly.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from ..fields.slice_file import read_slices
from ..stats import registry
from ..stats.realizations import realization_medians
from ..study import rundir
from ..study.collect import slice_results
from ..study.samples import one_per_slice, select
from ..study.tasks import plan
from .kaiser import K_MAX, study_kaiser_betas

#: The path ratios, per filling factor.
RATIOS = ("void_ratio", "structure_ratio")
#: Every statistic of the vector, in order.
STATISTICS = (*RATIOS, "delta_phi", "kaiser_beta")
#: The filling factors of the issue's range (0.05 to 0.2, dimensionless), and the default.
FILLING_FACTOR_RANGE = (0.05, 0.2)
DEFAULT_FILLING_FACTORS = (0.05, 0.1, 0.15, 0.2)
#: The statistic sets of an estimate: set name -> the statistics it uses.
STATISTIC_SETS = {
    "paths": RATIOS,
    "delta_phi": ("delta_phi",),
    "kaiser": ("kaiser_beta",),
    "bullseye": (*RATIOS, "delta_phi"),
    "joint": STATISTICS,
}
#: Unit (and meaning) of each statistic.
UNITS = {
    "void_ratio": "dimensionless: mean void path length, line of sight / transverse",
    "structure_ratio": "dimensionless: mean structure path length, line of sight / transverse",
    "delta_phi": "dimensionless: spanning filling factor phi_L - phi_T",
    "kaiser_beta": f"dimensionless: beta = f / b from P2/P0 below k_max = {K_MAX:g} h/Mpc",
}


def component_name(statistic, filling_factor=None):
    """``void_ratio_phi0.1`` for a ratio at a filling factor; the statistic's name else."""
    if statistic in RATIOS:
        return f"{statistic}_phi{float(filling_factor):g}"
    return statistic


def SUMMARY_NAMES(filling_factors=DEFAULT_FILLING_FACTORS):  # noqa: N802 (a table as a name)
    """The components of the summary vector, in order (module docstring).

    Parameters
    ----------
    filling_factors : sequence of float
        Of the path ratios (dimensionless), in (0, 1).

    Returns
    -------
    tuple of str
    """
    phis = [float(p) for p in filling_factors]
    if not phis or not all(0 < p < 1 for p in phis) or len(set(phis)) != len(phis):
        raise BullseyeError(f"filling factors must be distinct, in (0, 1), got {phis}")
    names = [component_name(s, p) for s in RATIOS for p in phis]
    return (*names, "delta_phi", "kaiser_beta")


def parse_name(name):
    """(statistic, filling factor or None) of a component name."""
    for statistic in RATIOS:
        prefix = f"{statistic}_phi"
        if name.startswith(prefix):
            try:
                return statistic, float(name[len(prefix) :])
            except ValueError:
                break
    if name in ("delta_phi", "kaiser_beta"):
        return name, None
    raise BullseyeError(f"{name!r} is not a summary component ({', '.join(STATISTICS)})")


def summary_units(names):
    """The unit of each component (all dimensionless, with what they measure)."""
    return tuple(UNITS[parse_name(name)[0]] for name in names)


def set_indices(names, statistic_set):
    """Indices into ``names`` of the components of one of :data:`STATISTIC_SETS`."""
    if statistic_set not in STATISTIC_SETS:
        raise BullseyeError(
            f"unknown statistic set {statistic_set!r}: choose one of {', '.join(STATISTIC_SETS)}"
        )
    wanted = STATISTIC_SETS[statistic_set]
    return np.array([i for i, n in enumerate(names) if parse_name(n)[0] in wanted], dtype=int)


def summary_filling_factors(config):
    """The study's filling factors in :data:`FILLING_FACTOR_RANGE` (dimensionless)."""
    lo, hi = FILLING_FACTOR_RANGE
    phis = [p for p in config.statistics.filling_factors if lo - 1e-9 <= p <= hi + 1e-9]
    if not phis:
        raise BullseyeError(
            f"statistics.filling_factors: none in {lo}-{hi}, where the summaries are taken"
        )
    return tuple(phis)


@dataclass(frozen=True, eq=False)
class ModelSummaries:
    """The per-realization summary vectors of one model.

    Attributes
    ----------
    model : str
    realizations : (m,) int
        Realization indices.
    values : (m, d) float
        Summary vectors (dimensionless), NaN where missing; columns ``names``.
    names : tuple of str
        :func:`SUMMARY_NAMES`.
    b : (m,) float
        Measured bias b = sigma8(tagged) / sigma8(all) per realization (1.0 for all
        particles; NaN where unknown).
    parameters : dict or None
        ``omega_m``, ``omega_lambda``, ``sigma8`` (of the mass, a = 1) of the model's
        simulations; None for models of snapshot files.
    seeds : (m,) int
        Seed of each realization's simulation (-1 for snapshot files).
    nu : (m,) float
        Tagging threshold used per realization (sigma of the linear density; NaN untagged).
    tracer_density : (m,) float
        Tracers per (Mpc/h)^3 (NaN where unknown).
    """

    model: str
    realizations: np.ndarray
    values: np.ndarray
    names: tuple
    b: np.ndarray
    parameters: dict | None
    seeds: np.ndarray
    nu: np.ndarray
    tracer_density: np.ndarray

    @property
    def units(self):
        """:func:`summary_units` of ``names``."""
        return summary_units(self.names)


def realization_values(results, model, names, realizations, space="redshift"):
    """Each realization's medians over its slices (all axes) of the per-slice components.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table (:func:`bullseye.study.collect.slice_results`).
    model : str
    names : sequence of str
        Components; ``kaiser_beta`` (not per slice) is left NaN.
    realizations : (m,) int
        The rows of the output.
    space : str

    Returns
    -------
    (m, len(names)) float
        NaN where a realization has no finite value.
    """
    out = np.full((len(realizations), len(names)), np.nan)
    rows = select(results, model=model, space=space)
    if not rows.any():
        return out
    row_of = {int(r): i for i, r in enumerate(realizations)}
    for j, name in enumerate(names):
        statistic, phi = parse_name(name)
        if statistic == "kaiser_beta":
            continue
        mask = (
            one_per_slice(results, rows)
            if phi is None
            else rows & select(results, filling_factor=phi)
        )
        values = results[statistic][mask].astype(np.float64)
        if not np.isfinite(values).any():
            continue
        labels, medians = realization_medians(values, results["realization"][mask])
        for label, median in zip(labels.tolist(), medians.tolist(), strict=True):
            if int(label) in row_of:
                out[row_of[int(label)], j] = median
    return out


def _bias_of(run_dir, tasks, model, r):
    """(b, nu) of one realization of a tagged model from its bias task's record, or of a
    model of tracers from its tracers task's (nu NaN unless a lagrangian kind's)."""
    stage = "tracers" if model.root.source == "tracers" else "bias"
    task = tasks.get(f"{stage}/{model.root.name}/r{r}")
    if task is None:
        return math.nan, math.nan
    record = rundir.read_record(rundir.record_path(Path(run_dir) / task.output))
    result = (record or {}).get("result") or {}
    return float(result.get("b_sigma8", math.nan)), float(result.get("nu", math.nan))


def _parameters(model):
    own = model.particles
    if own.source != "simulate":
        return None
    return {"omega_m": own.omega_m, "omega_lambda": own.omega_lambda, "sigma8": own.sigma8}


def study_results(run_dir, config, tasks, models, space="redshift"):
    """The per-slice table of ``models`` in ``space`` from the finished statistics tasks,
    in memory (:func:`bullseye.study.collect.slice_results`; no ``slice_results.csv``),
    or None when none is finished."""
    wanted = {config.model(m).name for m in models}
    chosen = {
        name: t
        for name, t in tasks.items()
        if t.kind == "statistics"
        and t.params["model"] in wanted
        and t.params["space"] == space
        and rundir.is_done(run_dir, t)
    }
    return slice_results(run_dir, chosen) if chosen else None


def study_summaries(
    run_dir,
    config,
    models=None,
    executor=None,
    filling_factors=None,
    kaiser=True,
    k_max=K_MAX,
):
    """The per-realization summary vectors of a study's models.

    Parameters
    ----------
    run_dir : path
        The study's run directory; statistics tasks not finished there give NaN.
    config : RunConfig
    models : sequence of str, optional
        Default every model.
    executor : bullseye.study.executor.Executor, optional
        Runs the multipoles tasks the Kaiser betas read, where not done
        (:func:`.kaiser.study_kaiser_betas`).
    filling_factors : sequence of float, optional
        Of the path ratios; default :func:`summary_filling_factors`.
    kaiser : bool
        Measure ``kaiser_beta`` (else NaN).
    k_max : float
        Of the Kaiser beta, h/Mpc.

    Returns
    -------
    dict
        Model name -> :class:`ModelSummaries`, in the config's order.
    """
    models = list(config.model_names if models is None else models)
    for name in models:
        if name not in config.model_names:
            raise BullseyeError(f"models: {name!r} is not a model of the study")
    phis = summary_filling_factors(config) if filling_factors is None else filling_factors
    names = SUMMARY_NAMES(phis)
    tasks = plan(config)
    results = study_results(run_dir, config, tasks, models)
    betas = {}
    if kaiser:
        betas = study_kaiser_betas(run_dir, config, models, executor, k_max=k_max)
    out = {}
    for name in models:
        model = config.model(name)
        realizations = np.arange(config.realizations_of(name), dtype=np.int64)
        values = np.full((len(realizations), len(names)), np.nan)
        if results is not None:
            values = realization_values(results, name, names, realizations)
        b, nu = np.ones(len(realizations)), np.full(len(realizations), np.nan)
        if model.root.source in ("tag", "tracers"):
            for i, r in enumerate(realizations):
                b[i], nu[i] = _bias_of(run_dir, tasks, model, int(r))
        density = np.full(len(realizations), np.nan)
        for i, r in enumerate(realizations):
            beta = betas.get((name, int(r)))
            if beta is not None:
                values[i, -1] = beta["beta"]
                density[i] = beta["number_density"]
        simulated = model.particles.source == "simulate"
        seeds = [config.seed_for(name, int(r)) if simulated else -1 for r in realizations]
        out[name] = ModelSummaries(
            model=name,
            realizations=realizations,
            values=values,
            names=names,
            b=b,
            parameters=_parameters(model),
            seeds=np.array(seeds, dtype=np.int64),
            nu=nu,
            tracer_density=density,
        )
    return out


def _slice_columns(path, filling_factors, path_stride, threads):
    """(set, per-slice statistic columns) of one slice file (redshift space only)."""
    sliceset = read_slices(path)
    if sliceset.space != "redshift":
        raise BullseyeError(
            f"{path}: {sliceset.space}-space slices; the summaries are of redshift space"
        )
    # the path kernels (numba, 0.3 s) only for slice files, not for a run's results
    from ..stats.measure import measure_slices

    columns = measure_slices(
        sliceset.slices,
        sliceset.line_of_sight_array_axis,
        list(filling_factors),
        lines=sliceset.line_families(path_stride),
        threads=threads,
    )
    columns = {k: np.asarray(v) for k, v in columns.items()}
    columns.update(registry.derive(columns))
    return sliceset, columns


def slice_summaries(
    paths,
    filling_factors=DEFAULT_FILLING_FACTORS,
    path_stride=4,
    threads=None,
    model="slices",
    realizations=None,
):
    """Summary vectors from slice files written by ``bullseye slices`` (redshift space).

    The files of one snapshot (their ``source`` attribute: the snapshot file) are one
    realization, in order of first appearance; a file without a source is one on its
    own (or ``realizations`` says which box each file is of). Each file is measured as
    the study measures its slices
    (:func:`bullseye.stats.measure.measure_slices` along the set's lines, every
    ``path_stride``-th row and column). A slice file holds no particles: ``kaiser_beta``,
    ``b`` and the tracer density are NaN.

    Parameters
    ----------
    paths : sequence of path
    filling_factors : sequence of float
        Of the path ratios (dimensionless).
    path_stride : int
        Cells between the lines the paths are measured along.
    threads : int, optional
        Of the measurement (the result does not depend on it).
    model : str
        Label of the result.
    realizations : sequence of int, optional
        The realization of each file, instead of their ``source`` (files written by a
        study carry none).

    Returns
    -------
    ModelSummaries
    """
    if not paths:
        raise BullseyeError("no slice files given")
    names = SUMMARY_NAMES(filling_factors)
    phis = [parse_name(n)[1] for n in names if parse_name(n)[1] is not None]
    phis = list(dict.fromkeys(phis))
    if realizations is not None and len(realizations) != len(paths):
        raise BullseyeError(f"{len(realizations)} realizations for {len(paths)} slice files")
    sources, per_file = {}, []
    for i, path in enumerate(paths):
        sliceset, columns = _slice_columns(path, phis, path_stride, threads)
        box = sliceset.source or f"file:{path}"
        if realizations is not None:
            box = int(realizations[i])
        label = sources.setdefault(box, len(sources))
        per_file.append((label, columns))
    n = sum(len(c["slice"]) for _, c in per_file)
    table = {
        "model": np.full(n, model),
        "space": np.full(n, "redshift"),
        "realization": np.concatenate(
            [np.full(len(c["slice"]), label, dtype=np.int64) for label, c in per_file]
        ),
    }
    for key in ("filling_factor", *RATIOS, "delta_phi"):
        table[key] = np.concatenate([np.asarray(c[key]) for _, c in per_file])
    index = np.arange(len(sources), dtype=np.int64)
    # the given labels, in order of first appearance, or 0, 1, ... by source
    labels = np.array(list(sources), dtype=np.int64) if realizations is not None else index
    m = len(labels)
    return ModelSummaries(
        model=model,
        realizations=labels,
        values=realization_values(table, model, names, index),
        names=names,
        b=np.full(m, np.nan),
        parameters=None,
        seeds=np.full(m, -1, dtype=np.int64),
        nu=np.full(m, np.nan),
        tracer_density=np.full(m, np.nan),
    )
