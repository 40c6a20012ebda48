"""The estimator's section of ``report.html`` (docs/estimate.md).

The study writes the report with an empty, marked section
(:data:`bullseye.study.report.ESTIMATE_BEGIN` ... ``ESTIMATE_END``); ``bullseye estimate``
of a run directory, and ``bullseye run`` once its study is done, replace it with the
estimate's table and figures, or with the one line saying why the calibration does not
apply to this run.
"""

import html
import json
import math
from importlib import resources
from pathlib import Path

from .._errors import BullseyeError
from .._io import atomic_path
from .._outputs import details, figure_html, scroll
from ..study.report import DETAIL_BEGIN, DETAIL_END, ESTIMATE_BEGIN, ESTIMATE_END
from .statistic_sets import SET_DESCRIPTIONS

_TITLE = "<h3>f, f sigma8 and Omega_m from the Bull's Eye (docs/estimate.md)</h3>"
#: Between the section's headline (the first screen) and its detail (folded, lower down).
DETAIL_SPLIT = "<!-- estimate:detail -->"
#: The statistic set of the headline row, in order of preference: every statistic jointly,
#: which passes the held-out validation (docs/estimate.md), then the Bull's Eye alone.
HEADLINE_SETS = ("joint", "bullseye", "paths")
#: The headline quantities and their names on the page.
_SHOWN = (("f", "f"), ("f_sigma8", "f sigma8"), ("omega_m", "Omega_m"))
_NAMES = {"omega_m": "Omega_m", "sigma8": "sigma8", "b": "b"}
_SIDES = {"low": "lower", "high": "upper"}


def _relative(path, run_dir):
    try:
        return str(Path(path).resolve().relative_to(Path(run_dir).resolve()))
    except ValueError:
        return str(path)


def _interval(row, q):
    return (
        f"{row[q + '_median']:.3f} [{row[q + '_lo68']:.3f}, {row[q + '_hi68']:.3f}] "
        f"[{row[q + '_lo95']:.3f}, {row[q + '_hi95']:.3f}]"
    )


def _truth(row, q):
    value = row.get(f"truth_{q}")
    return value if value is not None and math.isfinite(value) else None


def headline_rows(rows):
    """Per data set, its headline row: the first of :data:`HEADLINE_SETS` it has (b free)."""
    out = {}
    for statistic_set in reversed(HEADLINE_SETS):
        for r in rows:
            if r["statistics"] == statistic_set and not r["b_known"]:
                out[r["data"]] = r
    return [out[d] for d in dict.fromkeys(r["data"] for r in rows) if d in out]


def _flags(text):
    """``"omega_m high; b low"`` -> [("Omega_m", "upper"), ...]."""
    pairs = [item.split() for item in (text or "").split("; ") if item]
    return [(_NAMES.get(name, name), _SIDES.get(side, side)) for name, side in pairs]


def _listed(pairs):
    return ", ".join(f"{name} ({side})" for name, side in pairs)


def flag_sentence(row):
    """One sentence on a headline row: its truth against its 68% intervals, and where the
    truth or the posterior sits on an edge of the prior (the calibration's range)."""
    words = []
    known = [(q, label) for q, label in _SHOWN if _truth(row, q) is not None]
    outside = [
        label for q, label in known if not row[q + "_lo68"] <= _truth(row, q) <= row[q + "_hi68"]
    ]
    if known:
        words.append(
            "the truth lies inside its 68% intervals"
            if not outside
            else f"the truth lies outside the 68% intervals of {', '.join(outside)}"
        )
    truth = _flags(row.get("truth_at_prior_edge"))
    beyond = [name for name, side in truth if side == "outside"]
    on_edge = [(name, side) for name, side in truth if side != "outside"]
    if on_edge:
        words.append(f"true {_listed(on_edge)} on the prior's edge")
    if beyond:
        words.append(f"true {', '.join(beyond)} outside the prior")
    piled = _flags(row.get("posterior_at_prior_edge"))
    if piled:
        words.append(f"posterior piled up at the edge in {_listed(piled)}")
    if not words:
        return ""
    return f"{row['data']}: " + "; ".join(words) + "."


def _headline_table(rows):
    head = "<tr><th>model</th><th>statistics</th>" + "".join(
        f"<th>{label} (68%)</th><th class='true'>true</th>" for _, label in _SHOWN
    )
    body = [head + "</tr>"]
    for r in rows:
        cells = []
        for q, _ in _SHOWN:
            truth = _truth(r, q)
            cells.append(
                f"<td>{r[q + '_median']:.3f} [{r[q + '_lo68']:.3f}, {r[q + '_hi68']:.3f}]</td>"
                f"<td class='true'>{'&ndash;' if truth is None else f'{truth:.3f}'}</td>"
            )
        title = html.escape(SET_DESCRIPTIONS.get(r["statistics"], ""))
        body.append(
            f"<tr><td class='text'>{html.escape(r['data'])}</td>"
            f"<td class='text' title='{title}'>{html.escape(r['statistics'])}</td>"
            f"{''.join(cells)}</tr>"
        )
    return scroll(f"<table class='estimate'>{''.join(body)}</table>")


