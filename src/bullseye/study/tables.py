"""The run's tables: the paper's Tables 1-3 with our P values, medians, percolation, bias.

Every table is a list of row dicts with fixed columns (the contract of
docs/outputs.md) and is written as CSV, Markdown and LaTeX by
:func:`write_table`. The inputs are the per-slice results (one row per model,
space, realization, axis, slice and filling factor; see
:func:`bullseye.study.pipeline.collect_outputs`).

The paper's P values (Thomas et al. 2003, Tables 1-3 and the K-S checks of
sections 2.1 and 2.2) are in :data:`PAPER_P_VALUES`; where the paper prints only
"vanishingly small (less than 1e-7)" the value is stored as 1e-7 with
``p_value_paper_is_upper_bound`` true (SCIENCE.md sec. 6).
"""

import csv
import math

import numpy as np

from .._io import atomic_path

WILCOXON_COLUMNS = (
    "table",
    "statistic",
    "comparison",
    "model_a",
    "space_a",
    "model_b",
    "space_b",
    "phi",
    "p_value",
    "p_value_paper",
    "p_value_paper_is_upper_bound",
    "p_value_blocks",
    "n_a",
    "n_b",
)
PATH_RATIO_COLUMNS = (
    "space",
    "model",
    "kind",
    "phi",
    "median",
    "lo68",
    "hi68",
    "median_error",
    "median_error_blocks",
    "n_slices",
)
PERCOLATION_COLUMNS = (
    "space",
    "model",
    "median_phi_l",
    "median_phi_t",
    "median_delta_phi",
    "lo68",
    "hi68",
    "n_slices",
)
BIAS_COLUMNS = ("realization", "nu", "tagged_fraction", "b_sigma8", "b_power", "b_paper")

#: Box resamples of the block bootstrap of the median path ratios.
BOOTSTRAP_RESAMPLES = 500

#: The paper's b = sigma8(biased) / sigma8(all) (section 2).
PAPER_BIAS = 1.8

VANISHING = (1e-7, True)  # the paper's "vs": P < 1e-7

#: (table, statistic, model_a, space_a, model_b, space_b) -> (P, is upper bound).
PAPER_P_VALUES = {
    # Table 1: void path ratio, redshift space, phi = 0.1.
    (1, "wilcoxon", "high", "redshift", "low", "redshift"): VANISHING,
    (1, "wilcoxon", "high_biased", "redshift", "low", "redshift"): VANISHING,
    (1, "wilcoxon", "high", "redshift", "high_biased", "redshift"): (0.1118, False),
    # K-S checks of section 2.1 ("less than 1e-5 %"; "about 33 %").
    (1, "ks", "low", "redshift", "high", "redshift"): VANISHING,
    (1, "ks", "low", "redshift", "high_biased", "redshift"): VANISHING,
    (1, "ks", "high", "redshift", "high_biased", "redshift"): (0.33, False),
    # Table 2: delta_phi, redshift vs real, per model.
    (2, "wilcoxon", "high", "redshift", "high", "real"): VANISHING,
    (2, "wilcoxon", "low", "redshift", "low", "real"): VANISHING,
    (2, "wilcoxon", "high_biased", "redshift", "high_biased", "real"): VANISHING,
    (2, "ks", "high", "redshift", "high", "real"): VANISHING,
    (2, "ks", "low", "redshift", "low", "real"): VANISHING,
    (2, "ks", "high_biased", "redshift", "high_biased", "real"): VANISHING,
    # Table 3: delta_phi between models, redshift space.
    (3, "wilcoxon", "high", "redshift", "low", "redshift"): (2.63e-7, False),
    (3, "wilcoxon", "high_biased", "redshift", "low", "redshift"): (0.9995, False),
    (3, "wilcoxon", "high", "redshift", "high_biased", "redshift"): VANISHING,
    (3, "ks", "high", "redshift", "low", "redshift"): VANISHING,
    (3, "ks", "high_biased", "redshift", "low", "redshift"): VANISHING,
    (3, "ks", "high", "redshift", "high_biased", "redshift"): VANISHING,
}

#: Models that come from the same particles (paired samples; SCIENCE.md sec. 6).
_SAME_PARTICLES = {frozenset(("high", "high_biased"))}

_PRETTY = {"high": "High", "high_biased": "High (biased)", "low": "Low"}


def pretty_model(model):
    """The paper's name of a model ("High (biased)")."""
    return _PRETTY.get(model, model)


