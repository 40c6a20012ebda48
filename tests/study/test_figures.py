import numpy as np
import pytest
from test_tables import _register_test_statistics, stats, synthetic_results  # noqa: F401 (fixture)

from bullseye.fields.slices import SliceSet, smooth, write_slices
from bullseye.study import figures, tables


def random_slices(n=32, n_slices=2, seed=0, los=0):
    rng = np.random.default_rng(seed)
    fields = np.array([smooth(rng.normal(size=(n, n)), 2.0) for _ in range(n_slices)])
    return SliceSet(
        slices=fields.astype(np.float32),
        correlation_length=np.full(n_slices, 4.0),
        smoothing_length=np.full(n_slices, 2.0),
        plane_index=np.arange(n_slices) * 4,
        space="redshift",
        line_of_sight_axis="x",
        plane_axis="z",
        line_of_sight_array_axis=los,
        cell_size=1.3333,
    )


def inputs(tmp_path):
    slice_files, point_files = {}, {}
    rng = np.random.default_rng(3)
    for i, model in enumerate(("high", "high_biased", "low")):
        for j, space in enumerate(("real", "redshift")):
            path = tmp_path / f"{model}_{space}.h5"
            write_slices(path, random_slices(seed=10 * i + j))
            slice_files[model, space, "x", 0] = str(path)
        path = tmp_path / f"points_{model}.npz"
        np.savez(
            path,
            position=rng.uniform(0, 42.667, (60, 2)).astype(np.float32),
            box_size=42.667,
            cell_size=1.3333,
            line_of_sight="x",
        )
        point_files[model] = str(path)
    return slice_files, point_files


@pytest.mark.usefixtures("stats")
def test_every_figure_is_written_as_png_and_pdf(tmp_path):
    results = synthetic_results()
    slice_files, point_files = inputs(tmp_path)
    made = figures.make_figures(
        tmp_path / "figures", results, tables.path_ratio_medians(results), slice_files, point_files
    )
    assert set(made) == {
        "fig2_point_maps",
        "fig3_contours",
        "fig4_paths",
        "fig5_path_ratios",
        "delta_phi",
    }
    for png, pdf, caption, _sources in made.values():
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and pdf.read_bytes()[:5] == b"%PDF-"
        assert caption
    # Reproducible bytes: no creation date in the PDF.
    again = figures.make_figures(
        tmp_path / "again", results, tables.path_ratio_medians(results), slice_files, point_files
    )
    assert made["fig5_path_ratios"][1].read_bytes() == again["fig5_path_ratios"][1].read_bytes()


@pytest.mark.usefixtures("stats")
def test_axes_are_labelled_with_units():
    results = synthetic_results()
    fig = figures.path_ratio_figure(tables.path_ratio_medians(results))
    for ax in fig.axes:
        assert "dimensionless" in ax.get_ylabel()
    assert "filling factor" in fig.axes[2].get_xlabel()
    fig = figures.contour_figure({("high", "real"): (random_slices().slices[0], 1, 1.3333)})
    assert "Mpc/h" in fig.axes[0].get_xlabel() and "Mpc/h" in fig.axes[0].get_ylabel()


@pytest.mark.parametrize("los", [0, 1])
def test_line_of_sight_is_drawn_vertically_as_in_the_paper(los):
    s = np.zeros((8, 8))
    s[:, 2] = 1.0  # a wall normal to array axis 1
    image = figures._los_vertical(s, los)
    # Along the image's y axis (rows, i.e. down a column) lies array axis `los`.
    assert (image[:, 0] == (s[:, 0] if los == 0 else s[0])).all()


def test_runs_cover_a_periodic_line_exactly_once():
    line = np.array([0.0, 2, 2, 0, 0, 3, 0, 0.0])
    runs = figures._runs(line, 1.0)
    assert sum(stop - start for start, stop, _ in runs) == len(line)
    assert [(a, b, up) for a, b, up in runs if up] == [(1, 3, True), (5, 6, True)]
    assert figures._runs(np.zeros(5), 1.0) == [(0, 5, False)]


