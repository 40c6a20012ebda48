"""The tables of the tiny and quick presets, bit for bit.

The hashes below were first taken at commit 8dd5cbf, before the study was reorganised into a
list of models (issue 12), and held through 0.4.0; 0.5.0 re-took them with ``bullseye run
--preset tiny`` and ``--preset quick`` after the corrections of issue 13. No change may move
them that does not mean to:
a changed hash is a changed result. A change that means to change results updates these
constants in the same commit and says why.
"""

import hashlib

import pytest

from bullseye.pipeline import run
from bullseye.study import config as cfg

#: sha256 of every tables/*.csv, taken at 0.5.0 (issue 13 changes the science on purpose:
#: the tagging kernel cic, real-space planes normal to their own axis, path lines at offset
#: stride/2, realization-level columns, and the bias-sensitivity tables). Before: 8dd5cbf.
#: quick's tables that involve its low model were re-taken when that model became flat
#: (issue 24: the shipped calibration's background); bias.csv, of high alone, held.
GOLDEN = {
    "tiny": {
        "bias.csv": "5709d0b897bb137a55986496ee2721dbf9230fd40a809b235856640edbd02762",
        "bias_sensitivity.csv": "76393bd26d898dc95ca57e78a19385a9936f404876ec0dbbd79b1fbbe7943e35",
        "bias_verdicts.csv": "a183b8342fc3cbb1ba2ba69f4d256d95e23595e76cb68bbc0e4e2b00e91b7560",
        "path_ratio_medians.csv": (
            "64376b20ae268ebde8592aa6ee895d3ce53ef33d4f4a0ef6f8a4194dd3e93506"
        ),
        "percolation.csv": "eb9bc46a8c41be7221a31ab90cee9efef2e680a5ac26b37cee97dd52bfd9d111",
        "wilcoxon.csv": "ba8342a8a413d0ec6e2a69acaf541529e239230269549edba615b88ef66691de",
    },
    "quick": {
        "bias.csv": "40e1fa2782fb021027c5bb15db7bddd782821e68998f6f6d711724191b5a1497",
        "bias_sensitivity.csv": "6efaa8df5523757e8d37b8b5747e1859c17d5beb61b46fe1402aac3363229631",
        "bias_verdicts.csv": "4ea00afcbc718a8c4e9a8750ce8181201a6b38c49c67338d6a50fcc2135e7fbc",
        "path_ratio_medians.csv": (
            "6cdb2022405a333f602552f88a87c6c24312b91a86eec22a152e26aa6a0fcb00"
        ),
        "percolation.csv": "0c61f4c9c6ae0fb9795457631ea633354322c04c3dc956a6b93ee5423453ed77",
        "wilcoxon.csv": "c9ef6d9ad3648f7a90b6c2d539a071ace43a4e484ca3b92e4872615365233101",
    },
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_preset_tables_are_bit_for_bit_the_golden_ones(name, tmp_path):
    run(cfg.preset(name), tmp_path, quiet=True)
    got = {
        path.name: hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted((tmp_path / "tables").glob("*.csv"))
    }
    assert got == GOLDEN[name]