def _p(result):
    """The P value of a test's result (a float, or a tuple/dict whose first entry is P)."""
    if isinstance(result, dict):
        result = result.get("p_value", next(iter(result.values())))
    if isinstance(result, tuple | list):
        result = result[0]
    return float(result)


def _select(results, **where):
    mask = np.ones(len(results["model"]), dtype=bool)
    for key, value in where.items():
        column = results[key]
        if isinstance(value, float):
            mask &= np.abs(column.astype(np.float64) - value) < 1e-9
        else:
            mask &= column == value
    return mask


def _one_per_slice(results, mask):
    """Restrict ``mask`` to the first filling factor (per-slice quantities repeat per row)."""
    first = np.min(results["filling_factor"].astype(np.float64))
    return mask & (np.abs(results["filling_factor"].astype(np.float64) - first) < 1e-12)


def _blocks(results, mask):
    """Block label of each selected row: its box, i.e. (realization, axis)."""
    return np.array(
        [
            f"{r}:{a}"
            for r, a in zip(results["realization"][mask], results["axis"][mask], strict=True)
        ]
    )


def _slice_keys(results, mask):
    return list(
        zip(
            results["realization"][mask].tolist(),
            results["axis"][mask].tolist(),
            results["slice"][mask].tolist(),
            strict=True,
        )
    )


def _sample(results, quantity, model, space, phi=None):
    """Finite values of ``quantity`` for one model and space, with block labels and slice keys."""
    mask = _select(results, model=model, space=space)
    if phi is None:
        mask = _one_per_slice(results, mask)
    else:
        mask &= _select(results, filling_factor=phi)
    values = results[quantity][mask].astype(np.float64)
    blocks = _blocks(results, mask)
    keys = _slice_keys(results, mask)
    finite = np.isfinite(values)
    return values[finite], blocks[finite], [k for k, f in zip(keys, finite, strict=True) if f]


def _paired(a, b):
    """Values of two samples on the slices they share (same realization, axis, slice)."""
    index_b = {k: i for i, k in enumerate(b[2])}
    pairs = [(i, index_b[k]) for i, k in enumerate(a[2]) if k in index_b]
    ia = np.array([i for i, _ in pairs], dtype=np.int64)
    ib = np.array([j for _, j in pairs], dtype=np.int64)
    return a[0][ia], b[0][ib], a[1][ia], b[1][ib]


def _test_row(table, statistic, a_spec, b_spec, phi, a, b):
    from ..stats import ensemble as stats

    model_a, space_a = a_spec
    model_b, space_b = b_spec
    paper = PAPER_P_VALUES.get((table, statistic, model_a, space_a, model_b, space_b))
    if statistic == "signed_rank":
        va, vb, ba, bb = _paired(a, b)
    else:
        va, vb, ba, bb = a[0], b[0], a[1], b[1]
    enough = len(va) > 1 and len(vb) > 1
    if statistic == "wilcoxon":
        p = _p(stats.wilcoxon_rank_sum(va, vb)) if enough else math.nan
    elif statistic == "ks":
        p = _p(stats.ks_two_sample(va, vb)) if enough else math.nan
    else:
        p = _p(stats.signed_rank(va, vb)) if enough else math.nan
    p_blocks = math.nan
    if statistic != "ks" and enough and len(set(ba)) > 1 and len(set(bb)) > 1:
        p_blocks = _p(stats.block_test(va, ba, vb, bb))
    same_model = model_a == model_b
    comparison = (
        f"{pretty_model(model_a)}: {space_a} vs {space_b}"
        if same_model
        else f"{pretty_model(model_a)} vs {pretty_model(model_b)}"
    )
    return {
        "table": table,
        "statistic": statistic,
        "comparison": comparison,
        "model_a": model_a,
        "space_a": space_a,
        "model_b": model_b,
        "space_b": space_b,
        "phi": phi,
        "p_value": p,
        "p_value_paper": None if paper is None else paper[0],
        "p_value_paper_is_upper_bound": None if paper is None else paper[1],
        "p_value_blocks": p_blocks,
        "n_a": len(va),
        "n_b": len(vb),
    }


