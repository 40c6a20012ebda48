"""A galaxy model outside the calibration, estimated again with the shipped bundle: its
paired shift against the reference HOD is the number docs/estimate.md states (Validation 3,
made by benchmarks/galaxy_models_outside.py), within that number's standard error.

The rows (tests/data/galaxy_outside_camb.h5, ``--export`` of the benchmark) are the
summaries of 30 boxes the design never saw, at the same n_g for both models of a box.
"""

import json
import re
from importlib import resources
from pathlib import Path

import h5py
import numpy as np
import pytest

from bullseye.fields.slicing_rule import rule_name
from bullseye.inference.galaxy_bundle import read_bundle
from bullseye.inference.galaxy_estimate import estimate

ROOT = Path(__file__).parent.parent.parent
OUTSIDE = ROOT / "tests" / "data" / "galaxy_outside_camb.h5"
#: The model and statistic set checked: the docs' largest failure.
MODEL, SET = "density", "multipoles"
OUTPUTS = ("f", "f_sigma8", "omega_m")


def docs_shift(model, statistic_set):
    """{output: (shift, se)} from the docs' Validation 3 table."""
    text = (ROOT / "docs" / "estimate.md").read_text()
    section = text[text.index("### Validation 3") : text.index("### Validation 4")]
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[:2] == [model, statistic_set]:
            pairs = [re.match(r"([+-]?\d+\.\d+) ± (\d+\.\d+)", c) for c in cells[3:6]]
            return {o: (float(p[1]), float(p[2])) for o, p in zip(OUTPUTS, pairs, strict=True)}
    raise AssertionError(f"no {model} / {statistic_set} row in docs/estimate.md")


def _estimates(bundle, rows):
    cal = bundle.get("hod", SET)
    n_g = rows["number_density"][()]
    lo, hi = cal.setup.density_range
    index = np.flatnonzero((n_g >= lo) & (n_g <= hi))
    values = bundle.values_of(SET, rows["values"][()][index])
    volume = np.full(len(index), cal.setup.box_volume)
    return estimate(cal, values, n_g[index], volume, 0, "hod", rule_name())


@pytest.fixture(scope="module")
def shifts():
    path = resources.files("bullseye") / "data" / "galaxy_calibration_camb.h5"
    bundle = read_bundle(path, families=("hod",), sets=(SET,))
    with h5py.File(OUTSIDE, "r") as f:
        assert f.attrs["design_hash"] == bundle.design_hash
        reference = [e.summary() for e in _estimates(bundle, f["reference"])]
        model = [e.summary() for e in _estimates(bundle, f[MODEL])]
    pairs = list(zip(model, reference, strict=True))
    return {
        o: np.array([(m[o]["mean"] - r[o]["mean"]) / r[o]["std"] for m, r in pairs])
        for o in OUTPUTS
    }


def test_the_shift_is_the_docs_number(shifts):
    stated = docs_shift(MODEL, SET)
    for output in OUTPUTS:
        shift, se = stated[output]
        assert abs(shifts[output].mean() - shift) <= se, (output, shifts[output].mean(), shift)


def test_the_report_states_the_shipped_shifts_and_the_docs_agree(tmp_path):
    """The shipped summary (what the estimate's report states) holds the docs' numbers, and
    the report says 'fails' exactly where a shift exceeds the bound."""
    from bullseye.inference.report import OUTSIDE_SHIFTS, outside_html

    summary = json.loads((resources.files("bullseye") / "data" / OUTSIDE_SHIFTS).read_text())
    for model, sets in summary["shifts"].items():
        for name, entry in sets.items():
            stated = docs_shift(model, name)
            for output in OUTPUTS:
                assert round(entry[output]["mean_shift"], 2) == stated[output][0]
                assert round(entry[output]["shift_se"], 2) == stated[output][1]
    one = {"f": {"mean_shift": 0.1, "shift_se": 0.1}, "f_sigma8": {"mean_shift": -0.7,
           "shift_se": 0.2}, "omega_m": {"mean_shift": 0.0, "shift_se": 0.1}}  # fmt: skip
    fine = {o: {"mean_shift": 0.2, "shift_se": 0.1} for o in OUTPUTS}
    path = tmp_path / "s.json"
    shifts = {"a": {"joint": one}, "b": {"joint": fine}}
    path.write_text(json.dumps({"n_boxes": 3, "pass_sigma": 0.5, "shifts": shifts}))
    lines = outside_html(path)
    assert "a, joint: f_sigma8 -0.70" in lines and lines.count("fails") == 1
    assert "b, joint" in lines and lines.count("passes") == 1
