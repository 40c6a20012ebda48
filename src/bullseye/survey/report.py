"""``report.html`` of a ``bullseye survey`` output directory: one self-contained page (figures
embedded as base64 PNG) with the catalogue's provenance, the wedges' point maps and contours,
the median path-ratio curves of the catalogue and of its real-space null, and the percolation
and ensemble-test tables when the statistics carry them (docs/survey.md, "Figures and
report"). It reads like the box pipeline's report (:mod:`bullseye.study.report`) and shares
its parts (:mod:`bullseye._outputs`).
"""

import html
import json
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from .._outputs import CSS, SCRIPT, figure_html, table_html
from .._version import __version__
from .figures import SPACE_LABELS, ratio_curve_figure, ratio_medians, wedge_figure, wedge_view

#: Filling factor of the wedges' contours (the paper's Fig. 3).
WEDGE_FILLING_FACTOR = 0.15

#: Percolation columns of ``slab_statistics.csv`` (survey/wedge_percolation.py): per kind, the
#: fraction of slabs whose largest cluster spans the wedge radially and tangentially, and the
#: filling factors at which it first does.
PERCOLATION_COLUMNS = tuple(
    f"{kind}_{what}_{direction}"
    for what in ("spans", "percolation")
    for kind in ("void", "structure")
    for direction in ("radial", "transverse")
)


def _survey_inputs(catalog, footprint, randoms, max_distance, min_distance=0.0):
    """The catalogue cut as :func:`bullseye.survey.statistics.survey_statistics` cuts it, its
    depth (Mpc/h) and selection n(r)."""
    from .statistics import catalog_selection, survey_cut

    catalog, far = survey_cut(catalog, footprint, max_distance, min_distance)
    return catalog, far, catalog_selection(catalog, footprint, randoms, far, min_distance)


def _slab_view(catalog, rows, slab, index, footprint, randoms, max_distance, min_distance):
    """The wedge of slab ``index`` with the smoothing its statistics rows used."""
    cut, far, selection = _survey_inputs(catalog, footprint, randoms, max_distance, min_distance)
    sigma = next(r["smoothing_mpch"] for r in rows if int(r["slab"]) == index)
    return wedge_view(
        cut.position, slab, footprint, far, selection, sigma, cut.weight, min_distance=min_distance
    )


def _all_medians(rows, null_rows, median_error, null_space="real"):
    """Median ratios of the catalogue and, with a null, of the null and the double ratio."""
    medians = ratio_medians(rows, "redshift", median_error)
    if null_rows:
        medians += ratio_medians(null_rows, null_space, median_error)
        medians += ratio_medians(rows, "double", median_error)
    return medians


def _wedge_caption(title, slab, null_space):
    """The wedge figure's caption; ``null_space`` None without a null."""
    return (
        f"The wedge of {title}: galaxies within {slab.thickness:.4g} Mpc/h of the plane "
        f"(points), the smoothed density above the threshold of phi = {WEDGE_FILLING_FACTOR} "
        "(grey) and the mask's outline, the observer at the origin (the paper's Figs. 2-3)"
        + (f"; left redshift space, right the {SPACE_LABELS[null_space]}." if null_space else ".")
    )


def _curves_caption(null_space, median_error):
    """The ratio curves' caption; ``null_space`` None without a null."""
    with_null = (
        f", in redshift space, in the {SPACE_LABELS[null_space or 'real']} and their double ratio"
    )
    return (
        "Median over slabs of the ratio of mean path lengths, radial over transverse, against "
        "filling factor"
        + (with_null if null_space else "")
        + "; bands: 68% of single slabs"
        + ("; bars: the error of the median." if median_error is not None else ".")
    )


def make_survey_figures(
    directory,
    catalog,
    footprint,
    rows,
    null=None,
    null_rows=None,
    randoms=None,
    max_distance=None,
    slab_index=None,
    median_error=None,
    min_distance=0.0,
    null_space="real",
    slabs=None,
):
    """Write the survey's figures into ``directory``: the wedge of one slab (redshift space,
    beside its real-space null when given) and the median ratio curves.

    Parameters
    ----------
    directory : path
        Output folder.
    catalog, null : SurveyCatalog
        The catalogue and, optionally, its real-space null (same footprint and selection).
    footprint : Footprint
        The footprint the statistics used.
    rows, null_rows : list of dict
        Their :func:`~bullseye.survey.statistics.slab_statistics` rows (the smoothing of each
        slab is taken from them, so the figure shows the field the statistics measured).
    randoms : (M, 3) array, optional
        Randoms (Mpc/h) the selection came from.
    max_distance : float, optional
        Depth, Mpc/h; default the farthest galaxy.
    slab_index : int, optional
        The slab drawn; default the middle one.
    median_error : callable, optional
        values -> error of their median (``ratio_medians``).
    min_distance : float
        Near edge of the sample, Mpc/h (as the statistics used).
    null_space : {"real", "null"}
        How the null is labelled: a real-space mock, or any other null (randoms).
    slabs : list of Slab, optional
        The slabs the rows measured (default those of ``survey_slabs``).

    Returns
    -------
    dict
        name -> (png path, pdf path, caption).
    """
    from .._outputs import save_figure
    from .statistics import default_slabs

    made = {}
    _, far, selection = _survey_inputs(catalog, footprint, randoms, max_distance, min_distance)
    if slabs is None:  # the statistics' own slabs
        slabs = default_slabs(footprint, far, selection, min_distance)
    index = len(slabs) // 2 if slab_index is None else int(slab_index)
    where = (slabs[index], index, footprint, randoms, max_distance, min_distance)
    views = {"redshift": _slab_view(catalog, rows, *where)}
    if null is not None:
        views[null_space] = _slab_view(null, null_rows, *where)
    title = f"slab {index} of {len(slabs)}, tilt {slabs[index].tilt:.3g} deg"
    figure = wedge_figure(views, WEDGE_FILLING_FACTOR, title)
    caption = _wedge_caption(title, slabs[index], null_space if null is not None else None)
    made["wedge"] = (*save_figure(figure, directory, "wedge"), caption)
    medians = _all_medians(rows, null_rows, median_error, null_space)
    curves = save_figure(ratio_curve_figure(medians), directory, "ratio_curves")
    made["ratio_curves"] = (
        *curves,
        _curves_caption(null_space if null_rows else None, median_error),
    )
    return made


