"""The bias-sensitivity analysis on a synthetic per-slice table whose shifts, slope and
Delta Omega_m are known by construction.

Every value of a tagged model is its parent's plus c (b_r - 1) + eps z_r, with b_r its
measured b in realization r and z_r a zero-mean pattern, and every value of the low
model is high's minus s + eps_low z_r. A median over slices moves with a constant
added to every slice, so the per-realization shifts are exactly c (b_r - 1) + eps z_r
and s + eps_low z_r; their means are c (mean b - 1) and s, the points (b, shift) lie
on the line c (b - 1), and the void-ratio shift at b = 1.8, interpolated or
extrapolated, is 0.8 c: Delta Omega_m = 0.8 c / (s / (1 - 0.34)).
"""

import math

import numpy as np
import pytest
import scipy.stats

from bullseye import BullseyeError
from bullseye.study import bias_study
from bullseye.study.bias_study import Reference, Variant
from bullseye.study.table_formats import read_csv

AXES = ("x", "y", "z")
N_SLICES = 5
FILLING_FACTORS = (0.05, 0.1, 0.15, 0.2, 0.3)
OMEGA_HIGH, OMEGA_LOW = 1.0, 0.34


def _pattern(m):
    """A zero-mean pattern over m realizations, largest entry 1 (zeros for m = 1)."""
    z = np.arange(m, dtype=np.float64) - (m - 1) / 2
    return z / max(1.0, np.abs(z).max())


def _base(r, a, j, phi):
    # Slice-to-slice scatter that differs by realization and axis, so medians are not trivial.
    return 1.0 + 0.3 * phi + 0.02 * r + 0.01 * ((7 * j + 3 * a) % N_SLICES) - 0.004 * a


def _table(offsets, realizations):
    """The per-slice table: model -> offset(r) added to every value of the parent's slices."""
    rows = []
    for model, offset in offsets.items():
        for space in ("redshift", "real"):
            # Real space carries junk: the study must not read it.
            for r in realizations:
                o = offset(r) if space == "redshift" else 50.0
                for a, axis in enumerate(AXES):
                    for j in range(N_SLICES):
                        for phi in FILLING_FACTORS:
                            base = _base(r, a, j, phi)
                            delta_phi = 0.01 * j - 0.02 * a + o
                            rows.append(
                                (model, space, r, axis, j, phi, base + o, 2 * base + o, delta_phi)
                            )
    names = ("model", "space", "realization", "axis", "slice", "filling_factor")
    names += ("void_ratio", "structure_ratio", "delta_phi")
    return {
        name: np.array(column) for name, column in zip(names, zip(*rows, strict=True), strict=True)
    }


def _with_view(results, model, view):
    """``results`` with a copy of ``model``'s rows labelled ``view`` (another slicing)."""
    mask = results["model"] == model
    out = {k: np.concatenate([v, v[mask]]) for k, v in results.items()}
    out["model"] = np.concatenate([results["model"], np.full(mask.sum(), view)])
    return out


def _study(m, c, s, b=(1.3, 1.7, 2.3), eps=0.0, eps_low=0.0, kernels=("cic",), paired=True):
    """A study of ``m`` realizations: high, low and a tagged variant per kernel and b."""
    realizations = list(range(m))
    z = dict(zip(realizations, _pattern(m), strict=True))
    offsets = {"high": lambda r: 0.0, "low": lambda r: -(s + eps_low * z[r])}
    variants, b_values = [], {}
    for kernel in kernels:
        for i, b_nominal in enumerate(b):
            name = f"high_{kernel}_{i}"
            # Measured b varies by realization with zero mean, against the pattern.
            b_r = {r: b_nominal - 0.02 * z[r] for r in realizations}
            b_values[name] = b_r
            offsets[name] = lambda r, b_r=b_r: c * (b_r[r] - 1) + eps * z[r]
            variants.append(Variant(name, "high", kernel, 0.5 + 0.5 * i))
    references = [Reference("high", "low", OMEGA_HIGH, OMEGA_LOW, paired=paired)]
    return _table(offsets, realizations), variants, b_values, references


