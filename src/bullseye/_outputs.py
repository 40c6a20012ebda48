"""Shared pieces of the written outputs of the study and the survey stages: a table cell as
text, a figure as PNG and PDF, and the parts of a self-contained HTML report (its style, the
script that counts rendered figures, tables and embedded figures).

Both ``study/report.py`` (the box pipeline's ``report.html``) and ``survey/report.py`` (the
survey's) build on these, so the two pages read alike; the data flow forbids the survey
stage to import the study's modules, hence this shared private module.
"""

import base64
import html
import math
from pathlib import Path

import numpy as np

from ._io import atomic_path


def format_value(value, digits=None):
    """A cell as text: empty for None/NaN, true/false, shortest round-trip floats.

    ``digits`` rounds floats to that many significant digits (Markdown, LaTeX, the report).
    """
    if value is None:
        return ""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, float | np.floating):
        if not math.isfinite(value):
            return ""
        return f"{value:.{digits}g}" if digits else repr(float(value))
    return str(value)


def save_figure(fig, directory, name, tight=True, dpi=150):
    """Write ``name``.png (``dpi``, default 150) and ``name``.pdf atomically; return both paths.

    The PDF carries no creation date, so the same figure gives the same bytes.
    ``tight=False`` keeps the figure's own size instead of cropping it to its artists
    (a figure already laid out with ``tight_layout`` loses little, and each save then
    draws once instead of twice).
    """
    import matplotlib.pyplot as plt

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext, extra in (("png", {"dpi": dpi}), ("pdf", {"metadata": {"CreationDate": None}})):
        path = directory / f"{name}.{ext}"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=ext, bbox_inches="tight" if tight else None, **extra)
        paths.append(path)
    plt.close(fig)
    return paths


#: The reports' style sheet. Every table sits in its own scrolling box (``.scroll``), so a
#: wide one scrolls there and never widens the page; long code (paths, versions) wraps.
CSS = """
body { font-family: sans-serif; max-width: 80em; margin: 1em auto; padding: 0 1em;
       color: #222; line-height: 1.4; }
h1 { font-size: 1.5em; margin: 0.3em 0; } h2 { font-size: 1.25em; margin: 0.8em 0 0.4em; }
.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; margin: 0.4em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th { background: #eee; } td.text { text-align: left; }
.summary { font-size: 1.05em; }
.agree { color: #0a6b0a; } .disagree { color: #a00; } .neutral { color: #555; }
.undetermined { color: #8a5a00; } .noverdict { color: #555; font-style: italic; }
figure { margin: 1em 0; } img { max-width: 100%; height: auto; }
figure img { border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
code { background: #f4f4f4; padding: 0 0.2em; overflow-wrap: anywhere; }
details { margin: 0.5em 0; border-top: 1px solid #ddd; padding-top: 0.3em; }
summary { cursor: pointer; font-weight: bold; font-size: 1.1em; }
.lead { display: grid; grid-template-columns: minmax(0, 5fr) minmax(0, 2fr); gap: 0 1.5em; }
.lead figure { margin: 0.3em 0; } .lead figure img { max-height: 46vh; }
.lead h3 { margin-top: 0.3em; }
@media (max-width: 50em) { .lead { grid-template-columns: minmax(0, 1fr); } }
table.estimate td { white-space: nowrap; }
.true { color: #555; }
"""

#: Counts the figures that decoded, so a headless browser's DOM shows they rendered.
SCRIPT = """
window.addEventListener("load", function () {
  var imgs = document.querySelectorAll("img"), ok = 0;
  for (var i = 0; i < imgs.length; i++) { if (imgs[i].naturalWidth > 0) ok++; }
  document.body.setAttribute("data-figures-rendered", ok + "/" + imgs.length);
});
"""


def cell_html(value, digits=3):
    """A number as report text (``digits`` significant digits), a dash when missing."""
    text = format_value(value, digits)
    return text if text else "&ndash;"


def table_html(columns, rows, text_columns=()):
    """An HTML table of row dicts: text cells left-aligned and escaped, numbers rounded."""
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns)
    body = []
    for row in rows:
        cells = []
        for c in columns:
            value = row[c]
            if c in text_columns or isinstance(value, str):
                cells.append(f'<td class="text">{html.escape(str(value))}</td>')
            else:
                cells.append(f"<td>{cell_html(value)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return scroll(f"<table><tr>{head}</tr>{''.join(body)}</table>")


def scroll(table):
    """A table in its own horizontally scrolling box (a wide one does not widen the page)."""
    return f"<div class='scroll'>{table}</div>"


def details(summary, parts, open_=False):
    """Report parts folded under a heading the reader can open (``summary`` is HTML)."""
    return [
        f"<details{' open' if open_ else ''}><summary>{summary}</summary>",
        *parts,
        "</details>",
    ]


def figure_html(png, caption):
    """A PNG file embedded as base64 (the page stays self-contained) with its caption."""
    data = base64.b64encode(Path(png).read_bytes()).decode()
    return (
        f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )
