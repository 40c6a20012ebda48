"""Summaries of several mocks' slab rows: medians, realization-level errors, the sky-region
jackknife of one catalogue and the paired tests against the null, on synthetic rows whose
answers are known."""

import math

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.survey.ensemble import (
    COLUMNS,
    sky_region_jackknife,
    sky_regions,
    survey_ensemble,
)

PHI = (0.1, 0.2)


def _rows(ratio, realizations, n_slabs, null=False):
    """Slab rows: ``ratio(realization, slab, phi)`` as both kinds' ratio."""
    rows = []
    for r in realizations:
        for slab in range(n_slabs):
            for phi in PHI:
                value = ratio(r, slab, phi)
                rows.append(
                    {
                        "realization": r,
                        "slab": slab,
                        "tilt_deg": -3.0 + slab,
                        "filling_factor": phi,
                        "void_ratio": value,
                        "structure_ratio": value,
                    }
                )
    return rows


def test_medians_and_student_t_errors_of_three_mocks():
    # realization r: slab values 1 + 0.1 r + 0.01 (slab - 2), slabs 0..4: median 1 + 0.1 r
    rows = _rows(lambda r, s, phi: 1 + 0.1 * r + 0.01 * (s - 2), [0, 1, 2], 5)
    out = survey_ensemble(rows)
    assert [(row["kind"], row["filling_factor"]) for row in out] == [
        ("void", 0.1),
        ("void", 0.2),
        ("structure", 0.1),
        ("structure", 0.2),
    ]
    for row in out:
        assert set(row) <= set(COLUMNS)
        assert row["n_realizations"] == 3 and row["n_slabs"] == 15
        assert row["error_method"] == "student_t"
        assert row["ratio_median"] == pytest.approx(1.1)
        # realization medians 1.0, 1.1, 1.2: s / sqrt(3) = 0.1 / sqrt(3)
        assert row["ratio_error"] == pytest.approx(0.1 / math.sqrt(3))
        assert row["ratio_lo68"] < 1.1 < row["ratio_hi68"]


def test_paired_tests_against_the_null():
    # redshift = null * (1.05 + 0.01 r): every realization's median above its null's
    realizations = [0, 1, 2, 3, 4, 5]
    null = _rows(lambda r, s, phi: 1 + 0.02 * s + 0.03 * r, realizations, 5)
    redshift = _rows(
        lambda r, s, phi: (1 + 0.02 * s + 0.03 * r) * (1.05 + 0.01 * r), realizations, 5
    )
    out = survey_ensemble(redshift, null)
    for row in out:
        assert row["error_method"] == "bootstrap"
        assert row["double_ratio_median"] == pytest.approx(np.median(1.05 + 0.01 * np.arange(6)))
        assert row["double_ratio_error"] > 0
        # all 6 differences positive: the exact sign-flip P is its floor 2^-6
        assert row["p_redshift_vs_null"] == pytest.approx(2.0**-6)
        assert row["p_floor"] == pytest.approx(2.0**-6)
        assert row["verdict"] == "significant"
        assert row["p_signed_rank_slabs"] < 1e-5
    # the null against itself: no shift
    same = survey_ensemble(null, null)
    assert all(row["double_ratio_median"] == pytest.approx(1.0) for row in same)
    assert all(row["p_redshift_vs_null"] == 1.0 for row in same)


def test_one_catalogue_uses_the_sky_region_jackknife():
    # one catalogue, 8 slabs in 4 regions of 2 by tilt; slab values 1 + 0.1 * slab
    rows = _rows(lambda r, s, phi: 1 + 0.1 * s, ["data"], 8)
    out = survey_ensemble(rows, n_regions=4)
    regions = sky_regions(-3.0 + np.arange(8), 4)
    np.testing.assert_array_equal(regions, [0, 0, 1, 1, 2, 2, 3, 3])
    # leave-one-region-out medians of 1.0 .. 1.7: 1.45, 1.35 + ..., by hand
    values = 1 + 0.1 * np.arange(8)
    left = np.array([np.median(np.delete(values, [2 * g, 2 * g + 1])) for g in range(4)])
    expected = math.sqrt(3 / 4 * np.sum((left - left.mean()) ** 2))
    for row in out:
        assert row["error_method"] == "jackknife_sky_regions"
        assert row["n_realizations"] == 1
        assert row["ratio_median"] == pytest.approx(1.35)
        assert row["ratio_error"] == pytest.approx(expected)
    assert sky_region_jackknife(values, regions)["error"] == pytest.approx(expected)
    # with its null: no realization-level verdict from one catalogue (floor 1/2)
    null = _rows(lambda r, s, phi: 1.0 + 0.05 * s, ["data"], 8)
    for row in survey_ensemble(rows, null):
        assert row["p_floor"] == 0.5 and row["verdict"].startswith("undetermined")


def test_bad_rows_are_one_line_errors():
    rows = _rows(lambda r, s, phi: 1.0, [0, 1], 3)
    with pytest.raises(BullseyeError, match="realization"):
        survey_ensemble([{k: v for k, v in row.items() if k != "realization"} for row in rows])
    with pytest.raises(BullseyeError, match="not the same realizations"):
        survey_ensemble(rows, rows[:-1])
    with pytest.raises(BullseyeError, match="no slab rows"):
        survey_ensemble([])
    with pytest.raises(BullseyeError, match="at least 2 slabs"):
        sky_regions([0.0, 0.0], 4)


def test_missing_ratios_give_nan_not_errors():
    # at phi = 0.2 only realization 0 has ratios, in one slab: no error can be had
    rows = _rows(
        lambda r, s, phi: 1.0 + 0.1 * s if phi == 0.1 or (r, s) == (0, 0) else np.nan, [0, 1], 4
    )
    out = {(row["kind"], row["filling_factor"]): row for row in survey_ensemble(rows, rows)}
    sparse = out[("void", 0.2)]
    assert sparse["n_realizations"] == 1 and sparse["n_slabs"] == 1
    assert sparse["error_method"] == "none" and math.isnan(sparse["ratio_error"])
    assert sparse["ratio_median"] == pytest.approx(1.0)
    assert out[("void", 0.1)]["error_method"] == "student_t"
    # all missing: NaN medians, no test
    empty = survey_ensemble(_rows(lambda r, s, phi: np.nan, [0, 1], 3), None)
    assert all(math.isnan(row["ratio_median"]) and row["n_slabs"] == 0 for row in empty)
