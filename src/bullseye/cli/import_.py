"""``bullseye import``: convert another code's snapshot to a bullseye snapshot."""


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
        help="the run's initial-conditions snapshot, to rebuild ic/delta_linear at a = 1",
    )
    parser.add_argument(
        "--length-unit",
        choices=("kpc/h", "Mpc/h"),
        help="unit of positions and BoxSize where the file does not say "
        "(default: from BoxSize when unambiguous)",
    )
    parser.add_argument(
        "--hubble", type=float, help="H0/(100 km/s/Mpc) for old FastPM files lacking HubbleParam"
    )
    parser.add_argument(
        "--id-offset",
        type=int,
        choices=(0, 1),
        help="Lagrangian index = id - offset (default: the smallest IC id)",
    )
    parser.set_defaults(handler=run)


def run(args):
    from .._progress import Progress
    from ..snapshots.importers import import_snapshot, open_foreign

    n = open_foreign(
        args.inputs, args.format, args.species, args.length_unit, args.hubble
    ).header.n_particles
    import_snapshot(
        args.inputs,
        args.output,
        format=args.format,
        species=args.species,
        initial_conditions=args.initial_conditions,
        length_unit=args.length_unit,
        hubble=args.hubble,
        id_offset=args.id_offset,
        progress=Progress(n, "import"),
        load=False,
    )
    return 0
