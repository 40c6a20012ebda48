import math
import shutil

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.inference.kaiser import study_kaiser_betas
from bullseye.inference.summaries import (
    STATISTIC_SETS,
    SUMMARY_NAMES,
    parse_name,
    set_indices,
    slice_summaries,
    study_summaries,
    summary_units,
)
from bullseye.study import rundir
from bullseye.study.collect import slice_results
from bullseye.study.tasks import plan

PHIS = (0.05, 0.1, 0.15, 0.2)


def test_names_units_and_sets():
    names = SUMMARY_NAMES(PHIS)
    assert names[:4] == tuple(f"void_ratio_phi{p:g}" for p in PHIS)
    assert names[4:8] == tuple(f"structure_ratio_phi{p:g}" for p in PHIS)
    assert names[8:] == ("delta_phi", "kaiser_beta")
    assert all(parse_name(n)[1] in (*PHIS, None) for n in names)
    assert all(u.startswith("dimensionless") for u in summary_units(names))
    assert list(set_indices(names, "paths")) == list(range(8))
    assert list(set_indices(names, "delta_phi")) == [8]
    assert list(set_indices(names, "kaiser")) == [9]
    assert list(set_indices(names, "bullseye")) == list(range(9))
    assert list(set_indices(names, "joint")) == list(range(10))
    assert set(STATISTIC_SETS) == {"paths", "delta_phi", "kaiser", "bullseye", "joint"}
    with pytest.raises(BullseyeError, match="unknown statistic set"):
        set_indices(names, "all")
    with pytest.raises(BullseyeError, match="not a summary component"):
        parse_name("void_ratio")


def _brute_force_median(table, model, realization, name):
    """The median over the per-slice rows of one box, by a loop over the table."""
    statistic, phi = parse_name(name)
    first_phi = min(float(p) for p in table["filling_factor"])
    values = []
    for i in range(len(table["model"])):
        if table["model"][i] != model or int(table["realization"][i]) != realization:
            continue
        row_phi = float(table["filling_factor"][i])
        if (phi is None and row_phi != first_phi) or (
            phi is not None and abs(row_phi - phi) > 1e-12
        ):
            continue  # delta_phi is one value per slice, repeated on its rows
        if math.isfinite(table[statistic][i]):
            values.append(float(table[statistic][i]))
    return float(np.median(values)) if values else math.nan


def test_study_summaries_are_the_per_box_medians_of_the_slice_table(tiny_study, tmp_path):
    run_dir, config = tiny_study
    run_dir = shutil.copytree(run_dir, tmp_path / "run")
    summaries = study_summaries(run_dir, config)
    assert list(summaries) == ["high", "high_biased", "low"]
    table = slice_results(run_dir, plan(config))
    betas = study_kaiser_betas(run_dir, config)
    for model, s in summaries.items():
        assert s.names == SUMMARY_NAMES(PHIS) and s.values.shape == (2, len(s.names))
        assert list(s.realizations) == [0, 1]
        for i, r in enumerate(s.realizations):
            expected = [_brute_force_median(table, model, int(r), n) for n in s.names[:-1]]
            expected.append(betas[(model, int(r))]["beta"])
            np.testing.assert_array_equal(s.values[i], expected)
            assert s.seeds[i] == config.seed_for(model, int(r))
            assert s.tracer_density[i] == betas[(model, int(r))]["number_density"]
        assert s.parameters == {
            "omega_m": config.model(model).particles.omega_m,
            "omega_lambda": config.model(model).particles.omega_lambda,
            "sigma8": config.model(model).particles.sigma8,
        }
    for r in (0, 1):
        record = rundir.read_record(run_dir / f"bias/high_biased_r{r}.npz.done")
        assert summaries["high_biased"].b[r] == record["result"]["b_sigma8"]
        assert summaries["high_biased"].nu[r] == 1.0
    np.testing.assert_array_equal(summaries["high"].b, [1.0, 1.0])
    # tagged with high's particles: its seeds, and its tracers are fewer
    np.testing.assert_array_equal(summaries["high_biased"].seeds, summaries["high"].seeds)
    assert np.all(summaries["high_biased"].tracer_density < summaries["high"].tracer_density)


def test_unfinished_statistics_give_nan(tiny_study, tmp_path):
    run_dir, config = tiny_study
    run_dir = shutil.copytree(run_dir, tmp_path / "run")
    for axis in "xyz":  # realization 1 of low has no statistics yet
        (run_dir / f"statistics/low_redshift_{axis}_r1.npz.done").unlink()
    summaries = study_summaries(run_dir, config, models=["low"], kaiser=False)
    values = summaries["low"].values
    assert np.all(np.isfinite(values[0, :-1])) and np.all(np.isnan(values[1]))
    assert np.all(np.isnan(values[:, -1]))  # kaiser=False
    with pytest.raises(BullseyeError, match="not a model of the study"):
        study_summaries(run_dir, config, models=["nobody"])


def test_slice_files_give_the_study_summaries(tiny_study):
    run_dir, config = tiny_study
    study = study_summaries(run_dir, config, models=["high"], kaiser=False)["high"]
    paths = [run_dir / f"slices/high_redshift_{a}_r{r}.h5" for r in (0, 1) for a in "xyz"]
    from_files = slice_summaries(
        paths, PHIS, path_stride=config.statistics.path_stride, realizations=[0, 0, 0, 1, 1, 1]
    )
    assert from_files.names == study.names
    np.testing.assert_array_equal(from_files.realizations, [0, 1])
    # measured again from the files, as the study measured them: the same numbers
    np.testing.assert_array_equal(from_files.values[:, :-1], study.values[:, :-1])
    assert np.all(np.isnan(from_files.values[:, -1])) and np.all(np.isnan(from_files.b))
    # without labels each file is a box of its own (the study's files name no snapshot)
    assert slice_summaries(paths[:2], PHIS, path_stride=2).values.shape == (2, 10)