def paper_tests(results, test_filling_factor=0.1):
    """The rows of ``tables/wilcoxon.csv``: Tables 1-3 and the K-S checks of the text.

    Table 1 tests the void path ratio (line of sight / transverse mean void
    path) in redshift space at ``test_filling_factor``; Tables 2 and 3 test
    delta_phi = phi_L - phi_T. ``p_value`` is the test on all slices as the
    paper does; ``p_value_blocks`` is :func:`bullseye.stats.ensemble.block_test` on the
    boxes (realization, axis), which allows for the correlation of slices of
    one box. Pairs of samples from the same particles also get the paired
    signed-rank test.
    """
    models = list(dict.fromkeys(results["model"].tolist()))
    spaces = set(results["space"].tolist())
    phi = float(test_filling_factor)
    rows = []

    def pairs():
        for a, b in (("high", "low"), ("high_biased", "low"), ("high", "high_biased")):
            if a in models and b in models:
                yield a, b
        extra = [m for m in models if m not in _PRETTY]
        for i, a in enumerate(models):
            for b in models[i + 1 :]:
                if (a in extra or b in extra) and a != b:
                    yield a, b

    if "redshift" in spaces:
        for a, b in pairs():
            sa = _sample(results, "void_ratio", a, "redshift", phi)
            sb = _sample(results, "void_ratio", b, "redshift", phi)
            rows.append(_test_row(1, "wilcoxon", (a, "redshift"), (b, "redshift"), phi, sa, sb))
            if frozenset((a, b)) in _SAME_PARTICLES:
                rows.append(
                    _test_row(1, "signed_rank", (a, "redshift"), (b, "redshift"), phi, sa, sb)
                )
            # The paper's K-S checks name low first; K-S is symmetric.
            if b == "low":
                rows.append(_test_row(1, "ks", (b, "redshift"), (a, "redshift"), phi, sb, sa))
            else:
                rows.append(_test_row(1, "ks", (a, "redshift"), (b, "redshift"), phi, sa, sb))
    if {"real", "redshift"} <= spaces:
        for m in models:
            sa = _sample(results, "delta_phi", m, "redshift")
            sb = _sample(results, "delta_phi", m, "real")
            for statistic in ("wilcoxon", "signed_rank", "ks"):
                rows.append(_test_row(2, statistic, (m, "redshift"), (m, "real"), None, sa, sb))
    if "redshift" in spaces:
        for a, b in pairs():
            sa = _sample(results, "delta_phi", a, "redshift")
            sb = _sample(results, "delta_phi", b, "redshift")
            statistics = ["wilcoxon"]
            if frozenset((a, b)) in _SAME_PARTICLES:
                statistics.append("signed_rank")
            for statistic in (*statistics, "ks"):
                rows.append(_test_row(3, statistic, (a, "redshift"), (b, "redshift"), None, sa, sb))
    return rows


def _per_slice_matrix(results, quantity, model, space, phis):
    """(n_slices, n_phi) values of ``quantity`` (NaN where missing) and each slice's block."""
    mask = _select(results, model=model, space=space)
    keys = np.array([f"{r}:{a}:{s}" for r, a, s in _slice_keys(results, mask)], dtype=object)
    if not len(keys):
        return np.empty((0, len(phis))), np.empty(0, dtype=object)
    labels, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    column = np.searchsorted(phis, results["filling_factor"][mask].astype(np.float64) - 1e-12)
    matrix = np.full((len(labels), len(phis)), np.nan)
    matrix[inverse, column] = results[quantity][mask].astype(np.float64)
    return matrix, _blocks(results, mask)[first]


def path_ratio_medians(results):
    """Rows of ``tables/path_ratio_medians.csv``: the median ratio against phi (paper Fig. 5).

    ``median_error`` is the 68% interval over sqrt(n); ``median_error_blocks``
    comes from resampling whole boxes (:func:`bullseye.stats.ensemble.block_median_error`,
    all filling factors in one call).
    """
    from ..stats import ensemble as stats

    rows = []
    models = list(dict.fromkeys(results["model"].tolist()))
    phis = np.array(sorted(set(results["filling_factor"].astype(np.float64).tolist())))
    for space in ("redshift", "real"):
        for model in models:
            for kind in ("void", "structure"):
                matrix, blocks = _per_slice_matrix(results, f"{kind}_ratio", model, space, phis)
                counts = np.sum(np.isfinite(matrix), axis=0)
                if not counts.any():
                    continue
                keep = counts > 0
                median, lo68, hi68, error = (
                    np.atleast_1d(x) for x in stats.ensemble_median(matrix[:, keep])
                )
                if len(set(blocks)) > 1:
                    # 500 resamples fix the error to ~3% (1/sqrt(2 * 500)), well inside its
                    # own uncertainty from having only a few boxes (tens of per cent).
                    error_blocks = np.atleast_1d(
                        stats.block_median_error(
                            matrix[:, keep], blocks, n_resamples=BOOTSTRAP_RESAMPLES
                        )
                    )
                else:
                    error_blocks = np.full(keep.sum(), np.nan)
                for i, j in enumerate(np.flatnonzero(keep)):
                    rows.append(
                        {
                            "space": space,
                            "model": model,
                            "kind": kind,
                            "phi": float(phis[j]),
                            "median": float(median[i]),
                            "lo68": float(lo68[i]),
                            "hi68": float(hi68[i]),
                            "median_error": float(error[i]),
                            "median_error_blocks": float(error_blocks[i]),
                            "n_slices": int(counts[j]),
                        }
                    )
    return rows


