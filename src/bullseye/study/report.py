"""``report.html``: one self-contained page that reads the run for a person.

Figures are embedded as base64 PNG, so the file can be mailed or opened
offline. The page shows the run's parameters, each table beside the paper's
values with a sentence per result on whether it agrees, the correlation-aware
P values and why they are weaker (the floor 1/C(2m, m) of a rank test on m
boxes per model), and the run's timing. How to read it: docs/outputs.md.
"""

import base64
import html
import json
import math
from pathlib import Path

from .._io import atomic_path
from ..stats import registry
from . import paper
from .paper import pretty_model
from .table_formats import format_value

_CSS = """
body { font-family: sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th { background: #eee; } td.text { text-align: left; }
.summary { font-size: 1.05em; }
.agree { color: #0a6b0a; } .disagree { color: #a00; } .neutral { color: #555; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""

# Counts the figures that decoded, so a headless browser's DOM shows they rendered.
_SCRIPT = """
window.addEventListener("load", function () {
  var imgs = document.querySelectorAll("img"), ok = 0;
  for (var i = 0; i < imgs.length; i++) { if (imgs[i].naturalWidth > 0) ok++; }
  document.body.setAttribute("data-figures-rendered", ok + "/" + imgs.length);
});
"""


def _fmt(value, digits=3):
    text = format_value(value, digits)
    return text if text else "&ndash;"


def _paper_text(row):
    return html.escape(paper.paper_value_text(row)) or "&ndash;"


def _table_html(columns, rows, text_columns=()):
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = []
    for row in rows:
        cells = []
        for c in columns:
            value = row[c]
            if c in text_columns or isinstance(value, str):
                cells.append(f'<td class="text">{html.escape(str(value))}</td>')
            else:
                cells.append(f"<td>{_fmt(value)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _wilcoxon_html(rows):
    columns = ("table", "statistic", "comparison", "phi", "ours", "paper", "blocks", "n_a", "n_b")
    head = "".join(f"<th>{c}</th>" for c in columns)
    body = []
    for row in rows:
        css, _ = paper.agreement(row)
        body.append(
            "<tr>"
            f"<td>{row['table']}</td><td class='text'>{row['statistic']}</td>"
            f"<td class='text'>{html.escape(row['comparison'])}</td><td>{_fmt(row['phi'])}</td>"
            f"<td class='{css}'>{_fmt(row['p_value'])}</td><td>{_paper_text(row)}</td>"
            f"<td>{_fmt(row['p_value_blocks'])}</td><td>{row['n_a']}</td><td>{row['n_b']}</td>"
            "</tr>"
        )
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _path_pivot_html(path_rows, phis):
    """Median ratios as one row per (space, kind, phi) and one column per model."""
    models = list(dict.fromkeys(r["model"] for r in path_rows))
    cells = {(r["space"], r["kind"], r["phi"], r["model"]): r for r in path_rows}
    head = "".join(f"<th>{html.escape(pretty_model(m))}</th>" for m in models)
    body = []
    for space in ("redshift", "real"):
        for kind in (s.kind for s in registry.per_filling_factor()):
            for phi in phis:
                row = [f"<td class='text'>{space}</td><td class='text'>{kind}</td><td>{phi:g}</td>"]
                present = False
                for m in models:
                    r = cells.get((space, kind, phi, m))
                    if r is None:
                        row.append("<td>&ndash;</td>")
                        continue
                    present = True
                    median, error = paper.median_and_error(r)
                    row.append(f"<td>{median:.3f} &plusmn; {error:.3f}</td>")
                if present:
                    body.append("<tr>" + "".join(row) + "</tr>")
    return f"<table><tr><th>space</th><th>paths</th><th>phi</th>{head}</tr>{''.join(body)}</table>"


def _figure_html(png, caption):
    data = base64.b64encode(Path(png).read_bytes()).decode()
    return (
        f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def _head(config):
    """The page's head, title and the opening paragraph."""
    return [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>bullseye run {html.escape(config.name)}</title>",
        f"<style>{_CSS}</style><script>{_SCRIPT}</script></head><body>",
        f"<h1>bullseye run: {html.escape(config.name)}</h1>",
        "<p>A reproduction of Thomas, Melott, Feldman &amp; Shandarin, <i>Quantifying the "
        "Bull's Eye Effect</i> (astro-ph/0305475): path lengths and percolation of thin "
        "density slices in real and redshift space, for a high-Omega model, the same run's "
        "biased particles, and a low-Omega model.</p>",
    ]


