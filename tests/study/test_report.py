import html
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


def _flags(tmp_path):
    return [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={tmp_path / 'profile'}",
    ]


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


# --- the first screen, in a real browser (issue 24) ------------------------------------

#: Measures the laid-out page after load and posts it to the host page (below): the
#: viewport, the page's own width, any element outside the viewport's width that no
#: scrolling box of its own holds, each <img>'s source kind, and where the estimate table,
#: Fig. 5 and the verdict counts sit.
LAYOUT_PROBE = """<script>
window.addEventListener("load", function () {
  var w = window.innerWidth, wide = [];
  document.querySelectorAll("body *").forEach(function (el) {
    if (el.closest(".scroll") && !el.classList.contains("scroll")) return;
    if (el.closest("details:not([open])") && el.tagName !== "SUMMARY") return;
    var r = el.getBoundingClientRect();
    if (r.width > 0 && (r.right > w + 1 || r.left < -1)) wide.push(el.tagName + ":" + r.right);
  });
  function box(sel) {
    var el = document.querySelector(sel);
    if (!el) return null;
    var r = el.getBoundingClientRect();
    return [r.top, r.bottom];
  }
  var imgs = Array.prototype.map.call(document.images, function (i) {
    return i.getAttribute("src").slice(0, 22);
  });
  parent.postMessage(JSON.stringify({
    width: w, height: window.innerHeight, scroll_width: document.documentElement.scrollWidth,
    wide: wide, images: imgs, estimate: box("table.estimate"), fig5: box(".lead figure img"),
    counts: box(".lead .summary")
  }), "*");
});
</script>"""


def _estimate_of(data, tmp_path):
    """An Estimate of the three models (numbers of a quick run), figures from the study."""
    from bullseye.inference.estimate import COLUMNS, Estimate
    from bullseye.inference.posterior import QUANTITIES

    rows = []
    for name, truth in (("high", 1.0), ("high_biased", 1.0), ("low", 0.34)):
        for statistics, b_known in (("paths", False), ("kaiser", True), ("joint", False)):
            row = dict.fromkeys(COLUMNS, 0.5)
            row.update(data=name, statistics=statistics, b_known=b_known, n_boxes=1)
            for q in QUANTITIES:
                row.update({f"{q}_lo95": 0.41, f"{q}_lo68": 0.45, f"{q}_median": 0.5})
                row.update({f"{q}_hi68": 0.55, f"{q}_hi95": 0.61, f"truth_{q}": truth})
            row["posterior_at_prior_edge"] = "omega_m high; b low" if truth == 1.0 else ""
            row["truth_at_prior_edge"] = "omega_m high" if truth == 1.0 else "b low"
            rows.append(row)
    pngs = [v[0] for v in data["figures"].values()][:2]
    return Estimate(rows, tmp_path / "estimate" / "estimate.csv", pngs, [])


#: A host page holding the probed report in a frame of exactly the viewport wanted (a
#: headless window keeps room for a browser's frame and is at least 500 px wide); the
#: frame's probe posts its measurements up, for --dump-dom to read from the host.
HOST = """<!DOCTYPE html><html><body style="margin:0">
<iframe src="{src}" width="{width}" height="{height}" style="border:0;display:block"></iframe>
<script>window.addEventListener("message", function (e) {{
  document.body.setAttribute("data-layout", e.data); }});</script></body></html>"""