def _verdict(m, c, s, **kwargs):
    results, variants, b_values, references = _study(m, c, s, **kwargs)
    rows = bias_study.verdicts(results, variants, b_values, references)
    assert len(rows) == 2  # one per kernel, one per slicing setting
    return rows[0]


def _expected(c, s):
    return 0.8 * c / (s / (OMEGA_HIGH - OMEGA_LOW))


def test_delta_omega_is_the_constructed_one():
    v = _verdict(6, c=0.05, s=0.2, eps=0.004, eps_low=0.003)
    assert v["delta_omega_m"] == pytest.approx(_expected(0.05, 0.2), rel=1e-9)
    assert v["shift_at_b"] == pytest.approx(0.8 * 0.05, rel=1e-9)
    assert v["slope"] == pytest.approx(0.2 / 0.66, rel=1e-9)
    assert not v["extrapolated"]
    assert v["b_values"] == "1.3;1.7;2.3"
    assert v["error_method"] == "bootstrap" and v["m"] == 6


@pytest.mark.parametrize(
    ("c", "s", "eps", "expected"),
    [
        (0.01, 0.3, 0.0005, "holds"),
        (0.2, 0.3, 0.0005, "fails"),
        (0.06, 0.3, 0.05, "undetermined"),
    ],
)
def test_each_verdict_is_reached(c, s, eps, expected):
    v = _verdict(6, c=c, s=s, eps=eps, eps_low=0.001)
    assert v["delta_omega_m"] == pytest.approx(_expected(c, s), rel=1e-9)
    assert v["verdict"] == expected
    half = v["two_sigma_factor"] * v["delta_omega_m_error"]
    inside = abs(v["delta_omega_m"]) - half < 0.1 < abs(v["delta_omega_m"]) + half
    assert inside == (expected == "undetermined")


def test_a_slope_within_two_sigma_of_zero_is_undetermined():
    # A tiny shift would "hold", but the lever arm is lost in the low model's scatter.
    v = _verdict(6, c=0.001, s=0.001, eps=0.0, eps_low=0.05)
    assert abs(v["slope"]) < 2 * v["slope_error"]
    assert v["verdict"] == "undetermined"
    assert "slope" in v["note"]


def test_one_realization_gives_no_verdict():
    v = _verdict(1, c=0.05, s=0.2)
    assert v["verdict"] == "no verdict (one realization)"
    assert v["delta_omega_m"] == pytest.approx(_expected(0.05, 0.2), rel=1e-9)
    assert math.isnan(v["delta_omega_m_error"]) and v["error_method"] == "none"
    assert "no verdict" in bias_study.verdict_sentence(v)


def test_extrapolation_beyond_the_measured_b_is_flagged():
    v = _verdict(6, c=0.05, s=0.2, b=(1.3, 1.5), eps=0.002)
    assert v["extrapolated"]
    assert v["delta_omega_m"] == pytest.approx(_expected(0.05, 0.2), rel=1e-9)
    assert "extrapolated" in bias_study.verdict_sentence(v)


def test_piecewise_linear_interpolation_in_b():
    # Through (1, 0), (1.5, 0.1) and (2, 0.4): at 1.8 on the second segment, 0.1 + 0.6 * 0.3.
    assert bias_study.shift_at_bias([2.0, 1.5], [0.4, 0.1]) == (pytest.approx(0.28), False)
    # Beyond the last point: the line through the last two, (1.4, 0.1) and (1.6, 0.3).
    assert bias_study.shift_at_bias([1.4, 1.6], [0.1, 0.3]) == (pytest.approx(0.5), True)
    # One variant: the line through (1, 0) and it.
    assert bias_study.shift_at_bias([1.7], [0.07]) == (pytest.approx(0.08), True)


