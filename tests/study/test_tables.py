import math

import numpy as np
import pytest

from bullseye.study import tables

COLUMNS = (
    "void_mean_los_cells",
    "void_mean_transverse_cells",
    "structure_mean_los_cells",
    "structure_mean_transverse_cells",
    "spanning_phi_los",
    "spanning_phi_transverse",
)


@pytest.fixture
def stats():
    import bullseye.stats.ensemble

    return bullseye.stats.ensemble


#: Synthetic truth: void ratio and delta_phi per (model, space), in the paper's directions.
VOID_RATIO = {
    ("high", "redshift"): 1.35,
    ("high_biased", "redshift"): 1.33,
    ("low", "redshift"): 1.12,
}
DELTA_PHI = {
    ("high", "redshift"): 0.08,
    ("high_biased", "redshift"): 0.03,
    ("low", "redshift"): 0.05,
}


def synthetic_results(realizations=2, n_slices=12, phis=(0.05, 0.1, 0.15), seed=1):
    """A per-slice table as collect_outputs builds it, with known medians."""
    rng = np.random.default_rng(seed)
    rows = {
        k: []
        for k in ("model", "space", "realization", "axis", "slice", "filling_factor", *COLUMNS)
    }
    for model in ("high", "high_biased", "low"):
        for space in ("real", "redshift"):
            for r in range(realizations):
                for axis in "xyz":
                    for s in range(n_slices):
                        dphi = DELTA_PHI.get((model, space), 0.0) + 0.01 * rng.normal()
                        ratio0 = VOID_RATIO.get((model, space), 1.0)
                        for phi in phis:
                            ratio = ratio0 + 0.05 * rng.normal()
                            for k, v in zip(rows, (model, space, r, axis, s, phi), strict=False):
                                rows[k].append(v)
                            rows["void_mean_transverse_cells"].append(10.0)
                            rows["void_mean_los_cells"].append(10.0 * ratio)
                            rows["structure_mean_transverse_cells"].append(4.0)
                            rows["structure_mean_los_cells"].append(
                                np.nan if s == 0 else 4.0 * (1 + 0.05 * rng.normal())
                            )
                            rows["spanning_phi_transverse"].append(0.45)
                            rows["spanning_phi_los"].append(0.45 + dphi)
    results = {k: np.array(v) for k, v in rows.items()}
    results["void_ratio"] = results["void_mean_los_cells"] / results["void_mean_transverse_cells"]
    results["structure_ratio"] = (
        results["structure_mean_los_cells"] / results["structure_mean_transverse_cells"]
    )
    results["delta_phi"] = results["spanning_phi_los"] - results["spanning_phi_transverse"]
    return results


def test_wilcoxon_rows_cover_the_paper_and_follow_the_contract(stats):
    results = synthetic_results()
    rows = tables.paper_tests(results, 0.1)
    assert all(tuple(r) == tables.WILCOXON_COLUMNS for r in rows)
    by = {
        (int(r["table"]), r["statistic"], r["model_a"], r["space_a"], r["model_b"], r["space_b"]): r
        for r in rows
    }
    # Every published P value has its row.
    assert set(tables.PAPER_P_VALUES) <= set(by)
    t1 = by[1, "wilcoxon", "high", "redshift", "low", "redshift"]
    assert t1["phi"] == 0.1 and t1["n_a"] == t1["n_b"] == 72
    assert t1["p_value"] < 1e-10 and t1["p_value_paper_is_upper_bound"] is True
    assert t1["p_value_paper"] == 1e-7
    # The paper's value that is a number, not a bound.
    t1b = by[1, "wilcoxon", "high", "redshift", "high_biased", "redshift"]
    assert t1b["p_value_paper"] == 0.1118 and t1b["p_value_paper_is_upper_bound"] is False
    # Paired test where the samples share particles, none where they do not.
    assert (1, "signed_rank", "high", "redshift", "high_biased", "redshift") in by
    assert not any(k[1] == "signed_rank" and "low" in (k[2], k[4]) and k[0] != 2 for k in by)
    signed = by[1, "signed_rank", "high", "redshift", "high_biased", "redshift"]
    assert signed["p_value_paper"] is None and signed["n_a"] == signed["n_b"] == 72
    # Table 2 on delta_phi: one value per slice, redshift above real for every model.
    t2 = by[2, "wilcoxon", "low", "redshift", "low", "real"]
    assert t2["phi"] is None and t2["n_a"] == 72 and t2["p_value"] < 1e-10
    # Table 3 in the synthetic truth's direction: biased below low, as the paper found.
    assert by[3, "wilcoxon", "high_biased", "redshift", "low", "redshift"]["p_value"] > 0.99
    # Realization level: 2 runs a side, floors 1/C(4, 2) unpaired and 2^-2 paired, neither
    # below 5%: undetermined, whatever the data.
    t1r = by[1, "rank_sum_realizations", "high", "redshift", "low", "redshift"]
    assert t1r["unit"] == "realizations" and t1r["n_a"] == t1r["n_b"] == 2
    assert t1r["p_floor"] == 1 / math.comb(4, 2) and t1r["p_value"] == t1r["p_floor"]
    assert t1r["verdict"] == "undetermined (floor 0.167)" and t1r["p_value_paper"] is None
    t2r = by[2, "sign_flip_realizations", "low", "redshift", "low", "real"]
    assert t2r["p_floor"] == 0.25 and t2r["verdict"] == "undetermined (floor 0.25)"
    # Slice-level rows carry no floor, t-test or verdict; no signed-rank across spaces.
    assert all(math.isnan(r["p_floor"]) for r in rows if r["unit"] == "slices")
    assert not any(k[1] == "signed_rank" and k[3] != k[5] for k in by)


