"""The survey's report.html: self-contained, its tables present exactly when their columns
are, written atomically."""

import numpy as np
import pytest

from bullseye._outputs import save_figure
from bullseye.survey.figures import ratio_curve_figure, ratio_medians
from bullseye.survey.report import PERCOLATION_COLUMNS, write_survey_report


def _rows(percolation=False, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for slab in range(6):
        for phi in (0.1, 0.2):
            row = {"slab": slab, "smoothing_mpch": 3.0, "filling_factor": phi}
            row.update(void_ratio=1 + 0.1 * rng.normal(), structure_ratio=1 + 0.1 * rng.normal())
            if percolation:
                row.update(
                    {c: float(slab % 2) if "spans" in c else 0.4 for c in PERCOLATION_COLUMNS}
                )
            rows.append(row)
    return rows


def test_ratio_medians_are_the_medians_over_slabs():
    rows = _rows()
    medians = ratio_medians(rows, "redshift", median_error=lambda v: 0.01)
    assert len(medians) == 4 and {m["n_slabs"] for m in medians} == {6}
    first = next(m for m in medians if (m["kind"], m["filling_factor"]) == ("void", 0.1))
    values = [r["void_ratio"] for r in rows if r["filling_factor"] == 0.1]
    assert first["median"] == np.median(values) and first["error"] == 0.01
    # the spread of single slabs, renamed from lo68 / hi68: survey_ensemble.csv's lo68 / hi68
    # are an interval of the median (median -+ error), and one name means one thing
    assert (first["slab_p16"], first["slab_p84"]) == tuple(np.percentile(values, [16, 84]))
    assert not {"lo68", "hi68"} & set(first)
    assert ratio_medians(rows, "double") == []  # no double-ratio columns without a null


@pytest.mark.parametrize("percolation", [False, True])
def test_report_is_self_contained_with_the_tables_it_has(tmp_path, percolation):
    rows, null_rows = _rows(percolation), _rows(percolation, seed=1)
    for row, real in zip(rows, null_rows, strict=True):
        row["void_double_ratio"] = row["void_ratio"] / real["void_ratio"]
    medians = ratio_medians(rows) + ratio_medians(null_rows, "real")
    png, pdf = save_figure(ratio_curve_figure(medians), tmp_path, "ratio_curves")
    figures = {"ratio_curves": (png, pdf, "the curves")}
    ensemble = [{"comparison": "redshift vs null", "P": 0.01}] if percolation else None
    provenance = {"command": "bullseye survey", "footprint": {"ra_min": 150.0}}
    if percolation:  # a replicated mock's warning is shown above the table
        provenance["catalogue provenance"] = {"replication_warning": "structure repeats"}
    path = write_survey_report(
        tmp_path / "report.html", provenance, figures, rows, null_rows, ensemble
    )
    page = path.read_text()
    assert page.count("data:image/png;base64,") == 1 and 'src="ratio_curves' not in page
    assert "bullseye survey" in page and "&quot;ra_min&quot;: 150.0" in page
    assert ("Percolation across the wedge (real-space null)" in page) == percolation
    assert ("Tests between ensembles" in page) == percolation
    assert ("Warning: structure repeats." in page) == percolation
    assert page.count('<td class="text">double</td>') == 2  # void paths, two phis
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "ratio_curves.pdf",
        "ratio_curves.png",
        "report.html",
    ]


def test_report_labels_a_randoms_null_null_and_scrolls_its_percolation_table(tmp_path):
    rows, null_rows = _rows(True), _rows(True, seed=1)
    for row, real in zip(rows, null_rows, strict=True):
        row["void_double_ratio"] = row["void_ratio"] / real["void_ratio"]
    figures = {}
    page = write_survey_report(
        tmp_path / "report.html", {}, figures, rows, null_rows, null_space="null"
    ).read_text()
    assert "(real-space null)" not in page and '<td class="text">real</td>' not in page
    assert "Percolation across the wedge (null (same footprint))" in page
    assert '<td class="text">null</td>' in page
    # the wide percolation table scrolls in its own box
    box = page.index("<div style='overflow-x: auto")
    assert box < page.index("<table", box) < page.index("</div>", box)
    header = page[page.index("<h2>Median path ratios</h2>") :]
    header = header[header.index("<table") : header.index("</tr>")]
    assert "<th>slab_p16</th>" in header and "lo68" not in header
    # a real-space null keeps its name
    page = write_survey_report(tmp_path / "r.html", {}, figures, rows, null_rows).read_text()
    assert "Percolation across the wedge (real-space null)" in page
