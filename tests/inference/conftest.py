"""A tiny study shared by the inference tests: the tiny preset's three models (high, its
tagged subset high_biased, low) at 2 realizations, redshift space only, the summaries'
filling factors. Its statistics run once per session (seconds, after numba's compile)."""

import pytest

from _inference import TINY_GRID
from bullseye.study import config as config_module
from bullseye.study import pipeline

TINY_STUDY = {
    "preset": "tiny",
    "realizations": 2,
    "slices": {"spaces": ["redshift"]},
    "statistics": {"filling_factors": [0.05, 0.1, 0.15, 0.2], "test_filling_factor": 0.1},
}


@pytest.fixture(scope="session")
def tiny_study(tmp_path_factory):
    """(run directory, RunConfig) of the finished tiny study (no tables or figures)."""
    config = config_module.from_dict(dict(TINY_STUDY))
    out = tmp_path_factory.mktemp("inference") / "run"
    pipeline.run(config, out, quiet=True, collect=False)
    return out, config


@pytest.fixture(scope="session")
def tiny_grid(tmp_path_factory):
    """(root, calibration config path, calibration file path) of the tiny grid, made once."""
    from bullseye.inference.calibrate import calibrate

    root = tmp_path_factory.mktemp("tiny_grid")
    config = root / "calibration.toml"
    config.write_text(TINY_GRID)
    # without the precision table (a minute and more): tests/inference/test_chain.py makes
    # a small one of its own
    return root, config, calibrate(config, root / "grid", quiet=True, precision=False)
