import re
import shutil
import subprocess

import pytest
from test_figures import inputs
from test_tables import _register_test_statistics, stats, synthetic_results  # noqa: F401 (fixture)

from bullseye.study import config as cfg
from bullseye.study import figures, paper, report, tables


def collected(tmp_path, realizations=2):
    from bullseye.stats import registry

    results = synthetic_results(realizations=realizations)
    results.update(registry.derive(results))  # as pipeline.slice_results does
    specs = {
        "wilcoxon": (tables.WILCOXON_COLUMNS, tables.paper_tests(results, 0.1), "Tests"),
        "path_ratio_medians": (
            tables.PATH_RATIO_COLUMNS,
            tables.path_ratio_medians(results),
            "Medians",
        ),
        "percolation": (tables.percolation_columns(), tables.percolation(results), "Percolation"),
    }
    slice_files, point_files = inputs(tmp_path)
    made = figures.make_figures(
        tmp_path / "figures", results, specs["path_ratio_medians"][1], slice_files, point_files
    )
    return {"results": results, "tables": specs, "figures": made, "outputs": {}}


MANIFEST = {
    "config_hash": "0123456789abcdef" * 4,
    "executor": "this process",
    "cpu_count": 2,
    "stages": {"simulate": {"seconds": 1.5, "tasks": 2, "ran": 2}},
    "wall_seconds": 3.0,
    "peak_rss_mib": {"this_process": 200.0, "largest_child": 0.0, "largest_task_process": 180.0},
    "started": "2026-01-01T00:00:00+00:00",
    "finished": "2026-01-01T00:00:03+00:00",
    "versions": {"bullseye": "0.1.0"},
}


def chromium():
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("Debian's chromium is not installed (.ci/run installs it)")
    return exe


@pytest.mark.usefixtures("stats")
def test_report_renders_in_headless_chromium(tmp_path):
    config = cfg.preset("tiny")
    data = collected(tmp_path)
    path = report.write_report(tmp_path / "report.html", config, MANIFEST, data)
    text = path.read_text()
    assert 'src="http' not in text and "<link" not in text  # self-contained
    assert text.count("data:image/png;base64,") == 5
    assert "1/C(2m, m)" in text and "2^-m" in text and "0.05" in text
    assert "boxes" not in text and "blocks" not in text
    exe = chromium()
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
    ]
    dom = subprocess.run(
        [exe, *flags, "--dump-dom", path.as_uri()], capture_output=True, text=True, timeout=120
    ).stdout
    # The page's own script counts figures that decoded (naturalWidth > 0) after load.
    assert 'data-figures-rendered="5/5"' in dom, dom[:500]
    assert dom.count("<table") >= 5 and "Tests between ensembles" in dom
    assert len(re.findall(r"<li class=\"agree\">", dom)) >= 3
    shot = tmp_path / "shot.png"
    subprocess.run(
        [exe, *flags, f"--screenshot={shot}", "--window-size=1200,2000", path.as_uri()],
        capture_output=True,
        timeout=120,
    )
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _summary(text):
    return re.search(r"<p class='summary'>(.*?)</p>", text).group(1)


@pytest.mark.usefixtures("stats")
def test_summary_counts_and_direction_sentences_are_computed(tmp_path):
    data = collected(tmp_path, realizations=3)
    text = report.render(cfg.preset("tiny"), MANIFEST, data)
    items = re.findall(r"<li class='(\w+)'>([^<]*)</li>", text)
    slices = [css for css, s in items if "slice level" in s]
    runs = [css for css, s in items if "slice level" not in s]
    # Slice level: the paper's verdicts, counted apart and labelled optimistic.
    agree = slices.count("agree")
    assert agree + slices.count("disagree") > 0
    summary = _summary(text)
    assert f"<b>{agree} of {agree + slices.count('disagree')}</b>" in summary
    assert "optimistic" in summary
    # Realization level: 3 realizations a side, floors 0.05 and 0.125: every paper result of
    # the tables is undetermined, never a disagreement; Fig. 5 is judged in realization errors.
    counts = {css: runs.count(css) for css in ("agree", "undetermined", "disagree", "noverdict")}
    assert counts["undetermined"] == 3 + 3 + 3 and counts["noverdict"] == 0
    assert (
        f"{counts['agree']} agree, {counts['undetermined']} undetermined (floor 0.05, 0.125), "
        f"{counts['disagree']} disagree, 0 no verdict" in summary
    )
    assert "realizations per model" in text and "m = 3 realizations" in text
    # Changing the numbers changes the verdict: a redshift-space void ratio of exactly 1 at
    # the lowest meaningful filling factor no longer shows the paper's longer voids.
    rows = data["tables"]["path_ratio_medians"][1]
    low = min(r["phi"] for r in rows if r["phi"] > 0.03)
    flat = [
        {**r, "median": 1.0}
        if (r["space"], r["kind"], r["phi"]) == ("redshift", "void", low)
        else r
        for r in rows
    ]
    sentences = paper.direction_agreement(flat, 0.1)
    redshift = [(css, s) for css, s in sentences if "redshift space" in s]
    assert redshift and all(css == "disagree" for css, _ in redshift)
    assert all(f"phi = {low:g}" in s and "0.0 errors" in s for _, s in redshift)


@pytest.mark.usefixtures("stats")
def test_a_registered_statistic_is_reported(tmp_path, monkeypatch):
    _register_test_statistics(monkeypatch)
    data = collected(tmp_path)
    text = report.render(cfg.preset("tiny"), MANIFEST, data)
    # Its medians in the pivot, its percolation-table columns, its figure.
    assert "<td class='text'>void_difference</td>" in text
    assert "<th>median_spanning_mean</th>" in text and "<th>n_slices_spanning_mean</th>" in text
    assert text.count("data:image/png;base64,") == 6
    assert "spanning_mean per slice" in text


@pytest.mark.usefixtures("stats")
def test_one_realization_renders_with_no_verdict(tmp_path):
    data = collected(tmp_path, realizations=1)
    text = report.render(cfg.preset("tiny"), MANIFEST, data)
    summary = _summary(text)
    # Nothing is judged at the realization level: every realization row and every Fig. 5
    # sentence has no verdict (9 comparisons of Tables 1-3 and 6 model-space medians).
    assert "0 agree, 0 undetermined, 0 disagree, 15 no verdict" in summary
    assert text.count("<li class='noverdict'>") == 15
    assert "no verdict (one realization)" in text
    assert "no realization-level error and no verdict" in text
    assert "paper-style" in text  # the pivot's errors, labelled
    # The slice level still stands, labelled optimistic.
    assert re.search(r"<b>\d+ of \d+</b> agree", summary)
