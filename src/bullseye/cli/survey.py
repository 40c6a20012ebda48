"""``bullseye survey``: the path statistics of a redshift catalogue in its own slabs."""


def register(subparsers):
    parser = subparsers.add_parser(
        "survey",
        help="path-length ratios radial / transverse in planar slabs of a redshift catalogue",
        description="Read CATALOG (FITS, ECSV or CSV: RA, Dec in deg and a redshift or cz), "
        "place it in a flat Lambda-CDM background of Omega_m (given, else the catalogue's "
        "provenance, else 0.3), find its footprint (--footprint) and depth (a quantile of "
        "the distances), drop and count blank, non-finite and z <= 0 rows (--strict refuses "
        "them), cut planar slabs through the observer across the footprint, smooth each "
        "wedge respecting its mask and write "
        "DIR/slab_statistics.csv: per slab and filling factor the mean void and structure "
        "path lengths along rays and arcs (cells) and their ratio, censored edge paths "
        "dropped; with --null (a real-space catalogue of the same footprint) the double "
        "ratio too (and DIR/null_slab_statistics.csv). Also writes the figures (the wedge of "
        "one slab with points, contours and mask, beside the null's; the median ratio curves) "
        "and DIR/report.html unless --no-report, and DIR/manifest.json (parameters, inputs' "
        "sha256, counts, outputs). A rerun with the same inputs and options reads the "
        "statistics back; outputs an earlier run made and this one does not are removed. "
        "Python: bullseye.survey.run.",
    )
    parser.add_argument("catalog", metavar="CATALOG", help="FITS, ECSV or CSV catalogue")
    parser.add_argument("--randoms", metavar="R", help="randoms catalogue (same columns)")
    parser.add_argument(
        "--null",
        metavar="NULL",
        help="a null catalogue of the same footprint: a real-space mock (labelled so when its "
        "provenance says real space) or randoms (labelled null)",
    )
    parser.add_argument("--ra-col", default="RA", help="RA column, deg (default RA)")
    parser.add_argument("--dec-col", default="DEC", help="Dec column, deg (default DEC)")
    parser.add_argument(
        "--z-col", default=None, help="redshift column, picks the frame (default Z)"
    )
    parser.add_argument("--cz-col", default=None, help="cz column in km/s instead of --z-col")
    parser.add_argument("--weight-col", default=None, help="weight column (default none)")
    parser.add_argument(
        "--omega-m",
        type=float,
        default=None,
        help="flat background Omega_m (default the catalogue's provenance, else 0.3: the "
        "summary says which)",
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="refuse rows otherwise dropped and counted (blank or non-finite cells, z <= 0)",
    )
    _add_footprint_options(parser)
    _add_depth_options(parser)
    parser.add_argument(
        "--smoothing",
        type=float,
        default=None,
        metavar="MPC_H",
        help="Gaussian sigma, Mpc/h, > 0 (default the shot-noise floor)",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="run directory")
    parser.add_argument(
        "--no-report", action="store_true", help="write the statistics only, no figures or report"
    )
    parser.add_argument(
        "--wedge-slab",
        type=int,
        default=None,
        metavar="K",
        help="the slab the wedge figure draws (default the middle one)",
    )
    parser.add_argument(
        "--calibration",
        default=None,
        metavar="FILE.h5",
        help="a survey calibration of this catalogue's geometry (bullseye survey-calibrate): "
        "also f sigma8(z_eff), f(z_eff) and Omega_m with 68%% and 95%% intervals, the HOD "
        "marginalised, per statistic set, into DIR/fsigma8.csv; a catalogue whose footprint "
        "or n(r) is not the calibration's is refused. The footprint is --footprint's rule "
        "(no --ra-range or --dec-range), the range the calibration's",
    )
    parser.set_defaults(handler=run)


def _add_footprint_options(parser):
    parser.add_argument(
        "--footprint",
        default="coverage",
        metavar="RULE_OR_FILE",
        help="coverage (default: the RA range less its largest gap, the Dec extremes and a "
        "HEALPix coverage map of the galaxies, needs healpy), bounds (the same without the "
        "map), or a HEALPix map FILE (pixels > 0 inside)",
    )
    parser.add_argument(
        "--ra-range",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        help="explicit RA bounds, deg, MIN > MAX wraps through 0 (default from --footprint)",
    )
    parser.add_argument(
        "--dec-range",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        help="explicit Dec bounds, deg (default from --footprint)",
    )