@pytest.mark.usefixtures("stats")
def test_a_registered_statistic_is_drawn(tmp_path, monkeypatch):
    registry = _register_test_statistics(monkeypatch)
    results = synthetic_results()
    results.update(registry.derive(results))
    rows = tables.path_ratio_medians(results)
    # Fig. 5: a row of panels per per-filling-factor statistic, the new one last.
    fig = figures.path_ratio_figure(rows)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == [
        f"{label}, {space} space"
        for label in ("void paths", "structure paths", "void path difference")
        for space in ("redshift", "real")
    ]
    assert fig.axes[4].get_ylabel() == "median void_difference"
    assert "filling factor" in fig.axes[4].get_xlabel() and not fig.axes[2].get_xlabel()
    # A histogram figure per per-slice statistic, named after it.
    slice_files, point_files = inputs(tmp_path)
    made = figures.make_figures(tmp_path / "figures", results, rows, slice_files, point_files)
    assert {"delta_phi", "spanning_mean"} <= set(made)
    png, pdf, caption, _ = made["spanning_mean"]
    assert png.name == "spanning_mean.png" and pdf.exists() and "spanning_mean" in caption
    fig = figures.per_slice_figure(results, "spanning_mean")
    assert fig.axes[0].get_xlabel() == "spanning_mean" and fig.axes[0].get_title() == "High"
    # Its legend quotes the median of the statistic's own values, one per slice.
    one = (results["model"] == "high") & (results["filling_factor"] == 0.05)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    real, redshift = (
        np.median(results["spanning_mean"][one & (results["space"] == space)])
        for space in ("real", "redshift")
    )
    assert labels == [f"real (median {real:+.3f})", f"redshift (median {redshift:+.3f})"]


@pytest.mark.usefixtures("stats")
def test_fig3_shows_the_same_plane_in_real_and_redshift_space(tmp_path, monkeypatch):
    """Real and redshift space of line of sight x both take the planes of constant z; the other
    axes' real sets take other planes, so Fig. 3 draws the x sets, on one shared plane."""
    from dataclasses import replace

    slice_files = {}
    sets = {}
    for i, model in enumerate(("high", "low")):
        for j, space in enumerate(("real", "redshift")):
            for axis, plane_axis in (("x", "z"), ("y", "x" if space == "real" else "z")):
                base = random_slices(seed=100 + 10 * i + 2 * j + (axis == "y"))
                # The real set lists its planes in another order: plane 4 first, then 0.
                planes = [4, 0] if space == "real" else [0, 4]
                s = replace(base, space=space, plane_axis=plane_axis, plane_index=np.array(planes))
                path = tmp_path / f"{model}_{space}_{axis}.h5"
                write_slices(path, s)
                slice_files[model, space, axis, 0] = str(path)
                sets[model, space, axis] = s
    drawn = {}

    def capture(slices, filling_factor):
        drawn.update(slices)
        return figures.plt.figure()

    monkeypatch.setattr(figures, "contour_figure", capture)
    made = figures.make_figures(tmp_path / "figures", synthetic_results(), [], slice_files, {})
    _png, _pdf, caption, sources = made["fig3_contours"]
    assert sorted(sources) == sorted(p for k, p in slice_files.items() if k[2] == "x")
    assert "same plane in every panel (z = 4 cells)" in caption and "line of sight x" in caption
    for (model, space), (image, _los, _cell) in drawn.items():
        s = sets[model, space, "x"]
        expected = s.slices[list(s.plane_index).index(4)]
        np.testing.assert_array_equal(image, expected)


def test_figures_show_the_papers_models_first_and_at_most_six():
    from bullseye.study.figures import MAX_FIGURE_MODELS, figure_models

    many = ["a", "low", "b", "high", "c", "d", "e", "f", "high_biased"]
    shown = figure_models(many)
    assert shown[:3] == ["low", "high", "high_biased"] and len(shown) == MAX_FIGURE_MODELS == 6
    assert shown[3:] == ["a", "b", "c"]
    assert figure_models(["x", "y"]) == ["x", "y"]


def test_fig4_legend_sits_beside_the_map_not_on_it():
    """Issue 24: the legend covered paths in a corner of the slice."""
    sliced = random_slices(n_slices=1)
    fig = figures.path_example_figure(sliced.slices[0], 0, sliced.cell_size)
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = ax.get_legend().get_window_extent()
    assert legend.x0 >= ax.get_window_extent().x1  # wholly right of the axes
    figures.plt.close(fig)


def test_bias_figure_promises_bars_only_with_realizations_to_make_them():
    from bullseye.study.bias_figures import _bars_text

    one = {"model": np.array(["high", "high", "low"]), "realization": np.array([0, 0, 0])}
    two = {"model": np.array(["high", "high", "low"]), "realization": np.array([0, 1, 0])}
    assert "no bars" in _bars_text(one)
    assert _bars_text(two) == "(bars: realization-level error of the median)"
