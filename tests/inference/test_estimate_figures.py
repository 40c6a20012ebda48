"""The estimators' band figure (inference/figures.py; tests/study/test_figures.py has the
study's): a panel per quantity, a band per data set, one collection."""

import numpy as np
import pytest
from matplotlib.collections import LineCollection

from bullseye.inference.figures import _BAND_HEIGHT, band_figure
from bullseye.inference.galaxy_figures import PANELS


def test_each_panel_holds_every_data_sets_curves_in_one_scaled_band():
    x = np.linspace(0.0, 1.0, 50)
    bump = np.exp(-0.5 * ((x - 0.5) / 0.1) ** 2)
    bands = [
        (
            "high",
            {q: [("bullseye", x, 2.0 * bump), ("joint", x, bump)] for q in PANELS},
            {"f": 0.4},
        ),
        ("low", {q: [("bullseye", x, bump), ("joint", np.array([0.3]), None)] for q in PANELS}, {}),
    ]
    fig = band_figure(bands, PANELS, "title")
    axes = fig.axes
    assert [ax.get_xlabel() for ax in axes] == list(PANELS.values())
    for ax, quantity in zip(axes, PANELS, strict=True):
        lines, separators = ax.collections  # the curves, then the bands' separator
        assert isinstance(lines, LineCollection) and len(separators.get_segments()) == 1
        segments = lines.get_segments()
        # two curves a band, and the truth of f in the top band
        assert len(segments) == 4 + (quantity == "f")
        top, bottom, fixed = segments[0], segments[-2], segments[-1]
        # each band (the top's base 1) scaled by its largest density, shared by its curves
        assert np.max(top[:, 1]) == pytest.approx(1.0 + _BAND_HEIGHT, rel=1e-15)
        assert np.max(segments[1][:, 1]) == pytest.approx(1.0 + _BAND_HEIGHT / 2, rel=1e-15)
        assert np.max(bottom[:, 1]) == pytest.approx(_BAND_HEIGHT, rel=1e-15)
        # a value held fixed (b known): a vertical line across its band
        assert np.array_equal(fixed, [[0.3, 0.0], [0.3, _BAND_HEIGHT]])
    assert [t.get_text() for t in axes[0].get_yticklabels()] == ["high", "low"]
    assert [t.get_text() for t in axes[-1].get_legend().get_texts()] == ["bullseye", "joint"]


def test_one_data_set_of_one_set_with_its_truth_draws():
    # two lines in a panel: matplotlib reads a tuple of two styles as one dash pattern
    x = np.linspace(0.0, 1.0, 20)
    fig = band_figure([("m", {"f": [("joint", x, x * (1 - x))]}, {"f": 0.5})], {"f": "f"}, "t")
    (_, curve), (_, truth) = fig.axes[0].collections[0].get_linestyles()
    assert curve is None and truth is not None  # the curve solid, the truth dashed
