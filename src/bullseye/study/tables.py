"""The run's tables as rows: the paper's Tables 1-3 with our P values, medians, percolation, bias.

Every table is a list of row dicts with fixed columns (the contract of
docs/outputs.md); :mod:`bullseye.study.table_formats` writes them as CSV,
Markdown and LaTeX. The inputs are the per-slice results (one row per model,
space, realization, axis, slice and filling factor, with a column per
statistic of :mod:`bullseye.stats.registry`; see
:func:`bullseye.study.pipeline.slice_results`). The median table has rows for
every per-filling-factor statistic of the registry, the percolation table
columns for every per-slice one, so a new statistic appears in both without a
change here.

The tests between ensembles are :mod:`bullseye.study.comparisons`; the paper's
numbers (its P values, b = 1.8) are :mod:`bullseye.study.paper`.
"""

import numpy as np

from ..stats import registry
from . import samples
from .comparisons import WILCOXON_COLUMNS as WILCOXON_COLUMNS
from .comparisons import comparison_rows, paper_comparisons, same_particles
from .paper import PAPER_BIAS, TABLE_1_FILLING_FACTOR
from .paper import PAPER_P_VALUES as PAPER_P_VALUES
from .paper import pretty_model as pretty_model
from .table_formats import format_value as format_value
from .table_formats import read_csv as read_csv
from .table_formats import write_csv as write_csv
from .table_formats import write_table as write_table

PATH_RATIO_COLUMNS = (
    "space",
    "model",
    "kind",
    "phi",
    "median",
    "lo68",
    "hi68",
    "median_error",
    "error_realizations",
    "lo68_realizations",
    "hi68_realizations",
    "error_method",
    "m_realizations",
    "n_slices",
)
BIAS_COLUMNS = (
    "realization",
    "nu",
    "kernel",
    "tagged_fraction",
    "b_sigma8",
    "b_power",
    "b_paper",
)

#: Resamples of the bootstrap over realizations (m >= 5) of each median.
BOOTSTRAP_RESAMPLES = 500
#: Seed of that bootstrap: the tables are fixed by it.
BOOTSTRAP_SEED = 0

#: Percolation-table columns of delta_phi: the contract's names from before the registry.
_SUMMARY_COLUMNS = {"delta_phi": ("median_delta_phi", "lo68", "hi68", "n_slices")}
#: The realization-level error of a per-slice statistic's median, after its summary columns.
_ERROR_COLUMNS = ("error_realizations", "error_method", "m_realizations")


def _summary_columns(statistic):
    """Columns of a per-slice statistic in the percolation table: median, 68% interval, count,
    then the realization-level error of the median, its method and the realizations."""
    default = tuple(f"{c}_{statistic.name}" for c in ("median", "lo68", "hi68", "n_slices"))
    errors = tuple(f"{c}_{statistic.name}" for c in _ERROR_COLUMNS)
    return _SUMMARY_COLUMNS.get(statistic.name, default) + errors


def percolation_columns():
    """Columns of ``tables/percolation.csv`` for the statistics registered now.

    ``space, model, median_phi_l, median_phi_t``, then for each per-slice
    statistic X its median, 16th and 84th percentiles and slice count (for
    delta_phi: ``median_delta_phi, lo68, hi68, n_slices``), and the
    realization-level error of its median: ``error_realizations_X,
    error_method_X, m_realizations_X``.
    """
    columns = ["space", "model", "median_phi_l", "median_phi_t"]
    for statistic in registry.per_slice():
        columns += _summary_columns(statistic)
    return tuple(columns)


#: The percolation columns of the built-in statistics (the contract of docs/outputs.md).
PERCOLATION_COLUMNS = percolation_columns()


def _models(results):
    return list(dict.fromkeys(results["model"].tolist()))


def paper_tests(results, test_filling_factor=TABLE_1_FILLING_FACTOR):
    """The rows of ``tables/wilcoxon.csv``: Tables 1-3 and the K-S checks of the text.

    The paper's comparisons (:func:`bullseye.study.comparisons.paper_comparisons`)
    of the models and spaces in ``results``, paired where the samples share
    particles (:func:`~bullseye.study.comparisons.same_particles`), as rows
    (:func:`~bullseye.study.comparisons.comparison_rows`). Table 1 is at
    ``test_filling_factor`` (dimensionless).
    """
    comparisons = paper_comparisons(
        _models(results),
        set(results["space"].tolist()),
        test_filling_factor,
        paired=same_particles,
    )
    return comparison_rows(results, comparisons)


def _realization_errors(matrix, runs):
    """Realization-level error of the median of each column of ``matrix`` (a dict per column).

    :func:`bullseye.stats.realizations.realization_error`, one call per column, each
    with the same seed: the bootstrap for m >= 5 draws the same realizations for
    every filling factor.
    """
    from ..stats.realizations import realization_error

    return [
        realization_error(column, runs, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED)
        for column in np.asarray(matrix).T
    ]


