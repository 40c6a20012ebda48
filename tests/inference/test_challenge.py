"""The challenge's bookkeeping against values computed by hand."""

import numpy as np
import pytest

from bullseye.inference import challenge


def test_coverage_and_its_binomial_band():
    truth = np.array([0.0, 1.0, 2.0, 3.0])
    lo, hi = np.array([-1.0, 1.5, 1.0, 3.0]), np.array([1.0, 2.0, 3.0, 4.0])
    c = challenge.coverage(truth, lo, hi, 0.68)
    # covered: 0 in [-1, 1], 2 in [1, 3], 3 in [3, 4] (bounds inclusive); 1 not in [1.5, 2]
    assert c["value"] == 0.75
    half = 2 * np.sqrt(0.68 * 0.32 / 4)  # = 0.4665
    assert c["band"] == pytest.approx((0.68 - half, 0.68 + half))


def test_z_ranks_and_their_uniformity():
    assert np.allclose(challenge.z_scores([1.0, 2.0], [0.5, 2.0], [0.0, 3.0]), [2.0, -0.5])
    samples = np.array([[0.1, 0.2, 0.3], [0.1, 0.2, 0.3]])
    assert challenge.sbc_ranks(samples, np.array([0.25, 0.0])).tolist() == [2, 0]
    # ranks 0..9, ten each, in 10 bins of one rank: chi2 = 0, p = 1
    flat = challenge.rank_uniformity(np.repeat(np.arange(10), 10), 9, bins=10)
    assert flat["chi2"] == 0.0 and flat["p"] == pytest.approx(1.0)
    # all 100 in one bin: chi2 = (90^2 + 9 * 10^2) / 10 = 900, p ~ 0
    piled = challenge.rank_uniformity(np.zeros(100, int), 9, bins=10)
    assert piled["chi2"] == pytest.approx(900.0) and piled["p"] < 1e-100


def test_thirds_and_their_comparison():
    assert challenge.thirds([0.15, 0.43, 0.44, 0.99, 1.0], (0.15, 1.0)).tolist() == [0, 0, 1, 2, 2]
    z = np.array([1.0, 3.0, 0.0, 0.0])
    ref = np.array([0.0, 2.0, 1.0, 1.0])
    rows = challenge.compare_thirds(z, ref, np.array([0, 0, 1, 1]), np.array([0, 0, 1, 1]))
    # third 0: means 2 and 1, variances 2 and 2 over 2 each: noise sqrt(2)
    assert rows[0]["difference"] == 1.0 and rows[0]["noise"] == pytest.approx(np.sqrt(2))
    assert rows[1]["difference"] == -1.0 and rows[1]["noise"] == 0.0
    assert np.isnan(rows[2]["difference"])


def test_median_width_against_half_the_prior():
    w = challenge.median_width(np.zeros(3), np.array([0.1, 0.2, 0.6]), prior_width=0.5)
    assert w["value"] == pytest.approx(0.2) and w["limit"] == 0.25
    assert w["noise"] == pytest.approx(
        np.sqrt(np.pi / 2) * np.std([0.1, 0.2, 0.6], ddof=1) / np.sqrt(3)
    )
    assert challenge.prior_width(np.linspace(0, 1, 10001)) == pytest.approx(0.68, abs=1e-4)


def test_true_outputs():
    out = challenge.true_outputs([1.0], [0.8])
    # Einstein-de Sitter: f = 1 exactly, so f sigma8 = sigma8
    assert out["f"][0] == pytest.approx(1.0, abs=1e-6) and out["f_sigma8"][0] == pytest.approx(0.8)


def _passing_row():
    third = {"third": 0, "n": 20, "difference": 0.1, "noise": 0.3}
    return {
        "coverage68": {"value": 0.68, "band": (0.56, 0.80)},
        "coverage95": {"value": 0.95},
        "ranks": {"p": 0.5},
        "mean_z": {"value": 0.05, "limit": 0.2},
        "rms_z": {"value": 1.0, "band": (0.82, 1.18)},
        "thirds_omega_m": [third] * 3,
        "thirds_sigma8": [third] * 3,
        "width": {"value": 0.02, "limit": 0.1},
    }


@pytest.mark.parametrize(
    "key, field, value",
    [
        ("coverage68", "value", 0.85),
        ("coverage68", "value", 0.50),
        ("coverage95", "value", 0.85),
        ("ranks", "p", 0.005),
        ("mean_z", "value", -0.25),
        ("rms_z", "value", 0.7),
        ("rms_z", "value", 1.3),
        ("width", "value", 0.2),
    ],
)
def test_each_criterion_can_fail(key, field, value):
    row = _passing_row()
    assert challenge.passed(row)
    row[key] = {**row[key], field: value}
    assert not challenge.passed(row)


def test_a_third_beyond_three_sigma_fails_and_conservative_accepts_only_wider():
    row = _passing_row()
    row["thirds_sigma8"] = [{"third": 2, "n": 20, "difference": 1.0, "noise": 0.3}]
    assert not challenge.passed(row)
    wide = _passing_row()
    wide["coverage68"]["value"], wide["rms_z"]["value"] = 0.85, 0.7
    assert challenge.passed(wide, conservative=True) and not challenge.passed(wide)
    narrow = _passing_row()
    narrow["rms_z"]["value"] = 1.3
    assert not challenge.passed(narrow, conservative=True)