def percolation(results):
    """Rows of ``tables/percolation.csv``: medians of phi_L, phi_T and delta_phi per model."""
    rows = []
    models = list(dict.fromkeys(results["model"].tolist()))
    for space in ("redshift", "real"):
        for model in models:
            mask = _one_per_slice(results, _select(results, model=model, space=space))
            if not mask.any():
                continue
            phi_l = results["spanning_phi_los"][mask].astype(np.float64)
            phi_t = results["spanning_phi_transverse"][mask].astype(np.float64)
            delta = phi_l - phi_t
            finite = np.isfinite(delta)
            lo68, hi68 = np.percentile(delta[finite], [16, 84]) if finite.any() else (np.nan,) * 2
            rows.append(
                {
                    "space": space,
                    "model": model,
                    "median_phi_l": float(np.nanmedian(phi_l)),
                    "median_phi_t": float(np.nanmedian(phi_t)),
                    "median_delta_phi": float(np.median(delta[finite])),
                    "lo68": float(lo68),
                    "hi68": float(hi68),
                    "n_slices": int(finite.sum()),
                }
            )
    return rows


def bias_rows(measures, nu):
    """Rows of ``tables/bias.csv`` from the bias tasks' measures, one per realization."""
    return [
        {
            "realization": r,
            "nu": float(m.get("nu", nu)),
            "tagged_fraction": m["tagged_fraction"],
            "b_sigma8": m["b_sigma8"],
            "b_power": m["b_power"],
            "b_paper": PAPER_BIAS,
        }
        for r, m in sorted(measures.items())
    ]


# --- writing -----------------------------------------------------------------------------


def format_value(value, digits=None):
    """A cell as text: empty for None/NaN, true/false, shortest round-trip floats."""
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        if not math.isfinite(value):
            return ""
        return f"{value:.{digits}g}" if digits else repr(float(value))
    return str(value)


def write_csv(path, columns, rows):
    """Write rows (dicts) with exactly ``columns`` to a CSV file, atomically."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([format_value(row[c]) for c in columns])


def markdown(columns, rows, digits=4):
    """A Markdown table of the rows."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(format_value(row[c], digits) for c in columns) + " |")
    return "\n".join(lines) + "\n"


def _latex_escape(text):
    for a, b in (("\\", r"\textbackslash{}"), ("_", r"\_"), ("%", r"\%"), ("&", r"\&")):
        text = text.replace(a, b)
    return text


def latex(columns, rows, caption, digits=4):
    """A LaTeX ``tabular`` (booktabs) of the rows, inside a ``table`` with a caption."""
    lines = [
        r"\begin{table}",
        r"\centering",
        rf"\caption{{{_latex_escape(caption)}}}",
        r"\begin{tabular}{" + "l" * len(columns) + "}",
        r"\toprule",
        " & ".join(_latex_escape(c) for c in columns) + r" \\",
        r"\midrule",
    ]
    for row in rows:
        lines.append(
            " & ".join(_latex_escape(format_value(row[c], digits)) for c in columns) + r" \\"
        )
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def write_table(directory, name, columns, rows, caption):
    """Write ``name``.csv, .md and .tex in ``directory``; return the three paths."""
    paths = []
    for ext, text in (
        ("md", f"{caption}\n\n" + markdown(columns, rows)),
        ("tex", latex(columns, rows, caption)),
    ):
        path = directory / f"{name}.{ext}"
        with atomic_path(path) as tmp:
            tmp.write_text(text)
        paths.append(path)
    csv_path = directory / f"{name}.csv"
    write_csv(csv_path, columns, rows)
    return [csv_path, *paths]


def read_csv(path):
    """Read a table written by :func:`write_csv` back as a list of dicts of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))