def test_bootstrap_error_equals_a_brute_force_recomputation():
    m, n, seed = 6, 300, 11
    results, variants, b_values, references = _study(m, 0.05, 0.2, eps=0.01, eps_low=0.02)
    rows = bias_study.sensitivity_rows(
        results, variants, b_values, references, n_resamples=n, seed=seed
    )
    found = bias_study.verdicts(results, variants, b_values, references, n_resamples=n, seed=seed)
    draw = np.random.default_rng(seed).integers(0, m, (n, m))
    z = _pattern(m)
    # Per-realization void-ratio shifts at phi = 0.1 and b of each variant, by construction.
    b = np.array([[b_values[v.name][r] for r in range(m)] for v in variants])
    d = 0.05 * (b - 1) + 0.01 * z
    low = 0.2 + 0.02 * z
    row = next(r for r in rows if r["model"] == variants[0].name and r["phi"] == 0.1)
    brute = np.std([d[0, idx].mean() for idx in draw], ddof=1)
    assert row["error"] == pytest.approx(brute, rel=1e-12)
    assert row["b_error"] == pytest.approx(np.std([b[0, i].mean() for i in draw], ddof=1))
    delta = []
    for idx in draw:
        mean_b, mean_d = b[:, idx].mean(axis=1), d[:, idx].mean(axis=1)
        order = np.argsort(np.r_[1.0, mean_b])
        at = np.interp(1.8, np.r_[1.0, mean_b][order], np.r_[0.0, mean_d][order])
        delta.append(at / (low[idx].mean() / 0.66))
    assert found[0]["delta_omega_m_error"] == pytest.approx(np.std(delta, ddof=1), rel=1e-9)


def test_few_realizations_use_student_t():
    # m = 3, one variant, an exact slope k: Delta Omega_m is linear in the shift, and
    # its Student-t error that of the per-realization 0.8 shift_r / (b - 1) / k.
    results, variants, b_values, references = _study(3, 0.05, 0.2, b=(1.5,), eps=0.01)
    shift_r = np.array([0.05 * (b - 1) for b in b_values["high_cic_0"].values()])
    shift_r += 0.01 * _pattern(3)
    b_values = {"high_cic_0": dict.fromkeys(range(3), 1.5)}  # the measured b, now exact
    v = bias_study.verdicts(results, variants, b_values, references)[0]
    assert v["error_method"] == "student_t"
    assert v["two_sigma_factor"] == pytest.approx(scipy.stats.t.ppf(scipy.stats.norm.cdf(2), 2))
    per_realization = 0.8 * shift_r / 0.5 / (0.2 / 0.66)
    assert v["delta_omega_m"] == pytest.approx(per_realization.mean(), rel=1e-9)
    expected = np.std(per_realization, ddof=1) / math.sqrt(3)
    assert v["delta_omega_m_error"] == pytest.approx(expected, rel=1e-9)
    assert v["slope_error"] == pytest.approx(0.0, abs=1e-12)


