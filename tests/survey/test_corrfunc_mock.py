"""The reader of Corrfunc's RA, Dec, cz mock catalogues (fast-food binary), on the committed
excerpt tests/survey/data/corrfunc_mr19_strip.rdcz.ff (its README says where it comes from)."""

from pathlib import Path

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.survey.catalog import read_catalog
from bullseye.survey.corrfunc_mock import read_corrfunc_mock, write_corrfunc_ecsv
from bullseye.survey.footprint import Footprint
from bullseye.survey.sky import SPEED_OF_LIGHT, DistanceRedshift, cartesian_from_radec
from bullseye.survey.slabs import survey_slabs
from bullseye.survey.statistics import survey_statistics

EXCERPT = Path(__file__).parent / "data" / "corrfunc_mr19_strip.rdcz.ff"
N_EXCERPT = 3090

#: Lines of Corrfunc's ASCII twin Mr19_mock_northonly.rdcz.dat (RA, Dec, cz, weight) for the
#: excerpt's rows 0, 1, 1545 and 3089 (README): an independent record of the same numbers,
#: printed to 7 decimals in RA and Dec, 5 in cz.
ASCII_ROWS = {
    0: (180.6514612, 8.836498670, 19676.65471, 4.890626832894006126e-01),
    1: (180.9412016, 8.848156375, 19712.43037, 5.988424031388419611e-01),
    1545: (208.2799194, 8.255230885, 7651.479041, 4.031722579764510650e-01),
    3089: (175.9569653, 11.90180467, 17255.12510, 9.959655191926544138e-01),
}


def raw_columns(raw, n=N_EXCERPT):
    """The four float64 data records read straight from the bytes: three header records of
    4 + 20 + 4, 4 + 36 + 4 and 4 + 4 + 4 bytes, then records of 4 + 8 n + 4 bytes."""
    return [np.frombuffer(raw, "<f8", n, 84 + 4 + k * (8 * n + 8)) for k in range(4)]


def fastfood_bytes(columns, dtype="<f8", order="<", n=None):
    """A fast-food file of ``columns`` (the test's own writer, for byte orders and dtypes)."""
    n = len(columns[0]) if n is None else n

    def record(payload):
        marker = np.array([len(payload)], f"{order}i4").tobytes()
        return marker + payload + marker

    out = record(np.array([420, n, 0, 0, 0], f"{order}i4").tobytes())
    out += record(np.array([420] + [0] * 8, f"{order}f4").tobytes())
    out += record(np.array([0], f"{order}f4").tobytes())
    dtype = f"{order}{dtype[1:]}"
    return out + b"".join(record(np.asarray(c, dtype).tobytes()) for c in columns)


def test_reads_the_excerpt_as_the_raw_bytes_and_corrfuncs_ascii_twin_say():
    table = read_corrfunc_mock(EXCERPT)
    assert table.colnames == ["RA", "DEC", "CZ", "WEIGHT"]
    assert [str(table[c].unit) for c in ("RA", "DEC", "CZ")] == ["deg", "deg", "km / s"]
    assert len(table) == N_EXCERPT
    for name, values in zip(table.colnames, raw_columns(EXCERPT.read_bytes()), strict=True):
        np.testing.assert_array_equal(np.asarray(table[name]), values)
    # the ASCII file's printed digits bound the agreement: 5e-8 deg, 5e-6 km/s
    for row, (ra, dec, cz, weight) in ASCII_ROWS.items():
        assert table["RA"][row] == pytest.approx(ra, abs=5e-8)
        assert table["DEC"][row] == pytest.approx(dec, abs=5e-8)
        assert table["CZ"][row] == pytest.approx(cz, abs=5e-6)
        assert table["WEIGHT"][row] == pytest.approx(weight, rel=1e-15)
    # the excerpt is the strip it was cut as (README)
    assert (150 <= table["RA"].min()) and (table["RA"].max() < 220)
    assert (8 <= table["DEC"].min()) and (table["DEC"].max() < 12)


