"""The three formats of a table file: CSV (the contract), Markdown and LaTeX.

A table is a list of row dicts and a tuple of columns (docs/outputs.md).
:func:`write_table` writes ``name``.csv, .md and .tex, each atomically; the
CSV's floats round-trip exactly, its empty cells are missing values and its
booleans ``true``/``false``.
"""

import csv

from .._io import atomic_path
from .._outputs import format_value as format_value  # moved there, shared with survey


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
