"""The study's comparisons and their pairing come from the config's models, not by hand."""

import numpy as np
from test_tables import synthetic_results

from bullseye.study import config as cfg
from bullseye.study.collect import study_comparisons
from bullseye.study.comparisons import comparison_rows


def _paired_tests(comparisons):
    return {(c.model_a, c.model_b) for c in comparisons if c.paired and c.model_a != c.model_b}


def test_paper_comparisons_are_paired_by_provenance():
    results = synthetic_results()
    quick = cfg.preset("quick")
    assert _paired_tests(study_comparisons(quick, results)) == {("high", "high_biased")}
    shared = cfg.from_dict({"share_seeds": True})  # the old key: high and low share seeds
    assert _paired_tests(study_comparisons(shared, results)) == {
        ("high", "high_biased"),
        ("high", "low"),
        ("high_biased", "low"),
    }


def test_listed_comparisons_follow_the_papers_and_make_rows():
    results = synthetic_results()
    listed = cfg.from_dict(
        {
            "comparisons": [
                {
                    "table": "mine",
                    "statistic": "void_ratio",
                    "model_a": "high",
                    "model_b": "low",
                    "filling_factor": 0.1,
                }
            ]
        }
    )
    comparisons = study_comparisons(listed, results)
    paper = study_comparisons(cfg.preset("quick"), results)
    assert comparisons[: len(paper)] == paper
    assert comparisons[len(paper) :] == list(listed.comparisons)
    rows = [r for r in comparison_rows(results, comparisons) if r["table"] == "mine"]
    # high vs low: not paired; slice-level tests, then the rank-sum over realizations.
    assert [r["statistic"] for r in rows] == ["wilcoxon", "ks", "rank_sum_realizations"]
    # The synthetic high ensemble has the larger void ratio (1.35 against 1.12).
    assert rows[0]["p_value"] < 1e-6 and np.isfinite(rows[1]["p_value"])


def test_pairs_paper_keeps_only_the_papers_pairs_and_table_2_per_model():
    results = synthetic_results()
    extra = np.where(results["model"] == "low", "low_flat", results["model"])
    both = {k: np.concatenate([v, v if k != "model" else extra]) for k, v in results.items()}
    models = [
        {"name": "high", "omega_m": 1.0},
        {"name": "high_biased", "tag": {"of": "high"}},
        {"name": "low", "omega_m": 0.34},
        {"name": "low_flat", "omega_m": 0.34, "omega_lambda": 0.66},
    ]
    every = study_comparisons(cfg.from_dict({"models": models}), both)
    paper = study_comparisons(
        cfg.from_dict({"models": models, "statistics": {"pairs": "paper"}}), both
    )
    pairs = {(c.table, c.model_a, c.model_b) for c in paper}
    assert {p for p in pairs if p[0] in "13"} == {
        (t, a, b)
        for t in "13"
        for a, b in (("high", "low"), ("high_biased", "low"), ("high", "high_biased"))
    }
    assert {a for t, a, _ in pairs if t == "2"} == {"high", "high_biased", "low", "low_flat"}
    assert any("low_flat" in (c.model_a, c.model_b) and c.table != "2" for c in every)
