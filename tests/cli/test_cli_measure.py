"""``bullseye measure``: a slice file in, the per-slice table out, one-line errors."""

import csv
import subprocess
import sys

import h5py
import numpy as np
import pytest
from scipy import ndimage

from bullseye.cli import main
from bullseye.cli.measure import parse_filling_factors
from bullseye.stats.measure import COLUMNS, measure_slices


@pytest.fixture(scope="module")
def slices():
    rng = np.random.default_rng(0)
    return np.stack(
        [ndimage.gaussian_filter(rng.standard_normal((32, 32)), 1.5, mode="wrap") for _ in range(3)]
    ).astype(np.float32)


def user_file(path, slices, axis=1):
    """A user's minimal file: just the slices and the line-of-sight array axis."""
    with h5py.File(path, "w") as f:
        f["slices"] = slices
        f.attrs["line_of_sight_array_axis"] = axis
    return path


def read_csv(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def test_measure_writes_the_table(tmp_path, slices):
    source = user_file(tmp_path / "s.h5", slices)
    output = tmp_path / "t.csv"
    status = main(
        ["measure", str(source), "--filling-factors", "0.1:0.3:3", "--output", str(output)]
    )
    assert status == 0
    header, values = read_csv(output)
    assert tuple(header) == COLUMNS
    expected = measure_slices(slices, 1, [0.1, 0.2, 0.3])
    assert values.shape == (9, len(COLUMNS))
    for column, name in enumerate(COLUMNS):
        # repr() of a float64 round-trips exactly; NaN stays NaN.
        np.testing.assert_array_equal(values[:, column], expected[name].astype(float))


def test_measure_reads_a_bullseye_slice_file(tmp_path, slices):
    from bullseye.fields.slices import SliceSet, write_slices

    sliceset = SliceSet(
        slices=slices,
        correlation_length=np.full(3, 4.0),
        smoothing_length=np.full(3, 2.0),
        plane_index=np.arange(3) * 4,
        space="redshift",
        line_of_sight_axis="z",
        plane_axis="x",
        line_of_sight_array_axis=1,
        cell_size=1.333,
        stride=4,
        thickness=1,
        smoothing_fraction=0.5,
        biased=False,
        source="test",
    )
    source = tmp_path / "slices.h5"
    write_slices(source, sliceset)
    output = tmp_path / "t.csv"
    assert main(["measure", str(source), "--filling-factors", "0.2,0.4", "-o", str(output)]) == 0
    _, values = read_csv(output)
    expected = measure_slices(slices, 1, [0.2, 0.4])
    np.testing.assert_array_equal(
        values[:, COLUMNS.index("spanning_phi_los")], expected["spanning_phi_los"]
    )


def test_parse_filling_factors():
    assert parse_filling_factors("0.01:0.5:50")[-1] == 0.5
    assert len(parse_filling_factors("0.01:0.5:50")) == 50
    assert parse_filling_factors("0.1:0.1:1") == [0.1]
    assert parse_filling_factors("0.1,0.25") == [0.1, 0.25]


@pytest.mark.parametrize(
    "argv_tail",
    [
        ["--filling-factors", "0.1:0.5"],
        ["--filling-factors", "0:0.5:3"],
        ["--filling-factors", "0.1:1.0:3"],
        ["--filling-factors", "a,b"],
        ["--filling-factors", "0.1:0.2:0"],
        ["--stride", "0"],
    ],
)
def test_bad_arguments_are_one_line(tmp_path, slices, capsys, argv_tail):
    source = user_file(tmp_path / "s.h5", slices)
    output = tmp_path / "t.csv"
    assert main(["measure", str(source), "-o", str(output), *argv_tail]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "error" in err
    assert not output.exists()


def test_bad_files_are_one_line(tmp_path, slices, capsys):
    not_hdf5 = tmp_path / "x.h5"
    not_hdf5.write_text("hello")
    no_axis = tmp_path / "noaxis.h5"
    with h5py.File(no_axis, "w") as f:
        f["slices"] = slices
    no_slices = tmp_path / "empty.h5"
    with h5py.File(no_slices, "w") as f:
        f.attrs["line_of_sight_array_axis"] = 0
    flat = user_file(tmp_path / "flat.h5", slices[0])
    bad_axis = user_file(tmp_path / "axis.h5", slices, axis=2)
    with_nan = slices.copy()
    with_nan[0, 0, 0] = np.nan
    nan_file = user_file(tmp_path / "nan.h5", with_nan)
    output = tmp_path / "t.csv"
    for path in (tmp_path / "missing.h5", not_hdf5, no_axis, no_slices, flat, bad_axis, nan_file):
        assert main(["measure", str(path), "-o", str(output)]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and str(path.name) in err
        assert not output.exists()
    source = user_file(tmp_path / "s.h5", slices)
    assert main(["measure", str(source), "-o", str(tmp_path / "nodir" / "t.csv")]) == 2


def test_measure_subprocess_help():
    out = subprocess.run(
        [sys.executable, "-m", "bullseye", "measure", "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0 and "START:STOP:COUNT" in out.stdout