def _add_depth_options(parser):
    from ..survey.catalog import DEPTH_FRACTION

    parser.add_argument(
        "--max-distance",
        type=float,
        default=None,
        metavar="MPC_H",
        help="depth, comoving Mpc/h (default where dN/dr falls below --depth-fraction of its peak)",
    )
    parser.add_argument(
        "--depth-fraction",
        type=float,
        default=DEPTH_FRACTION,
        metavar="F",
        help=f"the default depth: where the galaxies' dN/dr in the footprint, in 5 Mpc/h bins, "
        f"falls below F of its peak (default {DEPTH_FRACTION}); those beyond are counted",
    )
    parser.add_argument(
        "--depth-quantile",
        type=float,
        default=None,
        metavar="Q",
        help="the depth at this quantile of the galaxies' distances instead (1 is the farthest)",
    )
    parser.add_argument(
        "--min-distance",
        type=float,
        default=0.0,
        metavar="MPC_H",
        help="near edge, comoving Mpc/h: nearer galaxies are left out and the wedges start "
        "there (default 0; cz 6000 km/s is 60 Mpc/h)",
    )


def command_line(name, args):
    """The options a command ran with, as a dict for its provenance."""
    options = {k: v for k, v in vars(args).items() if k not in ("handler", "command")}
    return {"command": f"bullseye {name}", "options": options}


def run(args):
    from pathlib import Path

    from ..survey.pipeline import run as run_survey
    from ..survey.pipeline import summary
    from ..survey.report import estimate_section, write_estimate_section

    survey = None
    if args.calibration is not None:
        survey = _calibration(args)
    manifest = run_survey(
        args.catalog,
        args.out,
        ra=args.ra_col,
        dec=args.dec_col,
        redshift=args.z_col,
        cz=args.cz_col,
        weight=args.weight_col,
        omega_m=args.omega_m,
        footprint=args.footprint,
        ra_range=args.ra_range,
        dec_range=args.dec_range,
        max_distance=args.max_distance,
        depth_fraction=args.depth_fraction,
        depth_quantile=args.depth_quantile,
        min_distance=args.min_distance,
        smoothing=args.smoothing,
        randoms=args.randoms,
        null=args.null,
        strict=args.strict,
        report=not args.no_report,
        wedge_slab=args.wedge_slab,
        command=command_line("survey", args),
    )
    print("\n".join(summary(manifest, args.out)))
    section = ""
    if survey is not None:
        lines, rows = _estimate(args, survey, manifest)
        print("\n".join(lines))
        section = estimate_section(rows, args.calibration)
    else:  # an earlier run's estimate does not stay beside these statistics
        Path(args.out, "fsigma8.csv").unlink(missing_ok=True)
    if not args.no_report:
        report = write_estimate_section(Path(args.out) / "report.html", section)
        print(f"report: {report}")  # the last line names the report
    return 0


def _calibration(args):
    """The survey calibration, read and checked against the options before any measuring."""
    from .._errors import BullseyeError
    from ..inference.survey_calibration import read_survey_calibration

    if args.ra_range is not None or args.dec_range is not None:
        raise BullseyeError(
            "--calibration takes the footprint by --footprint's rule, not --ra-range/--dec-range"
        )
    return read_survey_calibration(args.calibration)


def _estimate(args, survey, manifest):
    """Estimate with the survey calibration; write DIR/fsigma8.csv; the lines to print."""
    from pathlib import Path

    from ..inference.survey_estimate import (
        estimate_catalog,
        estimate_rows,
        write_estimate_csv,
    )
    from ..study.survey_geometry import catalog_sample

    g = survey.geometry
    catalog, footprint, _, _ = catalog_sample(
        args.catalog,
        ra=args.ra_col,
        dec=args.dec_col,
        redshift=args.z_col,
        cz=args.cz_col,
        weight=args.weight_col,
        omega_m=manifest["omega_m"]["value"],
        footprint=args.footprint,
        max_distance=g["max_distance_mpch"],
        min_distance=g["min_distance_mpch"],
        strict=args.strict,
    )
    estimates, _, _ = estimate_catalog(survey, catalog, footprint)
    rows = estimate_rows(estimates, survey, manifest["galaxies"]["used"])
    path = write_estimate_csv(Path(args.out) / "fsigma8.csv", rows)
    lines = [f"{path}: z_eff {survey.z_eff:.4f}, {survey.rows.get('used')} mocks"]
    for row in rows:
        lines.append(
            f"  {row['statistics']}: f sigma8(z_eff) {row['f_sigma8_median']:.3f} "
            f"[{row['f_sigma8_lo68']:.3f}, {row['f_sigma8_hi68']:.3f}] 68%, "
            f"[{row['f_sigma8_lo95']:.3f}, {row['f_sigma8_hi95']:.3f}] 95%; f(z_eff) "
            f"{row['f_median']:.3f} [{row['f_lo68']:.3f}, {row['f_hi68']:.3f}]; Omega_m "
            f"{row['omega_m_median']:.3f} [{row['omega_m_lo68']:.3f}, {row['omega_m_hi68']:.3f}]"
        )
    return lines, rows