@pytest.mark.parametrize("order", ["<", ">"])
@pytest.mark.parametrize("dtype", ["<f4", "<f8"])
@pytest.mark.parametrize("n_columns", [3, 4])
def test_byte_orders_precisions_and_optional_weight(tmp_path, order, dtype, n_columns):
    columns = [np.asarray(c) for c in raw_columns(EXCERPT.read_bytes())][:n_columns]
    path = tmp_path / "mock.ff"
    path.write_bytes(fastfood_bytes(columns, dtype, order))
    table = read_corrfunc_mock(path)
    assert len(table.colnames) == n_columns
    for name, values in zip(table.colnames, columns, strict=True):
        # float32 keeps 24 bits: the exact float32 rounding of the values, nothing else
        np.testing.assert_array_equal(np.asarray(table[name]), values.astype(dtype))


@pytest.mark.parametrize(
    "cut, message",
    [
        (2, "only 2 bytes"),
        (40, "truncated in record 2"),
        (84 + 4 + 8 * 1000, "truncated in record 4"),
        (-2, "truncated in record 7"),
        (-4, "truncated in record 7"),
    ],
)
def test_truncated_file_gives_one_line(tmp_path, cut, message):
    path = tmp_path / "cut.ff"
    path.write_bytes(EXCERPT.read_bytes()[:cut])
    with pytest.raises(BullseyeError, match=message) as info:
        read_corrfunc_mock(path)
    assert "\n" not in str(info.value)


def test_wrong_files_give_one_line(tmp_path):
    raw = EXCERPT.read_bytes()
    columns = [np.asarray(c) for c in raw_columns(raw)]
    end = 84 + 4 + 8 * N_EXCERPT
    cases = {
        "text.ff": (b"# RA DEC CZ\n180.0 8.0 19000.0\n", "first record length is not 20"),
        # the closing length marker of the first data record (RA) changed
        "markers.ff": (raw[:end] + b"\x01" + raw[end + 1 :], "corrupt record 4"),
        "two.ff": (fastfood_bytes(columns[:2]), "2 data records"),
        "short.ff": (fastfood_bytes(columns, n=N_EXCERPT + 1), "not 3091 float32 or float64"),
        # a theory box of x, y, z in [0, 420] Mpc/h, like Corrfunc's gals_Mr19.ff
        "box.ff": (fastfood_bytes([columns[0], columns[0], columns[2]]), "not an RA, Dec, cz"),
        "extra.ff": (raw + raw[:28], "5 data records"),
    }
    for name, (payload, message) in cases.items():
        path = tmp_path / name
        path.write_bytes(payload)
        with pytest.raises(BullseyeError, match=message) as info:
            read_corrfunc_mock(path)
        assert "\n" not in str(info.value)
    with pytest.raises(BullseyeError, match="no such file"):
        read_corrfunc_mock(tmp_path / "absent.ff")


def test_ecsv_hands_the_mock_to_the_survey_chain(tmp_path):
    out = tmp_path / "mock.ecsv"
    write_corrfunc_ecsv(EXCERPT, out)
    ra, dec, cz, _ = raw_columns(EXCERPT.read_bytes())
    catalog = read_catalog(out, cz="CZ", omega_m=0.3)
    np.testing.assert_array_equal(catalog.ra, ra)
    np.testing.assert_array_equal(catalog.dec, dec)
    distance = DistanceRedshift(0.3).distance(cz / SPEED_OF_LIGHT)
    np.testing.assert_allclose(catalog.distance, distance, rtol=1e-12)
    with pytest.raises(BullseyeError, match="suffix .ecsv"):
        write_corrfunc_ecsv(EXCERPT, tmp_path / "mock.fits")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mock.ecsv"]

    # the chain sees exactly the galaxies within half a thickness of each slab's plane
    footprint = Footprint.from_bounds(150, 220, 8, 12)
    far = float(distance.max())
    # the paper's 1.333 Mpc/h slabs, given: the default's thickness follows the density
    slabs = survey_slabs(footprint, far)
    rows = survey_statistics(catalog, footprint, filling_factors=(0.1,), slabs=slabs)
    position = cartesian_from_radec(ra, dec, distance)
    assert [r["slab"] for r in rows] == list(range(len(slabs)))
    for row, slab in zip(rows, slabs, strict=True):
        assert row["n_galaxies"] == np.count_nonzero(
            np.abs(position @ slab.normal) <= slab.thickness / 2
        )
        assert np.isfinite(row["void_ratio"])