def _parameters_section(config, manifest, results, boxes):
    """The run's parameters: models, boxes, slices, filling factors, simulation or snapshots."""
    s, st = config.simulation, config.statistics
    models = list(dict.fromkeys(results["model"].tolist()))
    params = [
        ("config hash", manifest["config_hash"][:12]),
        ("models", ", ".join(pretty_model(m) for m in models)),
        *((f"model {pretty_model(m.name)}", m.describe()) for m in config.models),
        ("boxes per model (realization x axis)", boxes),
        ("slices per model and space", int(results["slice"].size and _slices_per(results))),
        ("filling factors", ", ".join(f"{p:g}" for p in st.filling_factors)),
        ("smoothing: lambda / r0", config.slices.smoothing_fraction),
        ("slice stride, thickness (cells)", f"{config.slices.stride}, {config.slices.thickness}"),
    ]
    if any(m.source == "simulate" for m in config.models):
        params[2 + len(config.models) : 2 + len(config.models)] = [
            (
                "particles",
                f"{s.n_side}^3 in {s.box_size} Mpc/h (cell {config.cell_size:.4g} Mpc/h)",
            ),
            ("PM steps from a", f"{s.steps} from {s.a_start}"),
            ("realizations", config.realizations),
        ]
    table = _table_html(
        ("parameter", "value"),
        [{"parameter": k, "value": str(v)} for k, v in params],
        text_columns=("parameter", "value"),
    )
    return ["<h2>Parameters</h2>", table]


def _table_title(table, phi):
    """The heading of one table's sentences: the paper's Tables 1-3, or a study's own label."""
    titles = {
        "1": f"Table 1: void path ratio between models, redshift space, phi = {phi:g}",
        "2": "Table 2: delta_phi, redshift against real space",
        "3": "Table 3: delta_phi between models, redshift space",
    }
    return titles.get(str(table), f"Table {table}")


def _verdict_groups(wilcoxon, path_rows, phi):
    """(title, [(verdict, sentence)]) per group: Fig. 5, then each table of the tests."""
    groups = [("Path-length ratios (paper Fig. 5)", paper.direction_agreement(path_rows, phi))]
    for table in dict.fromkeys(r["table"] for r in wilcoxon):
        rows = [r for r in wilcoxon if r["table"] == table]
        groups.append((_table_title(table, phi), [paper.agreement(r) for r in rows]))
    return groups


def _paper_section(wilcoxon, path_rows, phi, n_slices):
    """Results against the paper: the count agreeing, the rule, one sentence per result."""
    groups = _verdict_groups(wilcoxon, path_rows, phi)
    judged = [css for _, sentences in groups for css, _ in sentences if css != "neutral"]
    level, upper = f"{paper.SIGNIFICANCE:g}", f"{1 - paper.SIGNIFICANCE:g}"
    parts = [
        "<h2>Results against the paper</h2>",
        f"<p class='summary'><b>{judged.count('agree')} of {len(judged)}</b> results the paper "
        "reports come out its way here. A test agrees when it reaches the paper's verdict at "
        f"the {paper.SIGNIFICANCE:.0%} level: P &lt; {level} where the paper finds a difference, "
        f"{level} &le; P &le; {upper} where it finds none, P &gt; {upper} where it finds one "
        "the other way. Paired tests, which the paper does not give, are shown in grey and not "
        "counted."
        + (
            f" This run has {n_slices} slices per model and space against the paper's "
            f"{paper.PAPER_SLICES}, so the paper's P &lt; 1e-7 results need not all be reached "
            "here."
            if n_slices < paper.PAPER_SLICES
            else ""
        )
        + "</p>",
    ]
    for title, sentences in groups:
        n_agree = sum(css == "agree" for css, _ in sentences)
        n_judged = sum(css != "neutral" for css, _ in sentences)
        parts.append(f"<h3>{html.escape(title)} ({n_agree} of {n_judged} agree)</h3><ul>")
        for css, sentence in sentences:
            parts.append(f"<li class='{css}'>{html.escape(sentence)}</li>")
        parts.append("</ul>")
    return parts