def _median_rows(results, statistic, model, space, phis):
    """Rows of the median table for one statistic, model and space (none without values)."""
    from ..stats import ensemble

    matrix, blocks = samples.per_slice_matrix(results, statistic.name, model, space, phis)
    counts = np.sum(np.isfinite(matrix), axis=0)
    if not counts.any():
        return []
    keep = counts > 0
    median, lo68, hi68, error = (
        np.atleast_1d(x) for x in ensemble.ensemble_median(matrix[:, keep])
    )
    runs = np.array([int(b.split(":")[0]) for b in blocks])  # a box is "realization:axis"
    errors = _realization_errors(matrix[:, keep], runs)
    return [
        {
            "space": space,
            "model": model,
            "kind": statistic.kind,
            "phi": float(phis[j]),
            "median": float(median[i]),
            "lo68": float(lo68[i]),
            "hi68": float(hi68[i]),
            "median_error": float(error[i]),
            "error_realizations": errors[i]["error"],
            "lo68_realizations": errors[i]["lo68"],
            "hi68_realizations": errors[i]["hi68"],
            "error_method": errors[i]["method"],
            "m_realizations": errors[i]["m"],
            "n_slices": int(counts[j]),
        }
        for i, j in enumerate(np.flatnonzero(keep))
    ]


def path_ratio_medians(results):
    """Rows of ``tables/path_ratio_medians.csv``: the median against phi (paper Fig. 5).

    One row per space, model, per-filling-factor statistic of the registry
    (``kind``: ``void``, ``structure``) and filling factor. ``lo68``, ``hi68`` are
    the 16th and 84th percentiles of single slices; ``median_error`` is the
    paper's error of the median, that interval's half-width over sqrt(n)
    (optimistic). ``error_realizations`` and its 68% interval
    ``lo68_realizations``, ``hi68_realizations`` come from the scatter between
    realizations (:func:`bullseye.stats.realizations.realization_error`:
    ``error_method`` ``bootstrap`` for m >= 5, ``student_t`` for 2 <= m < 5,
    ``none`` and NaN for m = 1), ``m_realizations`` the realizations with a value.
    """
    phis = np.array(sorted(set(results["filling_factor"].astype(np.float64).tolist())))
    rows = []
    for space in ("redshift", "real"):
        for model in _models(results):
            for statistic in registry.per_filling_factor():
                rows += _median_rows(results, statistic, model, space, phis)
    return rows


def _summary(values):
    """Median, 16th and 84th percentiles and count of the finite values (NaN for none)."""
    finite = values[np.isfinite(values)]
    lo68, hi68 = np.percentile(finite, [16, 84]) if len(finite) else (np.nan,) * 2
    median = float(np.median(finite)) if len(finite) else np.nan
    return median, float(lo68), float(hi68), int(len(finite))


def percolation(results):
    """Rows of ``tables/percolation.csv``: medians of phi_L, phi_T and each per-slice statistic.

    One row per space and model with the columns :func:`percolation_columns`; the
    realization-level error of each median is that of :func:`path_ratio_medians`.
    """
    rows = []
    for space in ("redshift", "real"):
        for model in _models(results):
            mask = samples.one_per_slice(results, samples.select(results, model=model, space=space))
            if not mask.any():
                continue
            row = {
                "space": space,
                "model": model,
                "median_phi_l": float(np.nanmedian(results["spanning_phi_los"][mask])),
                "median_phi_t": float(np.nanmedian(results["spanning_phi_transverse"][mask])),
            }
            runs = results["realization"][mask]
            for statistic in registry.per_slice():
                values = results[statistic.name][mask].astype(np.float64)
                summary = _summary(values)
                if np.isfinite(values).any():
                    (error,) = _realization_errors(values[:, None], runs)
                    summary += (error["error"], error["method"], error["m"])
                else:
                    summary += (np.nan, None, 0)
                row.update(zip(_summary_columns(statistic), summary, strict=True))
            rows.append(row)
    return rows


def bias_rows(measures, nu):
    """Rows of ``tables/bias.csv`` from the bias tasks' measures, one per realization.

    ``kernel`` is the tagging field's smoothing kernel the task reports (empty
    where it reports none); ``b_paper`` is the paper's b = 1.8 (sec. 2).
    """
    return [
        {
            "realization": r,
            "nu": float(m.get("nu", nu)),
            "kernel": m.get("kernel"),
            "tagged_fraction": m["tagged_fraction"],
            "b_sigma8": m["b_sigma8"],
            "b_power": m["b_power"],
            "b_paper": PAPER_BIAS,
        }
        for r, m in sorted(measures.items())
    ]
