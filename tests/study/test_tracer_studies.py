"""The tracer-density and galaxy-bias analyses on synthetic per-slice tables and multipoles
whose lever arms, scatters, shifts and Kaiser beta are known by construction.

A median over slices moves with a constant added to every slice, so a model whose every
slice value is a common base plus o_r has realization medians median(base_r) + o_r: the
lever arm of two such models is the mean of their o_r differences, the scatter that of
their o_r, exactly (floating-point arithmetic only, hence the 1e-12 tolerances).
"""

import math

import numpy as np
import pytest
import scipy.stats

from bullseye.fields.multipoles import Multipoles, kaiser_ratio
from bullseye.study.tracer_studies import (
    DensityPair,
    Reference,
    Variant,
    density_rows,
    galaxy_shift_rows,
    kaiser_f,
    kaiser_shift_rows,
    omega_shift,
    omega_verdict,
)

AXES = ("x", "y", "z")
N_SLICES = 5
FILLING_FACTORS = (0.05, 0.1, 0.15)
OMEGA_HIGH, OMEGA_LOW = 1.0, 0.34


def _base(r, a, j, phi):
    # differs by slice, axis and realization, so that medians are not trivial
    return 1.0 + 0.3 * phi + 0.02 * r + 0.01 * ((7 * j + 3 * a) % N_SLICES) - 0.004 * a


def _table(offsets):
    """Per-slice table: model -> {r: o_r} added to every slice value of the base."""
    rows = []
    for model, per_r in offsets.items():
        for r, o in per_r.items():
            for a, axis in enumerate(AXES):
                for j in range(N_SLICES):
                    for phi in FILLING_FACTORS:
                        base = _base(r, a, j, phi)
                        rows.append((model, "redshift", r, axis, j, phi, base + o, 2 * base - o, o))
    names = ("model", "space", "realization", "axis", "slice", "filling_factor")
    names += ("void_ratio", "structure_ratio", "delta_phi")
    return {n: np.array(c) for n, c in zip(names, zip(*rows, strict=True), strict=True)}


def _base_median(r, phi):
    return float(np.median([_base(r, a, j, phi) for a in range(3) for j in range(N_SLICES)]))


def test_density_rows_lever_arm_and_scatter():
    high = {0: 0.30, 1: 0.26, 2: 0.35, 3: 0.29}
    low = {0: 0.10, 1: 0.12, 2: 0.07, 3: 0.13}
    results = _table({"h": high, "l": low})
    rows = density_rows(results, [DensityPair("p", "h", "l", OMEGA_HIGH, OMEGA_LOW)])
    assert {(r["statistic"], r["phi"]) for r in rows} == {
        (s, p) for s in ("void_ratio", "structure_ratio") for p in (0.05, 0.1, 0.15)
    }
    d = np.array([high[r] - low[r] for r in range(4)])
    for row in rows:
        sign = 1 if row["statistic"] == "void_ratio" else -1  # structure: 2 base - o
        scale = 1 if sign == 1 else 2
        medians = np.array([scale * _base_median(r, row["phi"]) for r in range(4)])
        a = medians + sign * np.array([high[r] for r in range(4)])
        b = medians + sign * np.array([low[r] for r in range(4)])
        one_box = math.sqrt((np.var(a, ddof=1) + np.var(b, ddof=1)) / 2)
        assert row["high_median"] == pytest.approx(a.mean(), abs=1e-12)
        assert row["high_scatter"] == pytest.approx(np.std(a, ddof=1), abs=1e-12)
        assert row["lever_arm"] == pytest.approx(sign * d.mean(), abs=1e-12)
        assert row["lever_arm_error"] == pytest.approx(np.std(d, ddof=1) / 2, abs=1e-12)
        assert row["one_box_sigma"] == pytest.approx(one_box, abs=1e-12)
        assert row["omega_m_one_box"] == pytest.approx(one_box / d.mean() * 0.66, rel=1e-10)
        assert row["carries_information"] == (d.mean() > 2 * one_box)
        assert row["m"] == 4
    # the lever arm (0.195) is over 3 one-box sigmas here: the density carries information
    assert rows[0]["carries_information"]


