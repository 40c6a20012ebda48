"""``report.html``: one self-contained page that reads the run for a person.

Figures are embedded as base64 PNG, so the file can be mailed or opened
offline. The page opens with the answer (issue 24): each model's estimate of f,
f sigma8 and Omega_m beside its truth (filled in by the inference stage), the
paper's Fig. 5 and the verdict counts. Below, each folded under a heading: a
sentence per result on whether it agrees with the paper, at the level of
realizations (the independent unit) and, labelled optimistic, of slices (as the
paper), every table beside the paper's values, the realization-level tests and
why they are weaker (the floors 1/C(2m, m) and 2^-m of m realizations per
model), the figures, the parameters and the run's timing. How to read it:
docs/outputs.md.
"""

import html
import json
import math
from pathlib import Path

from .._io import atomic_path
from .._outputs import CSS as _CSS
from .._outputs import SCRIPT as _SCRIPT
from .._outputs import cell_html as _fmt
from .._outputs import details as _details
from .._outputs import figure_html as _figure_html
from .._outputs import scroll as _scroll
from .._outputs import table_html as _table_html
from ..stats import registry
from . import paper
from .paper import pretty_model


def _paper_text(row):
    return html.escape(paper.paper_value_text(row)) or "&ndash;"


def _css(verdict):
    """The CSS class of a verdict of :mod:`bullseye.study.paper` ("no verdict" -> noverdict)."""
    return verdict.replace(" ", "")


def _wilcoxon_html(rows):
    columns = ("table", "test", "unit", "comparison", "phi", "P", "floor", "P (t-test)")
    columns += ("verdict", "paper", "n_a", "n_b")
    head = "".join(f"<th>{c}</th>" for c in columns)
    body = []
    for row, (verdict, _) in zip(rows, paper.agreements(rows), strict=True):
        body.append(
            "<tr>"
            f"<td>{row['table']}</td><td class='text'>{row['statistic']}</td>"
            f"<td class='text'>{row['unit']}</td>"
            f"<td class='text'>{html.escape(row['comparison'])}</td><td>{_fmt(row['phi'])}</td>"
            f"<td class='{_css(verdict)}'>{_fmt(row['p_value'])}</td>"
            f"<td>{_fmt(row['p_floor'])}</td><td>{_fmt(row['p_t'])}</td>"
            f"<td class='text'>{html.escape(row['verdict'] or '')}</td>"
            f"<td>{_paper_text(row)}</td><td>{row['n_a']}</td><td>{row['n_b']}</td>"
            "</tr>"
        )
    return _scroll(f"<table><tr>{head}</tr>{''.join(body)}</table>")


def _median_cell(row):
    """A pivot cell: median +- the realization-level error, or the paper-style error at m = 1."""
    median, error = paper.median_and_error(row)
    if math.isfinite(error):
        return f"{median:.3f} &plusmn; {error:.3f}"
    return f"{median:.3f} (&plusmn; {row['median_error']:.3f} paper-style)"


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
                    row.append(f"<td>{_median_cell(r)}</td>")
                if present:
                    body.append("<tr>" + "".join(row) + "</tr>")
    return _scroll(
        f"<table><tr><th>space</th><th>paths</th><th>phi</th>{head}</tr>{''.join(body)}</table>"
    )


def _head(config):
    """The page's head, title and the opening paragraph."""
    return [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>bullseye run {html.escape(config.name)}</title>",
        f"<style>{_CSS}</style><script>{_SCRIPT}</script></head><body>",
        f"<h1>bullseye run: {html.escape(config.name)}</h1>",
        "<p>Thomas, Melott, Feldman &amp; Shandarin, <i>Quantifying the Bull's Eye "
        "Effect</i> (astro-ph/0305475), reproduced: path lengths and percolation of thin "
        "slices in real and redshift space. Omega_m is the paper's Omega_0.</p>",
    ]