def _tests_section(wilcoxon, phi):
    """Tests between ensembles: every P value beside the paper's."""
    return [
        "<h2>Tests between ensembles (paper Tables 1&ndash;3)</h2>"
        f"<p>Table 1 compares the void path ratio (line of sight / transverse mean path) in "
        f"redshift space at phi = {phi}; Tables 2 and 3 compare delta_phi = phi_L &minus; phi_T. "
        "P is the one-sided probability that A is <i>not</i> greater than B (Wilcoxon rank-sum; "
        "the paired signed-rank test where both come from the same particles); K-S is two-sided. "
        "&lsquo;paper&rsquo; is the published value (&lt; 1e-7 where the paper says only "
        "&ldquo;vanishingly small&rdquo;).</p>",
        _wilcoxon_html(wilcoxon),
    ]


def _correlation_section(wilcoxon, boxes):
    """Correlation-aware P values: why the box test is weaker, and how many boxes it needs."""
    floor = paper.rank_test_floor(max(1, boxes))
    m, boxes_paper = paper.PAPER_REALIZATIONS, paper.PAPER_REALIZATIONS * paper.PAPER_AXES
    parts = [
        "<h3>Correlation-aware P values</h3>"
        "<p>The slices of one box are not independent: neighbouring slices share structures, "
        "and the three line-of-sight axes of one run share its particles. The paper's P values "
        "treat every slice as independent and are therefore optimistic. The column "
        "&lsquo;blocks&rsquo; repeats each test on the boxes (one per realization and axis) "
        "instead of the slices, which allows for that correlation. It is necessarily much "
        "weaker: a rank test on m box values per model cannot give P below 1/C(2m, m), "
        f"and this run has m = {boxes} boxes per model, so its floor is {floor:.3g}. "
        f"With the paper's {m} realizations a rank test on realization means cannot go below "
        f"1/C({2 * m}, {m}) = {paper.rank_test_floor(m):.3g}, and even counting the "
        f"{boxes_paper} (realization, axis) boxes, which are not independent, it stops at "
        f"{paper.rank_test_floor(boxes_paper):.2g}.</p>"
    ]
    both = [
        r
        for r in wilcoxon
        if math.isfinite(r["p_value"])
        and r["p_value_blocks"] is not None
        and math.isfinite(r["p_value_blocks"])
    ]
    if both:
        level = paper.SIGNIFICANCE
        by_slices = sum(r["p_value"] < level for r in both)
        by_boxes = sum(r["p_value_blocks"] < level for r in both)
        at_floor = sum(r["p_value_blocks"] <= floor * (1 + 1e-9) for r in both)
        parts.append(
            f"<p>In this run, of the {len(both)} tests with both values, {by_slices} are "
            f"significant at {level:.0%} on slices and {by_boxes} on boxes; {at_floor} of the box "
            f"P values sit at the floor {floor:.3g}, where more boxes would be needed to go "
            "further.</p>"
        )
    needs = [
        {
            "significance": p,
            "boxes per model": paper.boxes_needed(p),
            "floor": paper.rank_test_floor(paper.boxes_needed(p)),
        }
        for p in (paper.SIGNIFICANCE, 1e-3, 3e-4, 1e-5, paper.VANISHING_BOUND)
    ]
    parts.append("<p>Independent boxes (realizations) per model a rank test needs:</p>")
    parts.append(_table_html(("significance", "boxes per model", "floor"), needs))
    return parts