def test_density_rows_no_information_when_scatter_dominates():
    high = {0: 0.30, 1: -0.20, 2: 0.25, 3: -0.15}
    low = {0: 0.0, 1: 0.02, 2: -0.01, 3: 0.01}
    rows = density_rows(_table({"h": high, "l": low}), [DensityPair("p", "h", "l", 1.0, 0.34)])
    assert not any(r["carries_information"] for r in rows)


def test_omega_shift_proportional_shifts_have_no_error():
    """A variant that moves the statistic by a fixed fraction q of each box's lever arm
    shifts Omega_m by exactly q (Omega_high - Omega_low), with zero propagated error."""
    lever = np.array([0.14, 0.12, 0.17, 0.15])
    row = omega_shift(0.1 * lever, lever, 0.66)
    assert row["delta_omega_m"] == pytest.approx(0.066, rel=1e-12)
    assert row["delta_omega_m_error"] == pytest.approx(0.0, abs=1e-12)
    assert row["error_method"] == "student_t" and row["m"] == 4
    # Student t with 3 degrees of freedom at the normal 2 sigma probability
    assert row["two_sigma_factor"] == pytest.approx(
        scipy.stats.t.ppf(scipy.stats.norm.cdf(2.0), 3), rel=1e-12
    )


def test_omega_shift_first_order_error_against_a_numerical_derivative():
    """The propagated error is that of Delta = L mean(s) / mean(c), linearised per
    realization: compared with a central-difference gradient of that function."""
    s = np.array([0.01, -0.02, 0.015, 0.0])
    c = np.array([0.14, 0.12, 0.17, 0.15])
    row = omega_shift(s, c, 0.66)

    def delta(x):
        return 0.66 * np.mean(x[:4]) / np.mean(x[4:])

    x0, h = np.concatenate([s, c]), 1e-7
    grad = np.array([(delta(x0 + h * e) - delta(x0 - h * e)) / (2 * h) for e in np.eye(8)])
    # per realization r, Delta moves by grad_s[r] ds_r + grad_c[r] dc_r; the deviations of
    # (s_r, c_r) from their means, times m, give the per-realization terms g_r
    g = 4 * (grad[:4] * (s - s.mean()) + grad[4:] * (c - c.mean()))
    expected = np.std(g, ddof=1) / 2
    assert row["delta_omega_m"] == pytest.approx(delta(x0), rel=1e-12)
    assert row["delta_omega_m_error"] == pytest.approx(expected, rel=1e-6)  # the difference step


def test_omega_shift_bootstrap_against_a_loop():
    rng = np.random.default_rng(3)
    s, c = rng.normal(0.01, 0.01, 8), rng.normal(0.14, 0.01, 8)
    s[2] = np.nan  # a realization without the variant is left out of both
    draw = rng.integers(0, 8, (400, 8))
    row = omega_shift(s, c, 0.66, draw)
    keep = np.isfinite(s)
    loop = []
    for d in draw:
        k = d[keep[d]]
        loop.append(0.66 * s[k].mean() / c[k].mean())
    assert row["error_method"] == "bootstrap" and row["m"] == 7
    assert row["delta_omega_m"] == pytest.approx(0.66 * s[keep].mean() / c[keep].mean())
    assert row["delta_omega_m_error"] == pytest.approx(np.std(loop, ddof=1), rel=1e-12)


@pytest.mark.parametrize(
    ("q", "noise", "verdict"),
    [(0.01, 0.0, "holds"), (0.5, 0.0, "fails"), (0.1, 0.05, "undetermined")],
)
def test_omega_verdict_rule(q, noise, verdict):
    lever = np.array([0.14, 0.12, 0.17, 0.15, 0.13, 0.16])
    z = np.array([1.0, -1.0, 0.5, -0.5, 0.0, 0.0])
    s = q * lever + noise * z
    draw = np.random.default_rng(0).integers(0, 6, (2000, 6))
    row = omega_shift(s, lever, 0.66, draw)
    assert omega_verdict(row)[0] == verdict


def test_omega_verdict_one_realization_gives_no_verdict():
    row = omega_shift([0.01], [0.14], 0.66)
    assert row["error_method"] == "none"
    assert omega_verdict(row)[0] == "no verdict (one realization)"