def _every_row_table(result):
    rows = [
        "<table><tr><th>data</th><th>statistics</th><th>boxes</th><th>f</th>"
        "<th>f sigma8</th><th>Omega_m</th><th>b</th><th>posterior at prior edge</th>"
        "<th>truth at prior edge</th></tr>"
    ]
    for r in result.rows:
        label = r["statistics"] + (" (b known)" if r["b_known"] else "")
        title = html.escape(SET_DESCRIPTIONS.get(r["statistics"], ""))
        cells = "".join(f"<td>{_interval(r, q)}</td>" for q in ("f", "f_sigma8", "omega_m", "b"))
        flags = "".join(
            f"<td class='text'>{html.escape(r.get(c) or '')}</td>"
            for c in ("posterior_at_prior_edge", "truth_at_prior_edge")
        )
        rows.append(
            f"<tr><td class='text'>{html.escape(r['data'])}</td>"
            f"<td class='text' title='{title}'>{html.escape(label)}</td>"
            f"<td>{r['n_boxes']}</td>{cells}{flags}</tr>"
        )
    rows.append("</table>")
    return scroll("".join(rows))


def estimate_html(result, run_dir, calibration_path, precision=None):
    """The section of an :class:`~bullseye.inference.estimate_result.Estimate` (with the
    calibration's ``precision`` table when given): each model's headline estimate beside
    its truth and one sentence on it, then, folded, every statistic set, the figures
    (embedded) and the calibration's precision."""
    headline = headline_rows(result.rows)
    sentences = [s for s in map(flag_sentence, headline) if s]
    lead = [
        _headline_table(headline),
        "<p class='neutral'>Posterior medians [68% intervals] from the Bull's Eye and P0, P2 "
        "jointly, tracers marginalised, flat priors (docs/estimate.md); <i>true</i>: the "
        "simulated model's own value.</p>",
    ]
    if sentences:
        lead.append("<ul>" + "".join(f"<li>{html.escape(s)}</li>" for s in sentences) + "</ul>")
    lead += [f"<p>Not estimated: {html.escape(line)}</p>" for line in result.refused]
    every = [
        "<p>Posterior medians with 68% and 95% intervals (equal-tailed), flat priors over the "
        f"calibration's range, from <code>{html.escape(str(calibration_path))}</code>; each "
        "model's boxes analysed together; b is b_eff = P_tm / P_mm of the posterior's tracers. "
        "f is the linear growth rate at a = 1, Omega_m assumes a flat background. Table: "
        f"<code>{html.escape(_relative(result.output, run_dir))}</code>.</p>",
        _every_row_table(result),
    ]
    figures = [
        figure_html(p, f"{Path(p).stem.replace('_', ' ', 1)}")
        for p in result.figures
        if str(p).endswith(".png")
    ]
    parts = [
        *lead,
        DETAIL_SPLIT,
        *details("The estimate of every statistic set, with 95% intervals", every),
    ]
    if figures:
        parts += details("Posterior and calibration figures of the estimate", figures)
    if precision:
        parts += details("What this calibration can deliver", [precision_html(precision)])
    return "\n".join(parts)


def precision_html(precision):
    """The calibration's precision table and its answer: what the Bull's Eye adds to P2/P0
    (docs/estimate.md, "Precision"); empty for a calibration made without it."""
    if not precision:
        return ""
    rows = [
        "<p>Half widths of the 68% intervals from noiseless data at the fiducial point, the "
        "covariance of one calibration box scaled to the volume, the emulator's error (and "
        "the anchored level's) kept: it does not shrink with volume.</p>",
        "<div class='scroll'><table><tr><th>volume</th><th>statistics</th>"
        "<th>sigma(f sigma8)</th><th>sigma(f)</th><th>sigma(Omega_m)</th></tr>",
    ]
    for r in precision["rows"]:
        label = r["statistics"] + (" (b known)" if r["b_known"] else "")
        cells = "".join(f"<td>{r[f'sigma_{q}']:.3g}</td>" for q in ("f_sigma8", "f", "omega_m"))
        rows.append(
            f"<tr><td>{html.escape(r['volume'])}</td><td>{html.escape(label)}</td>{cells}</tr>"
        )
    rows.append("</table></div>")
    rows += [f"<p>{html.escape(line)}</p>" for line in precision["answer"]]
    if precision.get("source"):
        rows.append(f"<p>From <code>{html.escape(precision['source'])}</code>.</p>")
    rows.append(outside_html())
    return "\n".join(rows)


#: The shifts of galaxy models outside the calibration (benchmarks/galaxy_models_outside.py
#: ``--summary``; docs/estimate.md, "Validation 3"), shipped beside the camb bundle.
OUTSIDE_SHIFTS = "galaxy_outside_camb.json"