def test_the_paper_preset_case_unpaired_with_three_realizations():
    # One tagged model at b ~ 1.7, high and low from distinct seeds.
    results, variants, b_values, references = _study(
        3, 0.05, 0.2, b=(1.7,), eps=0.01, eps_low=0.03, paired=False
    )
    rows = bias_study.sensitivity_rows(results, variants, b_values, references)
    hl = next(r for r in rows if r["comparison"] == "high_minus_low" and r["phi"] == 0.1)
    assert hl["shift"] == pytest.approx(0.2) and not hl["paired"]
    # Every high median exceeds every low one: the rank test's floor, 1 / C(6, 3).
    assert hl["p_value"] == pytest.approx(0.05) and hl["p_floor"] == pytest.approx(0.05)
    # Welch's error of high minus low: the realization medians of high move by 0.02 r
    # (_base), those of low by 0.02 r - 0.03 z_r.
    r = np.arange(3.0)
    welch = math.sqrt(
        np.var(0.02 * r, ddof=1) / 3 + np.var(0.02 * r - 0.03 * _pattern(3), ddof=1) / 3
    )
    assert hl["error"] == pytest.approx(welch, rel=1e-9) and hl["error_method"] == "student_t"
    assert (hl["m"], hl["m_reference"]) == (3, 3)
    (v, _) = bias_study.verdicts(results, variants, b_values, references)
    assert v["extrapolated"] and v["error_method"] == "student_t"
    assert v["delta_omega_m"] == pytest.approx(_expected(0.05, 0.2), rel=1e-9)
    assert v["verdict"] in ("undetermined", "fails")
    assert math.isfinite(v["delta_omega_m_error"]) and v["delta_omega_m_error"] > 0


def test_sign_flip_p_and_its_floor():
    results, variants, b_values, references = _study(6, 0.05, 0.2, eps=0.004, eps_low=0.002)
    rows = bias_study.sensitivity_rows(results, variants, b_values, references)
    shifted = [r for r in rows if r["comparison"] == "biased_minus_unbiased"]
    assert len(shifted) == 3 * (2 * 4 + 1)  # void and structure at 4 phi, delta_phi
    for r in shifted:
        # All six differences positive: only the observed sign pattern reaches the sum.
        assert r["p_value"] == pytest.approx(2.0**-6) and r["p_floor"] == pytest.approx(2.0**-6)
        assert r["shift"] == pytest.approx(0.05 * (r["b_mean"] - 1), rel=1e-9)
    assert {r["phi"] for r in shifted} == {0.05, 0.1, 0.15, 0.2, None}


def test_verdicts_per_kernel_and_per_slicing_setting():
    results, variants, b_values, references = _study(6, 0.05, 0.2, kernels=("cic", "grid"))
    # A second slicing setting: views of high and low, and one cic variant there.
    for model, view in (("high", "high_f1_t2"), ("low", "low_f1_t2"), ("high_cic_1", "c_f1_t2")):
        results = _with_view(results, model, view)
    b_values["c_f1_t2"] = b_values["high_cic_1"]
    variants.append(Variant("c_f1_t2", "high_f1_t2", "cic", 1.0, 1.0, 2))
    references.append(Reference("high_f1_t2", "low_f1_t2", OMEGA_HIGH, OMEGA_LOW, 1.0, 2))
    rows = bias_study.verdicts(results, variants, b_values, references)
    scopes = [
        (r["scope"], r["kernel"], r["smoothing_fraction"], r["thickness_cells"]) for r in rows
    ]
    assert scopes == [
        ("kernel", "cic", 0.5, 1),
        ("kernel", "grid", 0.5, 1),
        ("slicing", "cic", 0.5, 1),
        ("slicing", "cic", 1.0, 2),
    ]
    # Per slicing: the variant common to both settings (cic, nu = 1) alone.
    assert rows[2]["models"] == "high_cic_1" and rows[3]["models"] == "c_f1_t2"
    assert rows[3]["extrapolated"]
    assert rows[3]["delta_omega_m"] == pytest.approx(_expected(0.05, 0.2), rel=1e-9)


def test_write_bias_study_writes_tables_and_figure(tmp_path):
    results, variants, b_values, references = _study(5, 0.05, 0.2, eps=0.003, eps_low=0.002)
    out = bias_study.write_bias_study(tmp_path, results, variants, b_values, references)
    names = sorted(p.name for p in out["tables"] + out["figures"])
    assert names == sorted(
        [f"bias_sensitivity.{e}" for e in ("csv", "md", "tex", "png", "pdf")]
        + [f"bias_verdicts.{e}" for e in ("csv", "md", "tex")]
    )
    for path in out["figures"]:
        assert path.parent == tmp_path / "figures" and path.stat().st_size > 1000
    back = read_csv(tmp_path / "tables" / "bias_sensitivity.csv")
    assert len(back) == len(out["rows"]) == 4 * (2 * 4 + 1)
    assert list(back[0]) == list(bias_study.SENSITIVITY_COLUMNS)
    verdicts = read_csv(tmp_path / "tables" / "bias_verdicts.csv")
    assert [v["verdict"] for v in verdicts] == [v["verdict"] for v in out["verdicts"]]
    assert all("Delta Omega_m" in s for s in out["sentences"])