def _layout(exe, tmp_path, page, width, height):
    """The probe's measurements of ``page`` in a viewport of width x height CSS pixels."""
    import json

    host = tmp_path / f"host_{width}.html"
    host.write_text(HOST.format(src=page.name, width=width, height=height))
    window = f"--window-size={width + 200},{height + 400}"
    dom = subprocess.run(
        [exe, *_flags(tmp_path), window, "--virtual-time-budget=10000", "--dump-dom"]
        + [host.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    found = re.search(r'data-layout="([^"]*)"', dom)
    assert found, dom[:300]
    return json.loads(html.unescape(found.group(1)))


@pytest.mark.usefixtures("stats")
def test_the_first_screen_holds_the_estimate_and_nothing_is_wider_than_the_page(tmp_path):
    from bullseye.inference.report import estimate_html, insert_estimate_section

    data = collected(tmp_path, realizations=1)
    path = report.write_report(tmp_path / "report.html", cfg.preset("tiny"), MANIFEST, data)
    result = _estimate_of(data, tmp_path)
    assert insert_estimate_section(path, estimate_html(result, tmp_path, "calibration.h5"))
    text = path.read_text()
    # Every figure inline, the estimate's too: a copied report.html keeps them all.
    assert text.count("<img") == text.count('src="data:image/png;base64,') == 5 + 2
    exe = chromium()
    probe = tmp_path / "probed.html"
    probe.write_text(text.replace("</body>", LAYOUT_PROBE + "</body>"))
    for size, width, height in (("1400,900", 1400, 900), ("390,844", 390, 844)):
        layout = _layout(exe, tmp_path, probe, width, height)
        assert (layout["width"], layout["height"]) == (width, height)
        # No element reaches past the page: wide tables scroll inside their own box.
        assert layout["scroll_width"] <= width and layout["wide"] == [], layout["wide"][:5]
        assert all(src.startswith("data:image/png;base64") for src in layout["images"])
        # The first screen: the estimate table, whole.
        top, bottom = layout["estimate"]
        assert 0 < top < bottom <= height, layout["estimate"]
        if width == 1400:  # beside it Fig. 5 and the verdict counts, on one screen
            assert layout["fig5"][1] <= height and layout["counts"][1] <= height, layout
        shot = tmp_path / f"first_screen_{width}.png"
        subprocess.run(
            [
                exe,
                *_flags(tmp_path),
                f"--screenshot={shot}",
                f"--window-size={size}",
                probe.as_uri(),
            ],
            capture_output=True,
            timeout=120,
        )
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_estimate_names_each_models_truth_and_prior_edge(tmp_path):
    from bullseye.inference.report import flag_sentence

    row = {"data": "high", "statistics": "joint"}
    for q in ("f", "f_sigma8", "omega_m"):
        row.update({f"{q}_lo68": 0.8, f"{q}_hi68": 0.95, f"truth_{q}": 1.0})
    row.update(posterior_at_prior_edge="omega_m high", truth_at_prior_edge="omega_m high")
    sentence = flag_sentence(row)
    assert "outside the 68% intervals of f, f sigma8, Omega_m" in sentence
    assert "true Omega_m (upper) on the prior's edge" in sentence
    assert "posterior piled up at the edge in Omega_m (upper)" in sentence
    inside = {**row, "truth_at_prior_edge": "b outside", "posterior_at_prior_edge": ""}
    for q in ("f", "f_sigma8", "omega_m"):
        inside[f"truth_{q}"] = 0.9
    assert flag_sentence(inside) == (
        "high: the truth lies inside its 68% intervals; true b outside the prior."
    )


@pytest.mark.usefixtures("stats")
def test_timings_survive_a_rerun_from_the_task_records(tmp_path):
    """A rerun that redid nothing shows each stage's time from the run that made it."""
    rerun = {
        **MANIFEST,
        "stages": {"simulate": {"seconds": 0.0, "tasks": 2, "ran": 0}},
        "outputs": {
            # two files of one task count once; a table without a task record, not at all
            "snapshots/high_r0.h5": {"task": "simulate/high/r0", "seconds": 16.99},
            "snapshots/high_r0.json": {"task": "simulate/high/r0", "seconds": 16.99},
            "snapshots/low_r0.h5": {"task": "simulate/low/r0", "seconds": 11.22},
            "tables/bias.csv": {"made_from": ["slice_results.csv"]},
            "snapshots/given.h5": {"task": "snapshots/given", "seconds": None},  # a user's
        },
    }
    text = report.render(cfg.preset("tiny"), rerun, collected(tmp_path))
    timing = text[text.index("<summary>Timing") :]
    row = re.search(r"<tr><td class=\"text\">simulate</td>(.*?)</tr>", timing).group(1)
    cells = re.findall(r"<td>(.*?)</td>", row)
    assert cells == ["&ndash;", "0", "2", "28.2"]  # this run: none; when made: 16.99 + 11.22