def _parameters_section(config, manifest, results, runs):
    """The run's parameters: models, realizations, slices, filling factors, simulation."""
    s, st = config.simulation, config.statistics
    models = list(dict.fromkeys(results["model"].tolist()))
    params = [
        ("config hash", manifest["config_hash"][:12]),
        ("models", ", ".join(pretty_model(m) for m in models)),
        *((f"model {pretty_model(m.name)}", m.describe()) for m in config.models),
        ("realizations per model (tested)", _runs_text(runs)),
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
    return _details("Parameters", [table])


def _table_title(table, phi):
    """The heading of one table's sentences: the paper's Tables 1-3, or a study's own label."""
    titles = {
        "1": f"Table 1: void path ratio between models, redshift space, phi = {phi:g}",
        "2": "Table 2: delta_phi, redshift against real space",
        "3": "Table 3: delta_phi between models, redshift space",
    }
    return titles.get(str(table), f"Table {table}")


def _verdict_groups(wilcoxon, path_rows, phi):
    """(title, [(verdict, sentence, row)]) per group: Fig. 5, then each table of the tests.

    ``row`` is the wilcoxon.csv row judged (None for the Fig. 5 sentences, which
    use the realization-level error of the median).
    """
    groups = [
        (
            "Path-length ratios (paper Fig. 5)",
            [(v, s, None) for v, s in paper.direction_agreement(path_rows, phi)],
        )
    ]
    judged = paper.agreements(wilcoxon)
    for table in dict.fromkeys(r["table"] for r in wilcoxon):
        items = [(*j, r) for r, j in zip(wilcoxon, judged, strict=True) if r["table"] == table]
        groups.append((_table_title(table, phi), items))
    return groups


#: The realization-level outcomes, in the order the report counts them.
_OUTCOMES = ("agree", paper.UNDETERMINED, "disagree", paper.NO_VERDICT)


def _realization_level(row):
    return row is None or paper.is_realization_row(row)


def _count_text(items):
    """'A agree, U undetermined (floor F), D disagree, N no verdict' of realization-level items."""
    words = []
    for outcome in _OUTCOMES:
        chosen = [
            row for verdict, _, row in items if verdict == outcome and _realization_level(row)
        ]
        word = f"{len(chosen)} {outcome}"
        floors = sorted({row["p_floor"] for row in chosen if row is not None})
        if outcome == paper.UNDETERMINED and floors:
            word += f" (floor {', '.join(f'{f:.3g}' for f in floors)})"
        words.append(word)
    return ", ".join(words)


def _slice_count(items):
    """(agreeing, judged) slice-level items."""
    judged = [v for v, _, row in items if not _realization_level(row) and v != "neutral"]
    return judged.count("agree"), len(judged)


def _counts_html(every):
    """The verdict counts at both levels, the realization level first (the honest one)."""
    agree, judged = _slice_count(every)
    return (
        f"<p class='summary'><b>Realization level</b> (the independent unit): "
        f"<b>{_count_text(every)}</b>. <b>Slice level</b> (optimistic: slices of one box "
        f"are not independent; the paper's own unit): <b>{agree} of {judged}</b> agree.</p>"
    )


def _answer_section(groups, figures, runs):
    """The first screen: the estimate (filled in by the inference stage), the paper's Fig. 5
    and the verdict counts."""
    every = [item for _, items in groups for item in items]
    note = ""
    if min(runs.values(), default=0) <= 1:
        unpaired = paper.realizations_needed(paper.SIGNIFICANCE)
        paired = paper.realizations_needed(paper.SIGNIFICANCE, True)
        note = (
            "With one realization per model there is no realization-level verdict: a "
            f"realization-level test's floor drops below {paper.SIGNIFICANCE:g} only from "
            f"{unpaired} realizations per model ({paired} paired). "
        )
    lead = ["<div class='lead'>"]
    if "fig5_path_ratios" in figures:
        png, _pdf, caption, _sources = figures["fig5_path_ratios"]
        lead.append(_figure_html(png, caption))
    lead += [
        "<div class='verdicts'><h3>The paper's results reproduced</h3>",
        _counts_html(every),
        f"<p>{note}Every result's sentence, and the rule, are under <i>Results against the "
        "paper</i> below.</p></div></div>",
    ]
    return [
        "<h2>What this run found</h2>",
        *_estimate_section(),
        *lead,
        DETAIL_BEGIN,
        DETAIL_END,
    ]


def _paper_section(groups, n_slices):
    """Results against the paper: the rule, then one sentence per result, a group per fold."""
    level, upper = f"{paper.SIGNIFICANCE:g}", f"{1 - paper.SIGNIFICANCE:g}"
    parts = [
        "<h2>Results against the paper, result by result</h2>",
        "<p>A test agrees when it reaches the paper's verdict at the "
        f"{paper.SIGNIFICANCE:.0%} level: P &lt; {level} where the paper finds a difference, "
        f"{level} &le; P &le; {upper} where it finds none, P &gt; {upper} where it finds one "
        "the other way. A realization-level test whose floor cannot go below "
        f"{level} is <i>undetermined</i>, never a disagreement; with one realization there is "
        "<i>no verdict</i>. Sentences marked <i>slice level</i> test every slice as the "
        "paper did (optimistic); slice-level paired tests, which the paper does not give, "
        "are shown in grey and not counted. The Fig. 5 sentences use the realization-level "
        "error of the median."
        + (
            f" This run has {n_slices} slices per model and space against the paper's "
            f"{paper.PAPER_SLICES}, so the paper's P &lt; 1e-7 results need not all be reached "
            "here."
            if n_slices < paper.PAPER_SLICES
            else ""
        )
        + "</p>",
    ]
    for title, items in groups:
        agree, judged = _slice_count(items)
        counts = f"realization level: {_count_text(items)}"
        if judged:
            counts += f"; slice level (optimistic): {agree} of {judged} agree"
        sentences = ["<ul>"]
        for verdict, sentence, _ in items:
            sentences.append(f"<li class='{_css(verdict)}'>{html.escape(sentence)}</li>")
        sentences.append("</ul>")
        summary = f"{html.escape(title)} <span class='neutral'>({html.escape(counts)})</span>"
        parts += _details(summary, sentences)
    return parts


def _tests_section(wilcoxon, phi):
    """Tests between ensembles: every P value beside the paper's."""
    return _details(
        "Tests between ensembles (paper Tables 1&ndash;3)",
        [
            f"<p>Table 1 compares the void path ratio (line of sight / transverse mean path) "
            f"in redshift space at phi = {phi}; Tables 2 and 3 compare delta_phi = phi_L "
            "&minus; phi_T. P is the one-sided probability that A is <i>not</i> greater than "
            "B; K-S is two-sided. Rows of unit <i>slices</i> test every slice as the paper did "
            "(Wilcoxon rank-sum; the paired signed-rank test where both samples are the same "
            "planes of the same particles): optimistic. The row of unit <i>realizations</i> "
            "tests each run's median (rank_sum_realizations; sign_flip_realizations where "
            "paired, with the paired t-test beside it), with its floor and verdict. "
            "&lsquo;paper&rsquo; is the published value (&lt; 1e-7 where the paper says only "
            "&ldquo;vanishingly small&rdquo;).</p>",
            _wilcoxon_html(wilcoxon),
        ],
    )


def _realization_floors(runs):
    """A sentence on this run's realizations and the floors they give."""
    counts = sorted(set(runs.values())) or [0]
    m = min(counts)
    if m <= 1:
        return (
            f"This run has {_runs_text(runs)} per model: with one realization there is no "
            "realization-level error and no verdict; only the slice-level P values (optimistic) "
            "stand."
        )
    return (
        f"This run has {_runs_text(runs)} per model, so its floors are "
        f"{paper.rank_test_floor(m):.3g} unpaired and {paper.sign_flip_floor(m):.3g} paired."
    )


def _correlation_section(wilcoxon, runs):
    """Realization-level tests: why they are weaker, and how many realizations they need."""
    m = paper.PAPER_REALIZATIONS
    parts = [
        "<p>The slices of one box are not independent: neighbouring slices share structures, "
        "and the three lines of sight of one run share its particles. The independent unit is "
        "the realization (one run), so the paper's P values, which treat every slice as "
        "independent, are optimistic. Each sample is summarised by the median of each "
        "realization over all its slices. Unpaired comparisons use an exact rank-sum test over "
        "those medians, whose P cannot go below 1/C(2m, m) for m realizations a side; paired "
        "ones (a tagged subset and its run, redshift and real space of one run, models with "
        "shared seeds) use an exact sign-flip test over the m per-realization differences, "
        f"floor 2^-m, with a paired t-test beside it. {_realization_floors(runs)} The paper's "
        f"{m} realizations give floors {paper.rank_test_floor(m):.3g} and "
        f"{paper.sign_flip_floor(m):.3g}: no realization-level test of its design reaches "
        f"P &lt; {paper.SIGNIFICANCE:g}, so its results are undetermined there, not "
        "contradicted.</p>"
    ]
    slices = [r for r in wilcoxon if not paper.is_realization_row(r) and r["statistic"] != "ks"]
    tested = [r for r in wilcoxon if paper.is_realization_row(r) and math.isfinite(r["p_value"])]
    if tested:
        level = paper.SIGNIFICANCE
        by_slices = sum(math.isfinite(r["p_value"]) and r["p_value"] < level for r in slices)
        by_runs = sum(r["p_value"] < level for r in tested)
        at_floor = sum(r["p_value"] <= r["p_floor"] * (1 + 1e-9) for r in tested)
        parts.append(
            f"<p>In this run {by_slices} of {len(slices)} one-sided slice-level tests are "
            f"significant at {level:.0%}, and {by_runs} of {len(tested)} realization-level "
            f"tests; {at_floor} of the realization-level P values sit at their floor, where "
            "more realizations would be needed to go further.</p>"
        )
    needs = []
    for p in (paper.SIGNIFICANCE, 0.01, 1e-3, paper.VANISHING_BOUND):
        unpaired, paired = paper.realizations_needed(p), paper.realizations_needed(p, True)
        needs.append(
            {
                "significance": p,
                "unpaired: realizations per model": unpaired,
                "floor 1/C(2m, m)": paper.rank_test_floor(unpaired),
                "paired: realizations": paired,
                "floor 2^-m": paper.sign_flip_floor(paired),
            }
        )
    parts.append("<p>Realizations per model a realization-level test needs:</p>")
    parts.append(_table_html(tuple(needs[0]), needs))
    return _details("Realization-level tests: why they are weaker, what they need", parts)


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
        body = []
        if name == "path_ratio_medians":
            phis = [p for p in (0.05, phi, 0.15, 0.3) if any(r["phi"] == p for r in rows)]
            body.append(
                f"<p>{html.escape(caption)}: median over slices &plusmn; the half-width of its "
                "realization-level 68% interval (bootstrap over realizations for m &ge; 5; "
                "Student t on s/sqrt(m) for 2 &le; m &lt; 5; with one realization none, and "
                "the paper-style 68% interval over sqrt(n) instead, labelled as such), at "
                "selected filling factors; every filling factor, "
                "the 68% intervals of single slices, the paper's error and the slice counts are "
                "in <code>tables/path_ratio_medians.csv</code>. 1 means no preferred "
                "direction.</p>"
            )
            body.append(_path_pivot_html(rows, phis))
        else:
            body.append(f"<p>{html.escape(caption)}</p>")
            body.append(_table_html(columns, rows, text_columns=("space", "model", "kind")))
        parts += _details(html.escape(title), body)
    return parts


def _bias_section(study):
    """The bias-sensitivity verdict of the run's own setting (docs/bias.md), if it has one."""
    if not study:
        return []
    parts = [
        "<p>The shift of the median void ratio at phi = 0.1, tagged minus unbiased particles of "
        "the same runs, carried to the paper's b = 1.8 and turned into an Omega_m shift by this "
        "run's high-minus-low slope. The paper's claim holds if |Delta Omega_m| + 2 sigma &lt; "
        "0.1, fails if |Delta Omega_m| - 2 sigma &gt; 0.1, and is otherwise undetermined; "
        "errors come from the realizations. Every shift is in "
        "<code>tables/bias_sensitivity.csv</code>.</p>",
    ]
    slicings = {(v["smoothing_fraction"], v["thickness_cells"]) for v in study["verdicts"]}
    for row, sentence in zip(study["verdicts"], study["sentences"], strict=True):
        if row["scope"] == "slicing" and len(slicings) < 2:
            continue  # one slicing setting: the same verdict as its kernel's
        parts.append(f"<p>{html.escape(sentence)}</p>")
    pngs = [p for p in study["figures"] if str(p).endswith(".png")]
    caption = "Median void and structure path ratios against phi, per tagging variant"
    parts += [_figure_html(png, caption) for png in pngs]
    return _details("Does bias change the answer? (docs/bias.md)", parts)


#: Markers of the estimator's section, which ``bullseye estimate`` fills in later
#: (:func:`bullseye.inference.report.insert_estimate_section`): its headline at the top,
#: its folded detail below the first screen.
ESTIMATE_BEGIN, ESTIMATE_END = "<!-- estimate:begin -->", "<!-- estimate:end -->"
DETAIL_BEGIN, DETAIL_END = "<!-- estimate-detail:begin -->", "<!-- estimate-detail:end -->"


def _estimate_section():
    """Placeholder of the Omega_m estimate (the inference stage comes after the study)."""
    return [
        ESTIMATE_BEGIN,
        "<p>Estimate of f, f sigma8 and Omega_m: not made yet; <code>bullseye estimate "
        "RUN_DIR</code> fills this section (docs/estimate.md).</p>",
        ESTIMATE_END,
    ]


def _figures_section(figures):
    """Every figure but Fig. 5 (at the top), embedded."""
    parts = []
    for name, (png, _pdf, caption, _sources) in figures.items():
        if name != "fig5_path_ratios":
            parts.append(_figure_html(png, caption))
    return _details("Figures (paper Figs. 2&ndash;4, delta_phi; Fig. 5 is at the top)", parts)


def _made_seconds(manifest):
    """stage -> seconds its tasks took when they were made, from the task records.

    A rerun skips finished tasks, so its own stage times are near zero; the records keep
    each task's time from the run that made it (an output of several files, one task,
    counts once)."""
    tasks = {}
    for record in manifest.get("outputs", {}).values():
        if "task" in record and record.get("seconds") is not None:  # a user's file: none
            tasks[record["task"]] = record["seconds"]
    made = {}
    for task, seconds in tasks.items():
        stage = task.split("/")[0]
        made[stage] = made.get(stage, 0.0) + float(seconds)
    return made


def _timing_section(manifest):
    """Stage times of this run and of the run that made each task, memory and versions."""
    made = _made_seconds(manifest)
    stage_rows = [
        {
            "stage": name,
            # a stage with nothing to redo took no time worth a zero in the table
            "seconds, this run": info.get("seconds") if info.get("ran", 1) else None,
            "tasks run": info.get("ran", ""),
            "of": info.get("tasks", ""),
            "seconds when made": round(made[name], 2) if name in made else None,
        }
        for name, info in manifest["stages"].items()
    ]
    columns = ("stage", "seconds, this run", "tasks run", "of", "seconds when made")
    peak = manifest.get("peak_rss_mib", {})
    versions = json.dumps(manifest["versions"], sort_keys=True)
    parts = [
        _table_html(columns, stage_rows, text_columns=("stage",)),
        f"<p>Wall time {manifest.get('wall_seconds', 0):.1f} s on "
        f"{html.escape(manifest['executor'])}"
        f" ({manifest['cpu_count']} cores); peak memory {peak.get('this_process', 0):.0f} MiB in "
        f"this process, {peak.get('largest_task_process', 0):.0f} MiB in the largest process "
        "that ran a task. Started "
        f"{manifest['started']}, finished {manifest.get('finished', '')}. A rerun skips finished "
        "tasks: its own stage times count only the work it did, and <i>seconds when made</i> "
        "sums each task's time in the run that made it (its record).</p>",
        f"<p>Versions: <code>{html.escape(versions)}</code></p>",
    ]
    return _details("Timing", parts)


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
    runs = _realizations_per_model(results)
    n_slices = _slices_per(results) if results["slice"].size else 0
    groups = _verdict_groups(wilcoxon, tables["path_ratio_medians"][1], phi)
    parts = [
        *_head(config),
        *_answer_section(groups, collected["figures"], runs),
        *_paper_section(groups, n_slices),
        "<h2>The detail</h2>",
        *_tests_section(wilcoxon, phi),
        *_correlation_section(wilcoxon, runs),
        *_bias_section(collected.get("bias_study")),
        *_tables_section(tables, phi),
        *_figures_section(collected["figures"]),
        *_parameters_section(config, manifest, results, runs),
        *_timing_section(manifest),
        "</body></html>",
    ]
    return "\n".join(parts)


def _realizations_per_model(results):
    """model -> number of realizations in the per-slice table."""
    runs = {}
    for model, realization in zip(results["model"], results["realization"], strict=True):
        runs.setdefault(str(model), set()).add(int(realization))
    return {model: len(r) for model, r in runs.items()}


def _runs_text(runs):
    """'3 realizations', or '1-3 realizations' where the models differ."""
    counts = sorted(set(runs.values())) or [0]
    m = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    return f"m = {m} realization" + ("" if counts == [1] else "s")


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