def test_medians_percolation_and_bias_tables(stats):
    results = synthetic_results()
    rows = tables.path_ratio_medians(results)
    assert all(tuple(r) == tables.PATH_RATIO_COLUMNS for r in rows)
    high = next(
        r
        for r in rows
        if (r["space"], r["model"], r["kind"], r["phi"]) == ("redshift", "high", "void", 0.1)
    )
    # 72 slices with scatter 0.05: the median lies within ~4 errors of the truth.
    assert high["n_slices"] == 72 and abs(high["median"] - 1.35) < 4 * high["median_error"]
    assert high["lo68"] < high["median"] < high["hi68"]
    structure = next(r for r in rows if r["kind"] == "structure")
    assert structure["n_slices"] == 66  # slice 0 of each box has no structure path
    perc = tables.percolation(results)
    assert all(tuple(r) == tables.PERCOLATION_COLUMNS for r in perc)
    p = next(r for r in perc if (r["space"], r["model"]) == ("redshift", "high"))
    assert p["n_slices"] == 72 and abs(p["median_delta_phi"] - 0.08) < 0.005
    assert abs(p["median_phi_l"] - p["median_phi_t"] - 0.08) < 0.005
    measures = {
        0: {"tagged_fraction": 0.16, "b_sigma8": 1.7, "b_power": 1.75, "kernel": "cic"},
        1: {"tagged_fraction": 0.15, "b_sigma8": 1.5, "b_power": 1.55},  # before kernels
    }
    bias = tables.bias_rows(measures, 1.0)
    assert all(tuple(r) == tables.BIAS_COLUMNS for r in bias)
    assert bias[0] == {
        "realization": 0,
        "nu": 1.0,
        "kernel": "cic",
        "tagged_fraction": 0.16,
        "b_sigma8": 1.7,
        "b_power": 1.75,
        "b_paper": 1.8,
    }
    assert bias[1]["kernel"] is None


@pytest.mark.parametrize("realizations", [1, 3, 6])
def test_realization_errors_of_the_medians_are_realization_error_called_directly(realizations):
    from bullseye.stats.realizations import realization_error

    results = synthetic_results(realizations=realizations, n_slices=4)
    rows = tables.path_ratio_medians(results)
    method = {1: "none", 3: "student_t", 6: "bootstrap"}[realizations]
    for r in rows:
        mask = (
            (results["model"] == r["model"])
            & (results["space"] == r["space"])
            & np.isclose(results["filling_factor"], r["phi"])
        )
        direct = realization_error(
            results[f"{r['kind']}_ratio"][mask],
            results["realization"][mask],
            tables.BOOTSTRAP_RESAMPLES,
            tables.BOOTSTRAP_SEED,
        )
        assert r["error_method"] == direct["method"] == method
        assert r["m_realizations"] == realizations
        for ours, theirs in (("error_realizations", "error"), ("lo68_realizations", "lo68")):
            assert r[ours] == direct[theirs] or (math.isnan(r[ours]) and math.isnan(direct[theirs]))
        assert r["hi68_realizations"] == direct["hi68"] or realizations == 1
        assert r["median"] == direct["median"]
    # Percolation: the same error of median delta_phi.
    for p in tables.percolation(results):
        mask = (
            (results["model"] == p["model"])
            & (results["space"] == p["space"])
            & (results["filling_factor"] == 0.05)
        )
        direct = realization_error(
            results["delta_phi"][mask],
            results["realization"][mask],
            tables.BOOTSTRAP_RESAMPLES,
            tables.BOOTSTRAP_SEED,
        )
        assert p["error_method_delta_phi"] == direct["method"]
        assert p["m_realizations_delta_phi"] == realizations
        assert p["error_realizations_delta_phi"] == direct["error"] or realizations == 1


