"""``bullseye survey-calibrate``: mocks of a catalogue's own footprint and n(r) from a design's
boxes, and the calibration of the survey's statistics on them (issue 27)."""


def register(subparsers):
    parser = subparsers.add_parser(
        "survey-calibrate",
        help="mocks of a catalogue's footprint and n(r), and its survey calibration (an hour)",
        description="Read CATALOG (a sample of constant density: FITS, ECSV or CSV with RA, "
        "Dec in deg and a redshift or cz) in a flat background of --omega-m, find its "
        "footprint and depth as bullseye survey does, and take its geometry: the constant "
        "target n_g (its count over its volume, or --density), the slabs bullseye survey "
        "measures at one smoothing (the shot-noise floor at n_g, or --smoothing), z_eff its "
        "mean redshift. For every box of the design run --design (snapshots and FoF halos), "
        "--n-mocks mocks (default 2 a box: HOD draws from the design's flat prior, an "
        "observer uniform in the box, velocities rescaled to z_eff, the box replicated as the "
        "depth needs) are made, saved and measured in the catalogue's slabs: a study keyed by "
        "the footprint's sha256 and the n(r), resumable, in --mocks (another catalogue with "
        "the same geometry reuses it). Then a galaxy calibration per statistic set is fitted "
        "(GP per PCA component over Omega_m, sigma8 and the HOD) and written to --out, with "
        "the geometry it holds for. About 6-10 s a mock on one core: 400 mocks are an hour. "
        "Python: bullseye.inference.survey_calibration.calibrate_catalog.",
    )
    parser.add_argument("catalog", metavar="CATALOG", help="FITS, ECSV or CSV catalogue")
    parser.add_argument("--design", required=True, metavar="RUN_DIR", help="a design run")
    parser.add_argument("--out", required=True, metavar="FILE.h5", help="calibration file")
    parser.add_argument(
        "--mocks",
        default=None,
        metavar="DIR",
        help="mock studies' root (default FILE_mocks beside --out)",
    )
    parser.add_argument(
        "--n-mocks",
        type=int,
        default=None,
        metavar="N",
        help="mocks in all (default 2 a box of the design)",
    )
    parser.add_argument(
        "--density",
        type=float,
        default=None,
        metavar="N_G",
        help="target n_g, (h/Mpc)^3 (default the catalogue's own)",
    )
    parser.add_argument(
        "--smoothing",
        type=float,
        default=None,
        metavar="MPC_H",
        help="Gaussian sigma, Mpc/h (default the shot-noise floor at n_g)",
    )
    parser.add_argument("--seed", type=int, default=2701, help="seed of the mocks' draws")
    parser.add_argument(
        "--no-multipoles",
        action="store_true",
        help="the Bull's Eye set only: no P0, P2 of the mocks (their multipoles and joint sets)",
    )
    add_sample_options(parser)
    parser.set_defaults(handler=run)


def add_sample_options(parser):
    """The options of the sample: columns, background, footprint, range."""
    _add_columns(parser)
    parser.add_argument(
        "--footprint",
        default="coverage",
        metavar="RULE_OR_FILE",
        help="coverage (default: the survey stage's HEALPix coverage map of the galaxies), "
        "bounds, or a HEALPix map FILE (pixels > 0 inside)",
    )
    parser.add_argument(
        "--max-distance",
        type=float,
        default=None,
        metavar="MPC_H",
        help="depth, comoving Mpc/h (default the n(z) rule of bullseye survey)",
    )
    parser.add_argument(
        "--min-distance",
        type=float,
        default=0.0,
        metavar="MPC_H",
        help="near edge, comoving Mpc/h (default 0)",
    )


def _add_columns(parser):
    parser.add_argument("--ra-col", default="RA", help="RA column, deg (default RA)")
    parser.add_argument("--dec-col", default="DEC", help="Dec column, deg (default DEC)")
    parser.add_argument("--z-col", default=None, help="redshift column (default Z)")
    parser.add_argument("--cz-col", default=None, help="cz column in km/s instead of --z-col")
    parser.add_argument(
        "--omega-m",
        type=float,
        default=0.3,
        help="flat background Omega_m the redshifts are read in (default 0.3)",
    )


def sample_of(args):
    """The catalogue's sample by the options (catalogue, footprint, near, far)."""
    from ..study.survey_geometry import catalog_sample

    return catalog_sample(
        args.catalog,
        ra=args.ra_col,
        dec=args.dec_col,
        redshift=args.z_col,
        cz=args.cz_col,
        omega_m=args.omega_m,
        footprint=args.footprint,
        max_distance=args.max_distance,
        min_distance=args.min_distance,
    )


def run(args):
    from ..inference.survey_calibration import calibrate_catalog

    catalog, footprint, near, far = sample_of(args)
    survey = calibrate_catalog(
        catalog,
        footprint,
        near,
        far,
        args.design,
        args.out,
        mocks_dir=args.mocks,
        n_mocks=args.n_mocks,
        density=args.density,
        smoothing=args.smoothing,
        seed=args.seed,
        multipoles=not args.no_multipoles,
        progress=print,
    )
    g, rows = survey.geometry, survey.rows
    print(
        f"{args.out}: {', '.join(survey.calibrations)} on {rows['used']} of {rows['made']} "
        f"mocks ({len(rows['failed'])} failed); footprint {g['footprint_sha256'][:16]}, "
        f"n_g {g['number_density_h3_mpc3']:.4g} (h/Mpc)^3, {g['min_distance_mpch']:.1f}-"
        f"{g['max_distance_mpch']:.1f} Mpc/h, z_eff {g['z_eff']:.4f}, {len(g['slabs'])} slabs"
    )
    return 0