def _provenance_section(provenance):
    """The catalogue's and the run's parameters as a two-column table."""
    rows = []
    for key, value in provenance.items():
        text = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
        rows.append({"parameter": key, "value": text})
    warnings = [
        value["replication_warning"]
        for value in provenance.values()
        if isinstance(value, dict) and value.get("replication_warning")
    ]
    return [
        "<h2>Provenance</h2>",
        *(f"<p class='disagree'>Warning: {html.escape(w)}.</p>" for w in warnings),
        table_html(("parameter", "value"), rows, text_columns=("parameter", "value")),
    ]


def _median_section(rows, null_rows, median_error, null_space="real"):
    """The median ratios per filling factor, as a table beside the curves."""
    medians = _all_medians(rows, null_rows, median_error, null_space)
    columns = ("space", "kind", "filling_factor", "median", "error")
    columns += ("slab_p16", "slab_p84", "n_slabs")
    return [
        "<h2>Median path ratios</h2>",
        "<p>Per filling factor, the median over slabs of the ratio of mean path lengths along "
        "rays (radial) over arcs (transverse), censored edge paths dropped; slab_p16 and "
        "slab_p84 are the 16th and 84th percentiles of single slabs (their spread), "
        "<i>error</i> the error of the median (&ndash; where none was computed; its interval "
        "is the lo68 to hi68 of the ensemble table). Edges and arcs of different lengths make "
        "the single ratio differ from 1 without distortions; the double ratio over a null of "
        "the same footprint takes that out (over a real-space null, the geometry and the "
        "clustering; over randoms, the geometry only).</p>",
        table_html(columns, medians, text_columns=("space", "kind")),
    ]


def _percolation_section(rows, label):
    """Spanning and percolation across the wedges, per filling factor; [] without columns."""
    present = [c for c in PERCOLATION_COLUMNS if rows and c in rows[0]]
    if not present:
        return []
    table = []
    for phi in sorted({float(r["filling_factor"]) for r in rows}):
        sel = [r for r in rows if float(r["filling_factor"]) == phi]
        entry = {"filling_factor": phi}
        for column in present:
            values = np.array([float(r[column]) for r in sel], dtype=np.float64)
            values = values[np.isfinite(values)]
            entry[column] = (
                float(np.mean(values) if "spans" in column else np.median(values))
                if len(values)
                else np.nan
            )
        table.append(entry)
    return [
        f"<h3>Percolation across the wedge ({html.escape(label)})</h3>",
        "<p><code>*_spans_*</code>: fraction of slabs whose largest cluster spans the wedge "
        "radially (along the rays) or tangentially (across the arcs) at that filling factor; "
        "<code>*_percolation_*</code>: median over slabs of the filling factor at which it "
        "first spans.</p>",
        # a table as wide as its columns scrolls in its own box, not the page
        "<div style='overflow-x: auto; max-width: 100%'>",
        table_html(("filling_factor", *present), table),
        "</div>",
    ]


def _ensemble_section(ensemble_rows):
    """The ensemble tests (survey/ensemble.py) as they come; [] without them."""
    if not ensemble_rows:
        return []
    columns = tuple(ensemble_rows[0])
    return [
        "<h2>Tests between ensembles</h2>",
        table_html(
            columns,
            ensemble_rows,
            text_columns=[c for c in columns if isinstance(ensemble_rows[0][c], str)],
        ),
    ]


#: Where the survey calibration's estimate goes (:func:`write_estimate_section`): the first
#: section, so that the first screen says what the catalogue gives.
ESTIMATE_BEGIN, ESTIMATE_END = "<!-- estimate -->", "<!-- /estimate -->"
#: The estimate's outputs shown, with their labels.
_ESTIMATE_OUTPUTS = {"f_sigma8": "f sigma8(z_eff)", "f": "f(z_eff)", "omega_m": "Omega_m"}