def test_writers_csv_markdown_latex(tmp_path, stats):
    rows = tables.paper_tests(synthetic_results(), 0.1)
    paths = tables.write_table(tmp_path, "wilcoxon", tables.WILCOXON_COLUMNS, rows, "Tests 100%")
    assert [p.name for p in paths] == ["wilcoxon.csv", "wilcoxon.md", "wilcoxon.tex"]
    back = tables.read_csv(tmp_path / "wilcoxon.csv")
    assert tuple(back[0]) == tables.WILCOXON_COLUMNS and len(back) == len(rows)
    assert float(back[0]["p_value"]) == rows[0]["p_value"]  # exact round trip
    assert {r["p_value_paper_is_upper_bound"] for r in back} == {"true", "false", ""}
    assert back[0]["phi"] == "0.1"
    md = (tmp_path / "wilcoxon.md").read_text()
    assert md.count("\n| ") == len(rows) + 1
    tex = (tmp_path / "wilcoxon.tex").read_text()
    assert r"p\_value" in tex and r"100\%" in tex and tex.count(r"\\") == len(rows) + 1
    assert not list(tmp_path.glob(".*"))


def _register_test_statistics(monkeypatch):
    """A per-filling-factor and a per-slice statistic of the tests' own, registered for one test."""
    from bullseye.stats import registry

    monkeypatch.setattr(registry, "STATISTICS", dict(registry.STATISTICS))
    registry.register(
        registry.Statistic(
            "void_difference",
            lambda c: c["void_mean_los_cells"] - c["void_mean_transverse_cells"],
            per_filling_factor=True,
            unit="cells, mean void path along the line of sight minus across",
            description="a test statistic (not the paper's)",
            label="void path difference",
        )
    )
    registry.register(
        registry.Statistic(
            "spanning_mean",
            lambda c: 0.5 * (c["spanning_phi_los"] + c["spanning_phi_transverse"]),
            per_filling_factor=False,
            unit="dimensionless filling factor, mean of line of sight and transverse",
            description="a test statistic (not the paper's)",
        )
    )
    return registry


def test_a_registered_statistic_is_picked_up_by_the_tables(monkeypatch):
    registry = _register_test_statistics(monkeypatch)
    results = synthetic_results()
    results.update(registry.derive(results))  # as pipeline.slice_results does
    # Median table: rows of the new kind, with the medians of its values (10 * (ratio - 1)).
    rows = tables.path_ratio_medians(results)
    new = [r for r in rows if r["kind"] == "void_difference"]
    assert len(new) == len([r for r in rows if r["kind"] == "void"]) == 2 * 3 * 3
    high = next(r for r in new if (r["space"], r["model"], r["phi"]) == ("redshift", "high", 0.1))
    # 72 slices with scatter 10 * 0.05: the median lies within ~4 errors of the truth.
    assert abs(high["median"] - 3.5) < 4 * high["median_error"]
    assert high["n_slices"] == 72
    # Percolation table: the new per-slice statistic's columns, after delta_phi's.
    columns = tables.percolation_columns()
    assert columns[: len(tables.PERCOLATION_COLUMNS)] == tables.PERCOLATION_COLUMNS
    assert columns[len(tables.PERCOLATION_COLUMNS) :] == (
        "median_spanning_mean",
        "lo68_spanning_mean",
        "hi68_spanning_mean",
        "n_slices_spanning_mean",
        "error_realizations_spanning_mean",
        "error_method_spanning_mean",
        "m_realizations_spanning_mean",
    )
    perc = tables.percolation(results)
    assert all(tuple(r) == columns for r in perc)
    p = next(r for r in perc if (r["space"], r["model"]) == ("redshift", "high"))
    assert abs(p["median_spanning_mean"] - (0.45 + 0.08 / 2)) < 0.005
    assert p["lo68_spanning_mean"] < p["median_spanning_mean"] < p["hi68_spanning_mean"]
    assert p["n_slices_spanning_mean"] == 72
    # And a study's comparison of it.
    from bullseye.study.comparisons import Comparison, comparison_rows

    c = Comparison("mine", "spanning_mean", "high", "redshift", "low", "redshift")
    wilcoxon, _ks, _realizations = comparison_rows(results, [c])
    assert wilcoxon["n_a"] == 72 and wilcoxon["p_value"] < 1e-10  # 0.49 against 0.475
