"""Per-slab statistics of a survey: the rows' columns and their consistency."""

import numpy as np
import pytest

from bullseye.survey.footprint import Footprint
from bullseye.survey.statistics import EDGE_MARGIN, constant_selection, slab_statistics


@pytest.fixture(scope="module")
def rows():
    # a Poisson catalogue, uniform in a 75 x 10 deg strip out to 80 Mpc/h
    strip = Footprint.from_bounds(150, 225, -5, 5)
    rng = np.random.default_rng(2)
    density = 0.05  # (h/Mpc)^3
    n = rng.poisson(density * strip.solid_angle() * 80.0**3 / 3)
    position = strip.random_positions(n, 80.0, rng)
    return slab_statistics(position, strip, 80.0, constant_selection(density), min_distance=5.0)


def test_rows_carry_the_percolation_columns(rows):
    for row in rows:
        assert row["edge_margin_mpch"] == pytest.approx(EDGE_MARGIN * row["smoothing_mpch"])
        for kind in ("void", "structure"):
            for direction in ("radial", "transverse"):
                assert row[f"{kind}_spans_{direction}"] in (0, 1)
                first = row[f"{kind}_percolation_{direction}"]
                assert 0 < first <= 1
                # a phase spans at a row exactly when its own filling factor reaches the
                # first spanning one (to one level of the wedge's cells)
                own = row["filling_factor"] if kind == "structure" else 1 - row["filling_factor"]
                if abs(own - first) > 0.01:
                    assert row[f"{kind}_spans_{direction}"] == int(own > first)


def test_survey_slabs_and_smoothing_follow_the_slicing_rule_of_the_box():
    """The survey's default slab thickness and smoothing are the slicing rule's
    (fields.slicing_rule), the one the box's slices tasks take: at the paper's density the
    paper's 1.333 Mpc/h slab, at a galaxy density the rule's thicker slab and its floor."""
    from bullseye.fields.slicing_rule import PAPER_CELL_SIZE, slicing_rule
    from bullseye.study.config import SliceSettings
    from bullseye.study.tasks import slice_rule_params
    from bullseye.survey.statistics import default_slabs, survey_density

    strip = Footprint.from_bounds(150, 225, -5, 5)
    for density in (0.1, 1e-3):
        selection = constant_selection(density)
        assert survey_density(selection, 300.0, 20.0) == pytest.approx(density, rel=1e-12)
        rule = slicing_rule(density)
        slabs = default_slabs(strip, 300.0, selection, 20.0)
        assert {s.thickness for s in slabs} == {rule.thickness}
        box = slice_rule_params(SliceSettings(), PAPER_CELL_SIZE, density)
        assert box["thickness"] * PAPER_CELL_SIZE == pytest.approx(rule.thickness, rel=1e-12)
    assert slicing_rule(0.1).thickness == PAPER_CELL_SIZE


def test_rows_smooth_at_the_rules_floor(rows):
    from bullseye.fields.slicing_rule import slicing_rule, smoothing_floor

    # a uniform 0.05 (h/Mpc)^3, below the rule's dense limit: its slab and floor
    rule = slicing_rule(0.05)
    assert {r["smoothing_mpch"] for r in rows} == {smoothing_floor(0.05, rule.thickness)}
    assert rule.smoothing_floor == pytest.approx(smoothing_floor(0.05, rule.thickness))


def test_without_percolation_the_path_ratios_are_the_same(rows):
    strip = Footprint.from_bounds(150, 225, -5, 5)
    rng = np.random.default_rng(2)
    n = rng.poisson(0.05 * strip.solid_angle() * 80.0**3 / 3)
    position = strip.random_positions(n, 80.0, rng)
    paths = slab_statistics(
        position, strip, 80.0, constant_selection(0.05), min_distance=5.0, percolation=False
    )
    assert len(paths) == len(rows)
    for fast, full in zip(paths, rows, strict=True):
        assert "void_spans_radial" not in fast
        for key, value in fast.items():  # NaN where a slab has no path
            assert value == full[key] or (np.isnan(value) and np.isnan(full[key]))
