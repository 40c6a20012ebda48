"""The tables of the tiny and quick presets, bit for bit.

The hashes below were taken at commit 8dd5cbf, before the study was reorganised into a list
of models (issue 12), with ``bullseye run --preset tiny`` and ``--preset quick``. The
reorganisation changes no science, and neither may any later change that does not mean to:
a changed hash is a changed result. A change that means to change results updates these
constants in the same commit and says why.
"""

import hashlib

import pytest

from bullseye.pipeline import run
from bullseye.study import config as cfg

#: sha256 of every tables/*.csv, taken at 8dd5cbf.
GOLDEN = {
    "tiny": {
        "bias.csv": "d9ad71f6de603b5bfd7471b9de529f03c44436dbb7f5c3b15352a58296a319ec",
        "path_ratio_medians.csv": (
            "8b7d91f5dea2431440b468c86b3abd4a5aee172a86b56ed9a0bafff54f586093"
        ),
        "percolation.csv": "8c39bda905290b6764dd3fd88725ea6772e6dc0e57bd323ad2f406d4df9e96fc",
        "wilcoxon.csv": "88b35fe94f2cc89d6277239295bbb7a8ea493122890a3caae44e7b2a56414a35",
    },
    "quick": {
        "bias.csv": "9bb1f8c30b91773cad97b99c4fef43257552015d3aa88c1f18ac950810287ebe",
        "path_ratio_medians.csv": (
            "8e4a01f3073fbc44ff88b89341e671d51d918e728e973a52342371e8e606220e"
        ),
        "percolation.csv": "affb9c0f4bed571729be1f6b017bab26bc2267cc88adf528a699bccd42022b4d",
        "wilcoxon.csv": "bb0c8e0ff6a1349216f6b555fa4c782f80a868003d3d8d5bca7a6ac393a3aea9",
    },
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_preset_tables_are_bit_for_bit_those_of_8dd5cbf(name, tmp_path):
    run(cfg.preset(name), tmp_path, quiet=True)
    got = {
        path.name: hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted((tmp_path / "tables").glob("*.csv"))
    }
    assert got == GOLDEN[name]