def test_galaxy_shift_rows():
    """A variant = fiducial + 0.02 in every box; fiducial high minus low = lever_r."""
    lever = {0: 0.30, 1: 0.26, 2: 0.35, 3: 0.29}
    results = _table(
        {
            "fid": {r: 0.0 for r in lever},
            "var": {r: 0.02 for r in lever},
            "fid_low": {r: -lever[r] for r in lever},
        }
    )
    ref = Reference("fid", "fid_low", OMEGA_HIGH, OMEGA_LOW)
    rows = galaxy_shift_rows(results, [Variant("var", "fid", "hod")], {"fid": ref})
    void = [r for r in rows if r["statistic"] == "void_ratio"]
    assert len(void) == 3 and len(rows) == 7  # 2 ratios x 3 phi, delta_phi
    slope = np.mean(list(lever.values())) / 0.66
    for row in void:
        assert row["shift"] == pytest.approx(0.02, abs=1e-12)
        assert row["slope"] == pytest.approx(slope, rel=1e-12)
        assert row["delta_omega_m"] == pytest.approx(0.02 / slope, rel=1e-12)
    structure = [r for r in rows if r["statistic"] == "structure_ratio"]
    assert all(r["shift"] == pytest.approx(-0.02, abs=1e-12) for r in structure)


def _poles(beta, axis, amplitude=1.0e4):
    k = (np.arange(6) + 1) * 2 * np.pi / 170.667
    p0 = amplitude * np.exp(-k / 0.1)
    ratio = kaiser_ratio(beta)
    noise = np.where(k > 0.1, 5.0, 1.0)  # shells above 0.1 h/Mpc must not enter
    return Multipoles(
        k, p0, ratio * p0 * noise, 0 * p0, np.arange(6) * 10 + 6, np.zeros((6, 3, 3)),
        math.nan, True, 170.667, 128, axis,
    )  # fmt: skip


def test_kaiser_f_recovers_beta():
    poles = {a: _poles(0.45, i) for i, a in enumerate(AXES)}
    beta, f = kaiser_f(poles, b_cross=1.8)
    assert beta == pytest.approx(0.45, abs=1e-9)  # brentq's xtol
    assert f == pytest.approx(0.45 * 1.8, abs=1e-8)


def test_kaiser_shift_rows():
    lever = {0: 0.4, 1: 0.45, 2: 0.5}
    f_values = {
        "fid": {r: 1.0 for r in lever},
        "fid_low": {r: 1.0 - lever[r] for r in lever},
        "var": {r: 1.03 for r in lever},
    }
    ref = Reference("fid", "fid_low", OMEGA_HIGH, OMEGA_LOW)
    (row,) = kaiser_shift_rows(f_values, [Variant("var", "fid", "hod")], {"fid": ref})
    assert row["shift"] == pytest.approx(0.03, abs=1e-12)
    assert row["delta_omega_m"] == pytest.approx(0.03 / (0.45 / 0.66), rel=1e-12)
    assert row["error_method"] == "student_t" and row["m"] == 3


def test_the_density_study_example_plans_paired_slicings():
    """examples/density_study.toml: every HOD variant is sliced as its fiducial (the same
    n_g, so the same slicing rule), and each n_g's high and low models alike, so the
    analysis compares like with like."""
    from pathlib import Path

    from bullseye.study.config import load
    from bullseye.study.tasks import plan

    config = load(Path(__file__).parents[2] / "examples" / "density_study.toml")
    assert config.realizations == 12
    slicing = {
        t.params["model"]: (t.params["thickness"], t.params.get("extra_smoothing", 0.0))
        for t in plan(config).values()
        if t.kind == "slices" and t.params["realization"] == 0
    }
    for name in slicing:
        if name.startswith("high_hod_n") and name.count("_") > 2:
            fiducial = "_".join(name.split("_")[:3])
            assert slicing[name] == slicing[fiducial], name
        fiducial_hod = name.startswith("high_hod_n") and name.count("_") == 2
        if name.startswith("high_n") or fiducial_hod:
            assert slicing[name] == slicing["low" + name[4:]], name
    # the sparsest tracers get the rule's thick, wide slices (docs/science.md sec. 3.5)
    assert slicing["high_n3em4"][0] > 6 and slicing["high_n3em4"][1] > 12
