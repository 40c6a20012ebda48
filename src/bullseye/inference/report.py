"""The estimator's section of ``report.html`` (docs/estimate.md).

The study writes the report with an empty, marked section
(:data:`bullseye.study.report.ESTIMATE_BEGIN` ... ``ESTIMATE_END``); ``bullseye estimate``
of a run directory, and ``bullseye run`` once its study is done, replace it with the
estimate's table and figures, or with the one line saying why the calibration does not
apply to this run.
"""

import html
from pathlib import Path

from .._io import atomic_path
from ..study.report import ESTIMATE_BEGIN, ESTIMATE_END
from .estimate import SET_DESCRIPTIONS

_TITLE = "<h2>Omega_0 from the Bull's Eye (docs/estimate.md)</h2>"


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


def estimate_html(result, run_dir, calibration_path, precision=None):
    """The section of an :class:`~bullseye.inference.estimate.Estimate` (with the
    calibration's ``precision`` table when given)."""
    head = (
        "<p>Posterior medians with 68% and 95% intervals (equal-tailed), flat priors over the "
        f"calibration's range, from <code>{html.escape(str(calibration_path))}</code>; each "
        "model's boxes analysed together. f is the linear growth rate at a = 1, Omega_m "
        "assumes the calibration's background. Table: "
        f"<code>{html.escape(_relative(result.output, run_dir))}</code>.</p>"
    )
    rows = [
        "<table><tr><th>data</th><th>statistics</th><th>boxes</th><th>f</th>"
        "<th>f sigma8</th><th>Omega_m</th><th>b</th></tr>"
    ]
    for r in result.rows:
        label = r["statistics"] + (" (b known)" if r["b_known"] else "")
        title = html.escape(SET_DESCRIPTIONS.get(r["statistics"], ""))
        cells = "".join(f"<td>{_interval(r, q)}</td>" for q in ("f", "f_sigma8", "omega_m", "b"))
        rows.append(
            f"<tr><td>{html.escape(r['data'])}</td><td title='{title}'>{html.escape(label)}</td>"
            f"<td>{r['n_boxes']}</td>{cells}</tr>"
        )
    rows.append("</table>")
    rows += [f"<p>Not estimated: {html.escape(line)}</p>" for line in result.refused]
    figures = [
        f"<figure><img src='{html.escape(_relative(p, run_dir))}' style='max-width:100%'></figure>"
        for p in result.figures
        if str(p).endswith(".png")
    ]
    return "\n".join([_TITLE, head, *rows, *figures, precision_html(precision)])


def precision_html(precision):
    """The calibration's precision table and its answer: what the Bull's Eye adds to P2/P0
    (docs/estimate.md, "Precision"); empty for a calibration made without it."""
    if not precision:
        return ""
    rows = [
        "<h3>What this calibration can deliver</h3>",
        "<p>Half widths of the 68% intervals from noiseless data at the fiducial point, the "
        "covariance of one calibration box scaled to the volume, the emulator's error (and "
        "the anchored level's) kept: it does not shrink with volume.</p>",
        "<table><tr><th>volume</th><th>statistics</th><th>sigma(f sigma8)</th>"
        "<th>sigma(f)</th><th>sigma(Omega_m)</th></tr>",
    ]
    for r in precision["rows"]:
        label = r["statistics"] + (" (b known)" if r["b_known"] else "")
        cells = "".join(f"<td>{r[f'sigma_{q}']:.3g}</td>" for q in ("f_sigma8", "f", "omega_m"))
        rows.append(
            f"<tr><td>{html.escape(r['volume'])}</td><td>{html.escape(label)}</td>{cells}</tr>"
        )
    rows.append("</table>")
    rows += [f"<p>{html.escape(line)}</p>" for line in precision["answer"]]
    return "\n".join(rows)


def refusal_html(message):
    """The section when the calibration does not apply (the one-line reason)."""
    return f"{_TITLE}\n<p>Not estimated: {html.escape(message)}</p>"


def insert_estimate_section(report_path, section):
    """Replace the marked section of ``report.html`` (atomic); False if it has none."""
    report_path = Path(report_path)
    if not report_path.exists():
        return False
    text = report_path.read_text()
    begin, end = text.find(ESTIMATE_BEGIN), text.find(ESTIMATE_END)
    if begin < 0 or end < begin:
        return False
    new = text[: begin + len(ESTIMATE_BEGIN)] + "\n" + section + "\n" + text[end:]
    with atomic_path(report_path) as tmp:
        Path(tmp).write_text(new)
    return True


def estimate_into_report(run_dir, calibration=None, executor=None):
    """Estimate a finished run with a calibration and put the result into its report.

    A calibration that does not apply to the run (another box side, say) is not an
    error of the run: the section then says why, in one line. Returns that line, or None
    when the estimate was made.
    """
    from .._errors import BullseyeError
    from .calibrate import default_calibration_path
    from .estimate import estimate

    run_dir = Path(run_dir)
    calibration = Path(calibration or default_calibration_path())
    try:
        result = estimate(run_dir, calibration=calibration, executor=executor)
    except BullseyeError as exc:
        insert_estimate_section(run_dir / "report.html", refusal_html(str(exc)))
        return str(exc)
    from .calibration import read_calibration

    precision = read_calibration(calibration).precision
    section = estimate_html(result, run_dir, calibration, precision)
    insert_estimate_section(run_dir / "report.html", section)
    return None