def _tables_section(tables, phi):
    """The median path ratios (pivoted), percolation and bias tables."""
    parts = []
    for name, title in (
        ("path_ratio_medians", "Median path ratios (paper Fig. 5)"),
        ("percolation", "Percolation (paper section 2.2)"),
        ("bias", f"Bias (paper: b = {paper.PAPER_BIAS:g} for nu = 1)"),
    ):
        if name not in tables:
            continue
        columns, rows, caption = tables[name]
        parts.append(f"<h2>{html.escape(title)}</h2>")
        if name == "path_ratio_medians":
            phis = [p for p in (0.05, phi, 0.15, 0.3) if any(r["phi"] == p for r in rows)]
            parts.append(
                f"<p>{html.escape(caption)}: median over slices &plusmn; its error (the larger "
                "of the 68% interval over sqrt(n) and the box bootstrap), at selected filling "
                "factors; every filling factor, the 68% intervals and the slice counts are in "
                "<code>tables/path_ratio_medians.csv</code>. 1 means no preferred direction.</p>"
            )
            parts.append(_path_pivot_html(rows, phis))
            continue
        parts.append(f"<p>{html.escape(caption)}</p>")
        parts.append(_table_html(columns, rows, text_columns=("space", "model", "kind")))
    return parts


def _figures_section(figures):
    """Every figure, embedded."""
    parts = ["<h2>Figures</h2>"]
    for png, _pdf, caption, _sources in figures.values():
        parts.append(_figure_html(png, caption))
    return parts


def _timing_section(manifest):
    """Stage times, wall time, memory and versions."""
    stage_rows = [
        {
            "stage": name,
            "seconds": info.get("seconds"),
            "tasks run": info.get("ran", ""),
            "of": info.get("tasks", ""),
        }
        for name, info in manifest["stages"].items()
    ]
    peak = manifest.get("peak_rss_mib", {})
    versions = json.dumps(manifest["versions"], sort_keys=True)
    return [
        "<h2>Timing</h2>",
        _table_html(("stage", "seconds", "tasks run", "of"), stage_rows, text_columns=("stage",)),
        f"<p>Wall time {manifest.get('wall_seconds', 0):.1f} s on "
        f"{html.escape(manifest['executor'])}"
        f" ({manifest['cpu_count']} cores); peak memory {peak.get('this_process', 0):.0f} MiB in "
        f"this process, {peak.get('largest_task_process', 0):.0f} MiB in the largest process "
        "that ran a task. Started "
        f"{manifest['started']}, finished {manifest.get('finished', '')}. A rerun skips finished "
        "tasks, so a resumed run's stage times count only the work it did.</p>",
        f"<p>Versions: <code>{html.escape(versions)}</code></p>",
    ]


def render(config, manifest, collected):
    """The report page as a string (see :func:`write_report`).

    Parameters
    ----------
    config : RunConfig
    manifest : dict
        The run's manifest (config hash, stage times, versions).
    collected : dict
        ``results``, ``tables`` and ``figures`` of
        :func:`bullseye.study.pipeline.collect_outputs`.
    """
    tables, results = collected["tables"], collected["results"]
    wilcoxon = tables["wilcoxon"][1]
    phi = config.statistics.test_filling_factor
    boxes = len({(r, a) for r, a in zip(results["realization"], results["axis"], strict=True)})
    n_slices = _slices_per(results) if results["slice"].size else 0
    parts = [
        *_head(config),
        *_parameters_section(config, manifest, results, boxes),
        *_paper_section(wilcoxon, tables["path_ratio_medians"][1], phi, n_slices),
        *_tests_section(wilcoxon, phi),
        *_correlation_section(wilcoxon, boxes),
        *_tables_section(tables, phi),
        *_figures_section(collected["figures"]),
        *_timing_section(manifest),
        "</body></html>",
    ]
    return "\n".join(parts)


def _slices_per(results):
    keys = {
        (m, sp, r, a, s)
        for m, sp, r, a, s in zip(
            results["model"],
            results["space"],
            results["realization"],
            results["axis"],
            results["slice"],
            strict=True,
        )
    }
    models_spaces = {(k[0], k[1]) for k in keys}
    return len(keys) // max(1, len(models_spaces))


def write_report(path, config, manifest, collected):
    """Write ``report.html`` atomically; return its path."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(render(config, manifest, collected))
    return path