def test_a_tagged_model_without_its_b_is_refused():
    results, variants, b_values, references = _study(3, 0.05, 0.2)
    del b_values["high_cic_0"]
    with pytest.raises(BullseyeError, match="no measured b for the tagged model"):
        bias_study.verdicts(results, variants, b_values, references)


def test_the_example_config_is_the_study_of_issue_13():
    from pathlib import Path

    from bullseye.study import bias_models
    from bullseye.study import config as cfg

    path = Path(__file__).parents[2] / "examples" / "bias_sensitivity.toml"
    config = cfg.load(path)  # the loader itself: every key is one it knows
    assert config.realizations >= 12 and config.slices.spaces == ("redshift",)
    assert config.simulation.n_side == 128
    assert config.simulation.box_size / config.simulation.n_side == pytest.approx(4 / 3, 1e-4)
    assert {0.05, 0.1, 0.15, 0.2} <= set(config.statistics.filling_factors)
    variants = bias_models.variants(config)
    tagged = {(v.kernel, v.nu, v.slicing) for v in variants if v.parent is not None}
    kernels = ("cic", "painted", "gaussian", "grid")
    assert {(k, nu, (0.5, 1)) for k in kernels for nu in (0.5, 1.0, 1.5)} <= tagged
    settings = {(f, t) for f in (0.5, 1.0) for t in (1, 2, 4)}
    assert {("cic", 1.0, s) for s in settings} <= tagged
    assert len(tagged) == 12 + 5  # nothing else is tagged
    # each tagged variant's parent is the unbiased high model sliced the same way
    by_name = {v.name: v for v in variants}
    for v in variants:
        if v.parent is not None:
            assert by_name[v.parent].parent is None and by_name[v.parent].slicing == v.slicing
    # one paired high/low lever arm per slicing setting
    references = bias_models.references(config)
    assert {r.slicing for r in references} == settings
    assert all(r.paired and (r.omega_high, r.omega_low) == (1.0, 0.34) for r in references)
    for m in config.models:
        if m.tag is not None and m.tag.kernel == "gaussian":
            assert m.tag.radius == pytest.approx(0.6667)
    # the cic subset at other slicings reuses high_biased's tags: no bias task of its own
    assert sum(m.tag is not None for m in config.models) == 12


def test_a_realization_without_structure_paths_is_left_out():
    results, variants, b_values, references = _study(6, 0.05, 0.2, eps=0.004, eps_low=0.002)
    gone = (
        (results["model"] == "high_cic_0")
        & (results["realization"] == 0)
        & (results["filling_factor"] == 0.05)
    )
    results["structure_ratio"] = np.where(gone, np.nan, results["structure_ratio"])
    rows = bias_study.sensitivity_rows(results, variants, b_values, references)
    (row,) = [
        r
        for r in rows
        if (r["model"], r["statistic"], r["phi"]) == ("high_cic_0", "structure_ratio", 0.05)
    ]
    assert (row["m"], row["error_method"]) == (5, "bootstrap")
    shifts = [0.05 * (b_values["high_cic_0"][r] - 1) + 0.004 * z for r, z in enumerate(_pattern(6))]
    assert row["shift"] == pytest.approx(np.mean(shifts[1:]), rel=1e-9)
    assert row["p_floor"] == pytest.approx(2.0**-5)
