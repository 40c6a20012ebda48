"""Collecting a run: the per-slice table, the tables and the figures, from the task outputs.

They are built in the process that runs the study, each file written atomically;
docs/outputs.md has their contracts. Like a task, the collection has a key
(:func:`collect_key`) and a record (``report.html.done``) written after the report: a rerun
whose key matches, with every output still there, skips it (the figures alone take
seconds).
"""

import hashlib
import json
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from .._version import __version__

#: Leading columns of ``slice_results.csv``; the statistics' own columns follow.
RESULT_KEYS = ("model", "space", "realization", "axis")

#: The record of the collected outputs, beside the report it ends with.
COLLECT_RECORD = "report.html.done"


def collect_key(config, tasks):
    """sha256 (hex) of what the per-slice table, tables, figures and report are made from.

    The resolved config (its TOML, the name the report shows included), every task's key
    (which chains through the tasks' parameters, inputs and numbers' versions) and the
    bullseye version: the tables, figures and report are presentation, whose code changes
    at every release, so a new release remakes them (seconds) but reruns no task.
    """
    from .config import to_toml

    text = json.dumps(
        {
            "config": to_toml(config),
            "tasks": {name: t.key for name, t in tasks.items()},
            "bullseye_version": __version__,
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def collected_record(run_dir, key):
    """The record of an earlier collection with ``key`` whose outputs all exist, or None.

    The record holds the manifest's entries of those outputs (path -> what it was made
    from), so that a rerun that skips the collection lists them all the same.
    """
    from .rundir import read_record

    run_dir = Path(run_dir)
    record = read_record(run_dir / COLLECT_RECORD)
    if record is None or record.get("key") != key or not isinstance(record.get("outputs"), dict):
        return None
    paths = ["report.html", *record["outputs"]]
    return record if all((run_dir / p).exists() for p in paths) else None


def remove_collected_record(run_dir):
    """Drop the record before the outputs are rewritten: a run stopped among them is redone."""
    (Path(run_dir) / COLLECT_RECORD).unlink(missing_ok=True)


def write_collected_record(run_dir, key, outputs, seconds):
    """Write the collection's record (atomically), once ``report.html`` is written.

    ``outputs`` are the manifest's entries of the collected files, ``seconds`` the wall
    time of the collection.
    """
    record = {"key": key, "outputs": outputs, "seconds": seconds, "bullseye_version": __version__}
    with atomic_path(Path(run_dir) / COLLECT_RECORD) as tmp:
        Path(tmp).write_text(json.dumps(record, indent=1, sort_keys=True))


def slice_results(run_dir, tasks):
    """The per-slice results of all statistics tasks, as one table of columns.

    One row per model, space, realization, axis, slice and filling factor, with
    the columns of :func:`bullseye.stats.measure.measure_slices`, the slice's plane,
    r0 and lambda (Mpc/h), and a column per statistic of :mod:`bullseye.stats.registry`
    (``void_ratio``, ``structure_ratio``: line of sight / transverse mean path;
    ``delta_phi``: phi_L - phi_T).
    """
    from ..stats import registry

    parts = []
    for task in tasks.values():
        if task.kind != "statistics":
            continue
        with np.load(Path(run_dir) / task.output) as f:
            columns = {k: f[k] for k in f.files}
        n = len(columns["slice"])
        head = {k: np.full(n, task.params[k], dtype=object) for k in RESULT_KEYS}
        parts.append({**head, **columns})
    if not parts:
        raise BullseyeError("no slice statistics to collect")
    names = list(parts[0])
    results = {k: np.concatenate([p[k] for p in parts]) for k in names}
    for k in RESULT_KEYS:
        results[k] = results[k].astype(str if k != "realization" else np.int64)
    results.update(registry.derive(results))
    return results


def write_results_csv(path, results):
    """Write the per-slice table (columns dict) as CSV, atomically."""
    from .tables import write_csv

    columns = list(results)
    n = len(results["model"])
    rows = ({c: results[c][i].item() for c in columns} for i in range(n))
    write_csv(path, columns, rows)


def study_comparisons(config, results):
    """The study's comparisons: the paper's Tables 1-3, then those its config lists.

    A comparison is paired exactly when its two models' provenance says so
    (:func:`bullseye.study.models.paired`): a tagged subset of the same run, the same
    model, or simulations with a shared seed group.
    """
    from . import paper
    from .comparisons import paper_comparisons
    from .models import paired

    by_name = {m.name: m for m in config.models}
    present = list(dict.fromkeys(results["model"].tolist()))
    paper_list = paper_comparisons(
        present,
        set(results["space"].tolist()),
        config.statistics.test_filling_factor,
        paired=lambda a, b: paired(by_name[a], by_name[b]),
    )
    if config.statistics.pairs == "paper":  # only the paper's pairs, and Table 2 per model
        paper_list = [
            c
            for c in paper_list
            if c.table == "2" or {c.model_a, c.model_b} <= set(paper.MODEL_NAMES)
        ]
    return [*paper_list, *config.comparisons]


def table_specs(config, tasks, records, results):
    """The run's tables: name -> (columns, rows, caption).

    ``bias`` holds the measured bias of the tagged model, one row per realization;
    a study of several tagged models has one ``bias_{model}`` table for each.
    """
    from . import tables
    from .comparisons import comparison_rows

    phi = config.statistics.test_filling_factor
    specs = {
        "wilcoxon": (
            tables.WILCOXON_COLUMNS,
            comparison_rows(results, study_comparisons(config, results)),
            f"Tests between ensembles (paper Tables 1-3 and K-S checks); Table 1 at phi = {phi}",
        ),
        "path_ratio_medians": (
            tables.PATH_RATIO_COLUMNS,
            tables.path_ratio_medians(results),
            "Median ratio of mean path lengths, line of sight / transverse (paper Fig. 5)",
        ),
        "percolation": (
            tables.percolation_columns(),
            tables.percolation(results),
            "Percolation: filling factors at which the largest cluster spans (paper sec. 2.2)",
        ),
    }
    tagged = [m for m in config.models if m.source == "tag"]
    for model in tagged:
        measures = {
            t.params["realization"]: records[name]["result"]
            for name, t in tasks.items()
            if t.kind == "bias" and name.startswith(f"bias/{model.name}/")
        }
        if not measures:
            continue  # left out by the plan: its snapshots carry no initial conditions
        name, caption = "bias", "Bias of the tagged particles (paper sec. 2: b = 1.8)"
        if len(tagged) > 1:
            name, caption = f"bias_{model.name}", f"{caption}, model {model.name}"
        specs[name] = (tables.BIAS_COLUMNS, tables.bias_rows(measures, model.tag.nu), caption)
    return specs


def _figures(run_dir, config, tasks, results, path_rows):
    """Write the figures; returns make_figures' dict and the manifest's entries for them."""
    from . import figures

    slice_files = {
        (t.params["model"], *part.split("/"), t.params["realization"]): str(run_dir / path)
        for t in tasks.values()
        if t.kind == "slices"
        for part, path in t.files.items()
    }
    point_files = {
        name.split("/", 1)[1]: str(run_dir / t.output)
        for name, t in tasks.items()
        if t.kind == "points"
    }
    made = figures.make_figures(
        run_dir / "figures",
        results=results,
        path_rows=path_rows,
        slice_files=slice_files,
        point_files=point_files,
        filling_factor=config.statistics.contour_filling_factor,
    )
    outputs = {}
    for png, pdf, _caption, sources in made.values():
        for path in (png, pdf):
            made_from = [str(Path(s).relative_to(run_dir)) for s in sources]
            outputs[str(Path(path).relative_to(run_dir))] = {
                "made_from": made_from or ["slice_results.csv"]
            }
    return made, outputs


def collect_outputs(run_dir, config, tasks, records):
    """Build ``slice_results.csv``, ``tables/``, ``figures/`` from the task outputs.

    Returns
    -------
    dict
        ``results`` (the per-slice columns), ``tables`` (name -> (columns, rows,
        caption)), ``figures`` (name -> (png path, pdf path, caption, sources)) and
        ``outputs`` (path -> what it was made from, for the manifest).
    """
    from . import tables

    run_dir = Path(run_dir)
    stats_outputs = [t.output for t in tasks.values() if t.kind == "statistics"]
    results = slice_results(run_dir, tasks)
    write_results_csv(run_dir / "slice_results.csv", results)
    outputs = {"slice_results.csv": {"made_from": stats_outputs}}
    specs = table_specs(config, tasks, records, results)
    (run_dir / "tables").mkdir(exist_ok=True)
    for name, (columns, rows, caption) in specs.items():
        for path in tables.write_table(run_dir / "tables", name, columns, rows, caption):
            outputs[str(path.relative_to(run_dir))] = {"made_from": ["slice_results.csv"]}
    made, figure_outputs = _figures(run_dir, config, tasks, results, specs["path_ratio_medians"][1])
    outputs.update(figure_outputs)
    bias_study = _bias_study(run_dir, config, tasks, records, results, outputs)
    return {
        "results": results,
        "tables": specs,
        "figures": made,
        "outputs": outputs,
        "bias_study": bias_study,
    }


def _bias_study(run_dir, config, tasks, records, results, outputs):
    """The bias-sensitivity tables, figure and verdicts (docs/bias.md), or None without a
    tagged model and an Omega_m lever arm; their files are added to ``outputs``."""
    from .bias_models import bias_study_inputs
    from .bias_study import write_bias_study

    inputs = bias_study_inputs(config, tasks, records)
    if inputs is None or "redshift" not in set(results["space"].tolist()):
        return None
    variants, b_values, references, default = inputs
    written = write_bias_study(run_dir, results, variants, b_values, references, default)
    for path in [*written["tables"], *written["figures"]]:
        outputs[str(Path(path).relative_to(run_dir))] = {"made_from": ["slice_results.csv"]}
    return written