def _interval(row, output):
    edge = row.get(f"{output}_prior_edge") or ""
    text = (
        f"{row[f'{output}_median']:.3f} [{row[f'{output}_lo68']:.3f}, "
        f"{row[f'{output}_hi68']:.3f}] [{row[f'{output}_lo95']:.3f}, {row[f'{output}_hi95']:.3f}]"
    )
    return text + (f" (at the prior's {edge} edge)" if edge else "")


def estimate_section(rows, calibration):
    """The HTML of the survey calibration's estimate: one row per statistic set of
    :func:`bullseye.inference.survey_estimate.estimate_rows` (median, 68% and 95%
    equal-tailed intervals of f sigma8 and f at z_eff, and of Omega_m), from the
    calibration file ``calibration`` (its name is shown)."""
    first = rows[0]
    table = [
        {
            "statistics": r["statistics"],
            **{v: _interval(r, k) for k, v in _ESTIMATE_OUTPUTS.items()},
        }
        for r in rows
    ]
    return "\n".join(
        [
            "<h2>f sigma8 of this catalogue</h2>",
            f"<p>From mocks of its own footprint and n(r) (survey calibration "
            f"<code>{html.escape(str(calibration))}</code>, {first['mocks']} mocks), the HOD "
            f"marginalised; z_eff = {first['z_eff']:.4f}, {first['n_galaxies']:,} galaxies, "
            f"{first['volume_mpch3']:.3g} (Mpc/h)^3. Median [68%] [95%]; every number is in "
            "<code>fsigma8.csv</code>. A flagged edge means the posterior piles up at the "
            "prior's bound there.</p>",
            table_html(["statistics", *_ESTIMATE_OUTPUTS.values()], table),
        ]
    )


def write_estimate_section(path, section):
    """Put ``section`` (HTML, or ``""`` to remove an earlier estimate) between the estimate
    markers of the survey report ``path``, atomically; return the path. A report without
    the markers (made before them) is a one-line error."""
    path = Path(path)
    page = path.read_text()
    start, end = page.find(ESTIMATE_BEGIN), page.find(ESTIMATE_END)
    if start < 0 or end < start:
        raise BullseyeError(f"{path}: no estimate section to fill; remake the report")
    page = page[: start + len(ESTIMATE_BEGIN)] + section + page[end:]
    with atomic_path(path) as tmp:
        tmp.write_text(page)
    return path


def render_survey_report(
    provenance,
    figures,
    rows,
    null_rows=None,
    ensemble_rows=None,
    median_error=None,
    null_space="real",
):
    """The survey's report page as a string (see :func:`write_survey_report`)."""
    slabs = len({int(r["slab"]) for r in rows})
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>bullseye survey</title>",
        f"<style>{CSS}</style><script>{SCRIPT}</script></head><body>",
        "<h1>bullseye survey</h1>",
        f"<p>The path statistics of Thomas, Melott, Feldman &amp; Shandarin (astro-ph/0305475) "
        f"in a survey's own geometry: {slabs} planar slabs through the observer, each a wedge "
        "smoothed inside its mask, paths along rays from the observer (the line of sight) and "
        "arcs of constant distance (transverse)"
        + (f"; a {SPACE_LABELS[null_space]} in the same footprint and slabs" if null_rows else "")
        + f". bullseye {html.escape(__version__)}; every number is in "
        "<code>slab_statistics.csv</code>.</p>",
        ESTIMATE_BEGIN + ESTIMATE_END,  # the survey calibration's estimate, when there is one
        *_provenance_section(provenance),
        "<h2>Figures</h2>",
        *(figure_html(png, caption) for png, _pdf, caption in figures.values()),
        *_median_section(rows, null_rows, median_error, null_space),
    ]
    percolation = _percolation_section(rows, "redshift space")
    if null_rows:
        percolation += _percolation_section(null_rows, SPACE_LABELS[null_space])
    if percolation:
        parts += ["<h2>Percolation</h2>", *percolation]
    parts += [*_ensemble_section(ensemble_rows), "</body></html>"]
    return "\n".join(parts)


def write_survey_report(
    path,
    provenance,
    figures,
    rows,
    null_rows=None,
    ensemble_rows=None,
    median_error=None,
    null_space="real",
):
    """Write the survey's ``report.html`` atomically; return its path.

    Parameters
    ----------
    path : path
        The page.
    provenance : dict
        Parameters shown first (the catalogue's PROVENANCE, the command, the footprint).
    figures : dict
        name -> (png, pdf, caption), e.g. of :func:`make_survey_figures`.
    rows, null_rows : list of dict
        ``slab_statistics.csv`` rows of the catalogue and of its null.
    ensemble_rows : list of dict, optional
        Rows of the ensemble tests, shown as they come.
    median_error : callable, optional
        values -> error of their median.
    null_space : {"real", "null"}
        How the null is labelled: a real-space null, or any other null (randoms).
    """
    path = Path(path)
    page = render_survey_report(
        provenance, figures, rows, null_rows, ensemble_rows, median_error, null_space
    )
    with atomic_path(path) as tmp:
        tmp.write_text(page)
    return path
