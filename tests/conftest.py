"""Test layout: tests/ mirrors src/bullseye/ one folder per stage; shared writers of
foreign snapshot files live in tests/_writers.py, importable from every folder."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """(run directory, manifest) of the tiny preset run through every real task once, with
    its tables, figures and report: the reference that tests of other ways of running it
    (tests/study/test_pipeline.py, test_disk_full.py, tests/inference/test_run_estimate.py)
    compare against. Shared by the session, so read only: a test that writes copies it."""
    from bullseye.study import config, pipeline

    out = tmp_path_factory.mktemp("tiny") / "run"
    manifest = pipeline.run(config.preset("tiny"), out, quiet=True)
    return out, manifest
