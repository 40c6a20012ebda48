"""``bullseye mock``: a mock galaxy survey of a snapshot, seen by an observer, to FITS/ECSV."""


def register(subparsers):
    parser = subparsers.add_parser(
        "mock",
        help="mock redshift catalogue (RA, Dec, z) of a snapshot seen by an observer",
        description="Sample galaxies from SNAPSHOT.h5 at a constant number density, place an "
        "observer (default the box centre), replicate the periodic box out to the maximum "
        "distance (replication repeats structure: the catalogue says how many replicas it "
        "used), apply the radial redshift-space distortion and write RA, Dec (deg), redshift, "
        "comoving distance and observer-frame positions (Mpc/h) with provenance. "
        "Format by suffix: .fits, .ecsv or .csv.",
    )
    parser.add_argument("snapshot", metavar="SNAP.h5", help="bullseye snapshot (HDF5)")
    parser.add_argument("--out", required=True, metavar="CAT.fits", help="output catalogue")
    parser.add_argument(
        "--observer",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="observer position in the box, Mpc/h (default the centre)",
    )
    parser.add_argument(
        "--max-distance",
        type=float,
        default=None,
        metavar="MPC_H",
        help="depth, comoving Mpc/h (default half the box)",
    )
    parser.add_argument(
        "--density",
        type=float,
        default=0.037,
        metavar="H3_MPC3",
        help="galaxies per (Mpc/h)^3 (default 0.037, L* galaxies)",
    )
    parser.add_argument(
        "--ra-range",
        type=float,
        nargs=2,
        default=(0.0, 360.0),
        metavar=("MIN", "MAX"),
        help="RA bounds, deg (MIN > MAX wraps)",
    )
    parser.add_argument(
        "--dec-range",
        type=float,
        nargs=2,
        default=(-90.0, 90.0),
        metavar=("MIN", "MAX"),
        help="Dec bounds, deg",
    )
    parser.add_argument("--space", choices=("redshift", "real"), default="redshift")
    parser.add_argument("--seed", type=int, default=0, help="seed of the subsample")
    parser.add_argument("--randoms", metavar="R.fits", help="also write randoms here")
    parser.add_argument(
        "--randoms-factor", type=float, default=10.0, help="randoms per galaxy (default 10)"
    )
    parser.set_defaults(handler=run)


def run(args):
    from ..snapshots.format import read_snapshot
    from ..survey.catalog import catalog_format, write_catalog
    from ..survey.footprint import Footprint
    from ..survey.mock import mock_catalog, mock_randoms
    from .slices import check_output

    for path in (args.out, args.randoms) if args.randoms else (args.out,):
        catalog_format(path)
        check_output(path)
    footprint = Footprint.from_bounds(*args.ra_range, *args.dec_range)
    snapshot = read_snapshot(args.snapshot, load_initial_conditions=False)
    catalog = mock_catalog(
        snapshot,
        observer=args.observer,
        max_distance=args.max_distance,
        number_density=args.density,
        footprint=footprint,
        seed=args.seed,
        space=args.space,
        source=args.snapshot,
    )
    randoms = mock_randoms(catalog, args.randoms_factor, args.seed + 1) if args.randoms else None
    write_catalog(args.out, catalog)
    if randoms is not None:
        write_catalog(args.randoms, randoms)
    warning = f"; {catalog.meta['WARNING']}" if "WARNING" in catalog.meta else ""
    print(
        f"{args.out}: {len(catalog)} galaxies, {args.space} space, "
        f"{catalog.meta['REPLICAS']} box replica(s){warning}"
    )
    return 0
