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
