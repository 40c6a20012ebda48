"""The RA, Dec, cz mock catalogues of Corrfunc's source distribution, read into astropy Tables.

Corrfunc (Sinha & Garrison 2020, MNRAS 491, 3022; MIT licence) ships with its mock tests a
galaxy catalogue of the northern sky, ``mocks/tests/data/Mr19_mock_northonly.rdcz.ff``, and its
randoms, ``Mr19_randoms_northonly.rdcz.ff``, in the "fast-food" binary format. The format,
as Corrfunc's own reader (``Corrfunc/io.py``, ``io/io.c``) documents it, is a run of Fortran
unformatted sequential records, each a 4-byte record length, the record and the length again:

1. ``idat``, 5 int32; ``idat[1]`` is the number of galaxies N;
2. ``fdat``, 9 float32 (for the mocks the first is 420, the side of the simulation box in
   Mpc/h, the rest 0);
3. ``znow``, 1 float32 (the redshift of the snapshot; 0);
4. 3 or 4 data records of N float32 or N float64 each: RA (deg), Dec (deg), cz (km/s) and
   optionally a weight. In the Mr19 mock the weight is uniform in [0, 1): a test weight for
   Corrfunc's weighted pair counts, not a physical weight.

This reader is written from that description (no Corrfunc code): the byte order is taken
from the first record length, every record length is checked against the header's N, and
the file must end after the last record. bullseye's survey chain reads FITS, ECSV or CSV
(:func:`bullseye.survey.catalog.read_catalog`); :func:`write_corrfunc_ecsv` writes the table as
ECSV for it (``bullseye survey MOCK.ecsv --cz-col CZ``), so that the catalogue reader keeps one
place that knows each format and the ECSV carries units and provenance.
"""

import json
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .catalog import write_catalog

#: The data records of a Corrfunc RA, Dec, cz fast-food file, in order: name -> (astropy unit,
#: description).
CORRFUNC_MOCK_COLUMNS = {
    "RA": ("deg", "right ascension, deg"),
    "DEC": ("deg", "declination, deg"),
    "CZ": ("km / s", "redshift times the speed of light, km/s"),
    "WEIGHT": ("", "Corrfunc's test weight (uniform in [0, 1), not a physical weight)"),
}

#: Bytes of the three header records (idat: 5 int32, fdat: 9 float32, znow: 1 float32).
_HEADER_RECORDS = (20, 36, 4)


def _byte_order(raw, path):
    """'<' or '>': the byte order in which the first record length reads 20 (idat)."""
    if len(raw) < 4:
        raise BullseyeError(f"{path}: not a Corrfunc fast-food file (only {len(raw)} bytes)")
    for order in "<>":
        if int(np.frombuffer(raw, f"{order}i4", 1)[0]) == _HEADER_RECORDS[0]:
            return order
    raise BullseyeError(
        f"{path}: not a Corrfunc fast-food file (the first record length is not 20 bytes)"
    )


def _records(raw, order, path):
    """The records of a Fortran unformatted sequential file as (offset, length) pairs."""
    records, offset = [], 0
    while offset < len(raw):
        if offset + 4 > len(raw):
            raise BullseyeError(f"{path}: truncated after record {len(records)}")
        length = int(np.frombuffer(raw, f"{order}i4", 1, offset)[0])
        end = offset + 4 + length
        if length < 0 or end + 4 > len(raw):
            raise BullseyeError(
                f"{path}: truncated in record {len(records) + 1} ({length} bytes announced, "
                f"{max(len(raw) - offset - 8, 0)} present)"
            )
        if int(np.frombuffer(raw, f"{order}i4", 1, end)[0]) != length:
            raise BullseyeError(
                f"{path}: corrupt record {len(records) + 1} (its two length markers differ)"
            )
        records.append((offset + 4, length))
        offset = end + 4
    return records


