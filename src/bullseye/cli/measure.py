"""``bullseye measure``: per-slice path-length and percolation statistics of a slice file."""

import math

from .._errors import BullseyeError

DEFAULT_FILLING_FACTORS = "0.01:0.5:50"


def register(subparsers):
    parser = subparsers.add_parser(
        "measure",
        help="path lengths and spanning filling factors of every slice in a slice file",
        description="Measure every slice of SLICES.h5 (written by `bullseye slices`, or any "
        "HDF5 file with a dataset `slices` (n_slices, n, n) and an attribute "
        "`line_of_sight_array_axis` 0 or 1): one CSV row per slice and filling factor with "
        "the mean path lengths (cells) and path counts of void and structure paths along "
        "the line of sight and transverse to it, and the filling factors at which the "
        "largest cluster first spans each direction.",
    )
    parser.add_argument("slices", metavar="SLICES.h5", help="slice file (HDF5)")
    parser.add_argument(
        "--filling-factors",
        default=DEFAULT_FILLING_FACTORS,
        metavar="START:STOP:COUNT",
        help=f"COUNT filling factors evenly spaced from START to STOP, inside (0, 1) "
        f"(default {DEFAULT_FILLING_FACTORS}); or a comma-separated list",
    )
    parser.add_argument("--output", "-o", required=True, metavar="TABLE.csv", help="CSV to write")
    parser.add_argument(
        "--stride", type=int, default=4, help="use every STRIDE-th line for paths (default 4)"
    )
    parser.add_argument(
        "--periodic",
        action="store_true",
        help="spanning means wrapping round the periodic slice (default: touching both faces)",
    )
    parser.add_argument(
        "--threads", type=int, default=None, help="slices measured in parallel (default: CPUs)"
    )
    parser.set_defaults(handler=run)


def parse_filling_factors(text):
    """``START:STOP:COUNT`` (evenly spaced, both ends included) or ``a,b,c`` -> list of floats."""
    import numpy as np

    try:
        if ":" in text:
            start, stop, count = text.split(":")
            start, stop, count = float(start), float(stop), int(count)
            if count < 1:
                raise ValueError
            values = np.linspace(start, stop, count).tolist()  # both ends exact
        else:
            values = [float(v) for v in text.split(",")]
    except ValueError:
        raise BullseyeError(
            f"--filling-factors must be START:STOP:COUNT or a comma-separated list, got {text!r}"
        ) from None
    if not values or not all(0 < v < 1 and math.isfinite(v) for v in values):
        raise BullseyeError(f"--filling-factors must lie inside (0, 1), got {text!r}")
    return values


def _read(path):
    """(slices, line_of_sight_array_axis) from a bullseye slice file or a user's HDF5 file."""
    import h5py
    import numpy as np

    from ..fields.slices import read_slices

    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise BullseyeError(f"{path}: no such file") from None
    except OSError as exc:
        raise BullseyeError(f"{path}: not an HDF5 file ({exc})") from None
    with f:
        if "slices" not in f or not isinstance(f["slices"], h5py.Dataset):
            raise BullseyeError(f"{path}: no dataset 'slices'")
        full = "correlation_length" in f and "space" in f.attrs
        if not full:
            if "line_of_sight_array_axis" not in f.attrs:
                raise BullseyeError(f"{path}: no attribute 'line_of_sight_array_axis' (0 or 1)")
            axis = f.attrs["line_of_sight_array_axis"]
            slices = f["slices"][...]
    if full:
        sliceset = read_slices(path)
        return sliceset.slices, sliceset.line_of_sight_array_axis
    try:
        axis = int(axis)
    except (TypeError, ValueError):
        axis = None
    if axis not in (0, 1):
        raise BullseyeError(f"{path}: line_of_sight_array_axis must be 0 or 1")
    if slices.ndim != 3 or 0 in slices.shape or min(slices.shape[1:]) < 2:
        raise BullseyeError(f"{path}: slices must be (n_slices, n0, n1), got {slices.shape}")
    if not np.issubdtype(slices.dtype, np.number) or not np.all(np.isfinite(slices)):
        raise BullseyeError(f"{path}: slices must be finite numbers")
    return slices, axis


def run(args):
    import numpy as np

    from .._io import atomic_path
    from ..stats.measure import COLUMNS, measure_slices

    filling_factors = parse_filling_factors(args.filling_factors)
    if args.stride < 1:
        raise BullseyeError(f"--stride must be a positive integer, got {args.stride}")
    if args.threads is not None and args.threads < 1:
        raise BullseyeError(f"--threads must be a positive integer, got {args.threads}")
    slices, axis = _read(args.slices)
    table = measure_slices(
        slices,
        axis,
        filling_factors,
        stride=args.stride,
        periodic=args.periodic,
        threads=args.threads,
    )
    with atomic_path(args.output) as tmp, open(tmp, "w") as out:
        out.write(",".join(COLUMNS) + "\n")
        columns = [np.asarray(table[name]) for name in COLUMNS]
        for row in zip(*columns, strict=True):
            out.write(",".join(_format(value) for value in row) + "\n")
    n_slices = len(slices)
    print(f"measured {n_slices} slices x {len(filling_factors)} filling factors -> {args.output}")
    return 0


def _format(value):
    if isinstance(value, float) or hasattr(value, "dtype") and value.dtype.kind == "f":
        return repr(float(value))  # shortest exact round-trip; "nan" for no path
    return str(int(value))
