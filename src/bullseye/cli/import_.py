"""``bullseye import``: convert another code's snapshot to a bullseye snapshot."""

import sys
import warnings


def register(subparsers):
    parser = subparsers.add_parser(
        "import",
        help="convert a Gadget-2/3/4, AREPO, SWIFT or FastPM snapshot to a bullseye snapshot",
        description="Convert a snapshot from another simulation code (Gadget-2 binary "
        "formats 1 and 2, Gadget-3/4 and AREPO HDF5, SWIFT HDF5, FastPM bigfile) into a "
        "bullseye snapshot: comoving Mpc/h positions, peculiar km/s velocities, the "
        "source's ids. Multi-file snapshots are read as one (give the base name, any "
        "member, or all files).",
    )
    parser.add_argument("inputs", nargs="+", metavar="INPUT", help="snapshot file(s) or directory")
    parser.add_argument("--output", "-o", required=True, help="bullseye snapshot to write (HDF5)")
    parser.add_argument(
        "--format",
        default="auto",
        choices=("auto", "gadget2", "gadget-hdf5", "swift", "fastpm"),
        help="input format (default: detected)",
    )
    parser.add_argument(
        "--species", type=int, default=1, help="particle type to import (default 1, dark matter)"
    )
    parser.add_argument(
        "--initial-conditions",
        nargs="+",
        metavar="IC_INPUT",
        help="the run's initial-conditions snapshot (any format), to rebuild ic/delta_linear "
        "at a = 1",
    )
    parser.add_argument(
        "--length-unit",
        choices=("kpc/h", "Mpc/h"),
        help="unit of positions and BoxSize where the file does not say "
        "(default: from BoxSize when unambiguous)",
    )
    parser.add_argument(
        "--id-offset",
        type=int,
        help="Lagrangian index = id - offset (default: the smallest IC id; Gadget ICs with "
        "gas number the dark matter from N_gas + 1)",
    )
    header = parser.add_argument_group(
        "header values",
        "for headers that leave them 0 (initial-conditions files) or to replace the file's "
        "(a note says where they differ); they apply to the initial conditions too",
    )
    header.add_argument(
        "--box-size", type=float, help="box side in the file's own length unit (its BoxSize)"
    )
    header.add_argument("--omega-m", type=float, help="Omega_m today")
    header.add_argument("--omega-lambda", type=float, help="Omega_Lambda today")
    header.add_argument(
        "--h", "--hubble", dest="h", type=float, help="H0 / (100 km/s/Mpc) (--hubble: older name)"
    )
    header.add_argument("--redshift", type=float, help="redshift of the snapshot")
    header.add_argument(
        "--ic-redshift",
        type=float,
        help="redshift of the initial conditions, if not in their header",
    )
    parser.set_defaults(handler=run)


def run(args):
    from .._progress import Progress
    from ..snapshots.importers import HeaderNote, import_snapshot, open_foreign

    header = dict(
        box_size=args.box_size,
        omega_m=args.omega_m,
        omega_lambda=args.omega_lambda,
        h=args.h,
        redshift=args.redshift,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HeaderNote)  # said once, by the import below
        reader = open_foreign(args.inputs, args.format, args.species, args.length_unit, **header)
    with warnings.catch_warnings():
        warnings.simplefilter("always", HeaderNote)
        warnings.showwarning = _note_printer(warnings.showwarning, HeaderNote)
        import_snapshot(
            args.inputs,
            args.output,
            format=args.format,
            species=args.species,
            initial_conditions=args.initial_conditions,
            length_unit=args.length_unit,
            id_offset=args.id_offset,
            progress=Progress(reader.header.n_particles, "import"),
            load=False,
            ic_redshift=args.ic_redshift,
            **header,
        )
    return 0


def _note_printer(show, category):
    """A ``warnings.showwarning`` printing ``category`` as one ``note:`` line on stderr."""

    def note(message, kind, *rest, **kwargs):
        if issubclass(kind, category):
            print(f"bullseye import: note: {message}", file=sys.stderr)
        else:
            show(message, kind, *rest, **kwargs)

    return note