def outside_html(path=None):
    """The report's lines on galaxy models outside the calibration: each model's shift of
    f sigma8, f and Omega_m against the reference HOD per statistic set, in posterior sds
    of one box, and whether it passes |shift| <= the stated bound; empty without the file."""
    path = Path(path) if path else resources.files("bullseye") / "data" / OUTSIDE_SHIFTS
    if not path.is_file():
        return ""
    summary = json.loads(path.read_text())
    bound = summary["pass_sigma"]
    lines = [
        f"<p>Galaxy models outside the calibration ({summary['n_boxes']} boxes it never saw, "
        f"each model against the reference HOD of the same box; shifts in posterior sds of "
        f"one box, passing at |shift| &lt;= {bound}):</p>",
        "<ul>",
    ]
    for model, sets in summary["shifts"].items():
        for name, entry in sets.items():
            cells = ", ".join(
                f"{q} {entry[q]['mean_shift']:+.2f} &plusmn; {entry[q]['shift_se']:.2f}"
                for q in ("f_sigma8", "f", "omega_m")
            )
            fails = any(abs(entry[q]["mean_shift"]) > bound for q in entry)
            verdict = "fails" if fails else "passes"
            lines.append(f"<li>{html.escape(model)}, {html.escape(name)}: {cells}: {verdict}</li>")
    lines.append("</ul>")
    return "\n".join(lines)


def refusal_html(message):
    """The section when the calibration does not apply (the one-line reason)."""
    return f"{_TITLE}\n<p>Not estimated: {html.escape(message)}</p>"


def _replaced(text, begin_marker, end_marker, content):
    begin, end = text.find(begin_marker), text.find(end_marker)
    if begin < 0 or end < begin:
        return None
    return text[: begin + len(begin_marker)] + "\n" + content + "\n" + text[end:]


def insert_estimate_section(report_path, section):
    """Replace the marked section of ``report.html`` (atomic); False if it has none.

    The part of ``section`` after :data:`DETAIL_SPLIT` goes between the detail markers
    lower down; a report without them (older ones) gets it in place."""
    report_path = Path(report_path)
    if not report_path.exists():
        return False
    text = report_path.read_text()
    headline, _, detail = section.partition(DETAIL_SPLIT)
    with_detail = _replaced(text, DETAIL_BEGIN, DETAIL_END, detail)
    if with_detail is None:
        headline, with_detail = headline + detail, text
    new = _replaced(with_detail, ESTIMATE_BEGIN, ESTIMATE_END, headline)
    if new is None:
        return False
    with atomic_path(report_path) as tmp:
        Path(tmp).write_text(new)
    return True


def used_bundles(bundles, rows):
    """The bundle files the estimate's rows name, in the bundles' order."""
    named = " ".join(r["calibration"] for r in rows)
    return [p for p in bundles.values() if p.name in named]


def galaxy_precision(used, bundles):
    """The precision table of the first bundle used that has one, else of any bundle (the
    BBKS twin has only the dense families, so its reports show the camb design's, named)."""
    from .galaxy_bundle import read_bundle_header  # lazy: see estimate_section

    for path in [*used, *bundles.values()]:
        precision = read_bundle_header(path).precision
        if precision:
            return {**precision, "source": Path(path).name}
    return {}


def estimate_section(run_dir, calibration=None):
    """Estimate a finished run with the galaxy calibration: (the report's estimate section,
    the one line saying why the calibration does not apply, or None when it does).

    ``calibration`` is a bundle file (:mod:`.galaxy_bundle`; default: the shipped bundles,
    one per spectrum). The estimate's files go to ``estimate/``
    (:func:`bullseye.inference.galaxy_run.estimate_run`); the report is not touched, so
    this may run beside the study's figures (:mod:`bullseye.inference.run_estimate`).
    """
    # lazy for start-up time: the 0.8 estimate writes its section with this module and
    # never needs the galaxy estimator (scipy.stats behind it: 0.2-0.3 s)
    from .galaxy_run import bundles_for, estimate_run

    run_dir = Path(run_dir)
    try:
        bundles = bundles_for(calibration)
        result = estimate_run(run_dir, bundles)
    except BullseyeError as exc:
        return refusal_html(str(exc)), str(exc)
    used = used_bundles(bundles, result.rows)
    precision = galaxy_precision(used, bundles)
    label = ", ".join(str(p) for p in used)
    return estimate_html(result, run_dir, label, precision), None


def estimate_into_report(run_dir, calibration=None, executor=None, ahead=None):
    """Estimate a finished run with the galaxy calibration and put the result into its report.

    A calibration that does not apply to the run (another box side, say) is not an error
    of the run: the section then says why, in one line. Returns that line, or None when
    the estimate was made (:func:`estimate_section`). ``executor`` is unused (the summaries
    are the study's own). ``ahead``: the section made beside the study's figures
    (:class:`bullseye.inference.run_estimate.EstimateAhead`), waited for here; where it
    brought nothing back, the section is made here.
    """
    made = ahead.result() if ahead is not None else None
    section, refused = made if made is not None else estimate_section(run_dir, calibration)
    insert_estimate_section(Path(run_dir) / "report.html", section)
    return refused
