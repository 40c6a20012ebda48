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


#: The modules of the longest tests (docs/benchmarks.md, "the slowest 15"), collected first:
#: pytest-xdist hands tests out in collection order, so a long test collected last leaves the
#: other workers idle at the end (longest first is the classic remedy). The order within a
#: module, and of every other module, is kept.
FIRST = (
    "inference/test_galaxy_challenge.py",
    "study/test_pipeline.py",
    "inference/test_outside_models.py",
    "study/test_golden.py",
    "study/test_disk_full.py",
    "inference/test_chain.py",
    "survey/test_plane_parallel.py",
)


def pytest_collection_modifyitems(session, config, items):
    root = Path(__file__).parent
    rank = {name: i for i, name in enumerate(FIRST)}

    def key(item):
        try:
            name = Path(str(item.fspath)).relative_to(root).as_posix()
        except ValueError:  # a test outside tests/ (none today)
            return len(FIRST)
        return rank.get(name, len(FIRST))

    items.sort(key=key)  # stable