def read_fastfood(path):
    """The header and data columns of a Corrfunc fast-food file.

    Parameters
    ----------
    path : path
        The file.

    Returns
    -------
    header : dict
        ``idat`` (5 ints), ``fdat`` (9 floats), ``znow`` (float).
    columns : list of (N,) float64 arrays
        The 3 or 4 data records in file order.

    Raises
    ------
    BullseyeError
        One line: no such file, a truncated or corrupt record, a header that is not
        fast-food's, data records of the wrong length or number.
    """
    path = Path(path)
    if not path.is_file():
        raise BullseyeError(f"{path}: no such file")
    raw = path.read_bytes()
    order = _byte_order(raw, path)
    records = _records(raw, order, path)
    lengths = tuple(length for _, length in records[:3])
    if lengths != _HEADER_RECORDS:
        raise BullseyeError(
            f"{path}: not a Corrfunc fast-food file (header records of {lengths} bytes, "
            f"expected {_HEADER_RECORDS})"
        )
    idat = np.frombuffer(raw, f"{order}i4", 5, records[0][0])
    fdat = np.frombuffer(raw, f"{order}f4", 9, records[1][0])
    znow = float(np.frombuffer(raw, f"{order}f4", 1, records[2][0])[0])
    n = int(idat[1])
    data = records[3:]
    if n <= 0 or len(data) not in (3, 4):
        raise BullseyeError(
            f"{path}: not a Corrfunc RA, Dec, cz file ({n} galaxies in the header, "
            f"{len(data)} data records; expected 3 or 4)"
        )
    columns = []
    for k, (offset, length) in enumerate(data):
        if length not in (4 * n, 8 * n):
            raise BullseyeError(
                f"{path}: data record {k + 1} has {length} bytes, not {n} float32 or float64"
            )
        dtype = f"{order}f{length // n}"
        columns.append(np.frombuffer(raw, dtype, n, offset).astype(np.float64))
    header = {"idat": idat.tolist(), "fdat": fdat.tolist(), "znow": znow}
    return header, columns


def _check_sky(path, ra, dec, cz):
    """One line when the columns cannot be RA, Dec (deg) and cz (km/s): a wrong file."""
    finite = np.isfinite(ra) & np.isfinite(dec) & np.isfinite(cz)
    if not finite.all():
        raise BullseyeError(f"{path}: non-finite RA, Dec or cz ({np.count_nonzero(~finite)} rows)")
    if ra.min() < 0 or ra.max() > 360 or np.abs(dec).max() > 90:
        raise BullseyeError(
            f"{path}: not an RA, Dec, cz catalogue (first columns span {ra.min():g} to "
            f"{ra.max():g} and {dec.min():g} to {dec.max():g}; RA must lie in [0, 360] deg and "
            "Dec in [-90, 90]: a box of x, y, z positions?)"
        )


def read_corrfunc_mock(path):
    """Read a Corrfunc RA, Dec, cz mock (fast-food binary) into an astropy Table.

    Parameters
    ----------
    path : path
        A fast-food file such as Corrfunc's ``mocks/tests/data/Mr19_mock_northonly.rdcz.ff``
        (or its randoms ``Mr19_randoms_northonly.rdcz.ff``).

    Returns
    -------
    astropy.table.Table
        Columns ``RA``, ``DEC`` (deg), ``CZ`` (km/s) and, when the file has a fourth record,
        ``WEIGHT`` (Corrfunc's test weight, not a physical one), each with unit and
        description; meta ``SOURCE`` (the path), ``FORMAT`` and ``HEADER`` (JSON: ``idat``,
        ``fdat``, ``znow``).

    Raises
    ------
    BullseyeError
        One line: a missing, truncated or corrupt file, one that is not fast-food, or one
        whose first columns are not RA in [0, 360] deg and Dec in [-90, 90] deg.
    """
    from astropy.table import Column, Table

    header, columns = read_fastfood(path)
    _check_sky(path, *columns[:3])
    table = Table()
    for name, values in zip(CORRFUNC_MOCK_COLUMNS, columns, strict=False):
        unit, description = CORRFUNC_MOCK_COLUMNS[name]
        table[name] = Column(values, unit=unit or None, description=description)
    table.meta["SOURCE"] = str(path)
    table.meta["FORMAT"] = "Corrfunc fast-food (Fortran unformatted records)"
    table.meta["HEADER"] = json.dumps(header)
    return table


def write_corrfunc_ecsv(path, out):
    """Convert a Corrfunc RA, Dec, cz mock to an ECSV catalogue for the survey chain.

    The output is written atomically and reads back with
    ``read_catalog(out, cz="CZ")`` or ``bullseye survey OUT --cz-col CZ``.

    Parameters
    ----------
    path : path
        The fast-food file (:func:`read_corrfunc_mock`).
    out : path
        The ECSV file to write (suffix ``.ecsv``).

    Returns
    -------
    astropy.table.Table
        The table written.
    """
    if Path(out).suffix.lower() != ".ecsv":
        raise BullseyeError(f"{out}: the converted catalogue is ECSV (suffix .ecsv)")
    table = read_corrfunc_mock(path)
    write_catalog(out, table)
    return table
