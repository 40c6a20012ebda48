"""``bullseye slices``: the smoothed slice ensemble of one snapshot, to HDF5."""

from .bias import add_tagging_arguments


def add_field_arguments(parser):
    """Options shared by the commands that build a density field from a snapshot."""
    parser.add_argument("snapshot", metavar="SNAPSHOT.h5", help="bullseye snapshot (HDF5)")
    parser.add_argument("--space", choices=("real", "redshift"), required=True)
    parser.add_argument(
        "--axis",
        choices=("x", "y", "z"),
        required=True,
        help="line of sight: the redshift direction, or the axis that plays it in real space",
    )
    parser.add_argument(
        "--biased",
        action="store_true",
        help="only particles tagged where the --tagging field of ic/delta_linear > NU sigma "
        "(the paper's biased field)",
    )
    parser.add_argument(
        "--tags", metavar="FILE", help="tags per particle id from FILE (HDF5 id, tagged); biased"
    )
    parser.add_argument("--nu", type=float, default=1.0, help="tagging threshold (default 1)")
    add_tagging_arguments(parser)
    parser.add_argument(
        "--cell-size",
        type=float,
        default=None,
        metavar="MPC_H",
        help="mesh cell, Mpc/h (default the particle grid)",
    )
    parser.add_argument("--threads", type=int, default=None, help="FFT threads (default all cores)")


def check_output(path):
    """Refuse an output whose directory is missing or unwritable before any work."""
    import os
    from pathlib import Path

    from .._errors import BullseyeError

    directory = Path(path).parent
    if not directory.is_dir():
        raise BullseyeError(f"cannot write {path}: directory {directory} does not exist")
    if not os.access(directory, os.W_OK):
        raise BullseyeError(f"cannot write {path}: directory {directory} is not writable")


def load_field_inputs(args):
    """(snapshot, tags) for the field options of :func:`add_field_arguments`."""
    from .._fft import set_workers
    from ..fields.bias import select_tags
    from ..snapshots.format import read_snapshot

    if args.threads is not None:
        set_workers(args.threads)
    needs_ic = args.biased and args.tags is None
    snapshot = read_snapshot(args.snapshot, load_initial_conditions=needs_ic)
    tags = select_tags(
        snapshot, args.biased, args.tags, args.nu, args.tagging, args.smoothing_radius
    )
    return snapshot, tags


def register(subparsers):
    parser = subparsers.add_parser(
        "slices",
        help="smoothed 2-D density slices of a snapshot (the paper's slice ensemble)",
        description="Build the CIC density mesh of SNAPSHOT.h5 (all particles or the tagged "
        "ones) in real or redshift space, take every STRIDE-th plane (redshift along x or y: "
        "planes of constant z; along z: planes of constant x), measure each slice's "
        "correlation length r0 and smooth it with a Gaussian of lambda = FRACTION * r0. "
        "Writes datasets slices (n_slices, n, n), correlation_length, smoothing_length "
        "(Mpc/h) and plane_index, with the geometry as attributes. Slices whose r0 is below "
        "one cell (sub-cell smoothing) are flagged in the file and named in one line on stderr.",
    )
    add_field_arguments(parser)
    parser.add_argument("--stride", type=int, default=4, help="keep every STRIDE-th plane")
    parser.add_argument(
        "--thickness", type=int, default=1, help="planes averaged per slice (default 1)"
    )
    parser.add_argument(
        "--smoothing-fraction",
        type=float,
        default=0.5,
        help="Gaussian lambda as a fraction of each slice's r0 (default 0.5)",
    )
    parser.add_argument("--output", "-o", required=True, metavar="SLICES.h5")
    parser.set_defaults(handler=run)


def run(args):
    import numpy as np

    from ..fields.slices import slice_ensemble, write_slices

    check_output(args.output)
    snapshot, tags = load_field_inputs(args)
    sliceset = slice_ensemble(
        snapshot,
        args.space,
        args.axis,
        tags=tags,
        stride=args.stride,
        thickness=args.thickness,
        cell_size=args.cell_size,
        smoothing_fraction=args.smoothing_fraction,
        source=args.snapshot,
    )
    write_slices(args.output, sliceset)
    r0 = sliceset.correlation_length
    print(
        f"{args.output}: {sliceset.n_slices} slices of {sliceset.slices.shape[1]}^2 cells "
        f"({sliceset.cell_size:.4g} Mpc/h), {args.space} space, line of sight {args.axis} "
        f"(array axis {sliceset.line_of_sight_array_axis}), planes of constant "
        f"{sliceset.plane_axis}; r0 median {np.median(r0):.4g} Mpc/h "
        f"(range {r0.min():.4g} to {r0.max():.4g})"
    )
    return 0
