"""``bullseye survey``: the path statistics of a redshift catalogue in its own slabs."""


def register(subparsers):
    parser = subparsers.add_parser(
        "survey",
        help="path-length ratios radial / transverse in planar slabs of a redshift catalogue",
        description="Read CATALOG (FITS, ECSV or CSV: RA, Dec in deg and a redshift or cz), "
        "place it in a flat Lambda-CDM background of Omega_m, cut planar slabs through the "
        "observer across the footprint, smooth each wedge respecting its mask and write "
        "DIR/slab_statistics.csv: per slab and filling factor the mean void and structure "
        "path lengths along rays and arcs (cells) and their ratio, censored edge paths "
        "dropped; with --null (a real-space catalogue of the same footprint) the double "
        "ratio too (and DIR/null_slab_statistics.csv). Also writes the figures (the wedge of "
        "one slab with points, contours and mask, beside the null's; the median ratio curves) "
        "and DIR/report.html unless --no-report.",
    )
    parser.add_argument("catalog", metavar="CATALOG", help="FITS, ECSV or CSV catalogue")
    parser.add_argument("--randoms", metavar="R", help="randoms catalogue (same columns)")
    parser.add_argument("--null", metavar="REAL", help="real-space catalogue, same footprint")
    parser.add_argument("--ra-col", default="RA", help="RA column, deg (default RA)")
    parser.add_argument("--dec-col", default="DEC", help="Dec column, deg (default DEC)")
    parser.add_argument("--z-col", default="Z", help="redshift column, picks the frame")
    parser.add_argument("--cz-col", default=None, help="cz column in km/s instead of --z-col")
    parser.add_argument("--weight-col", default=None, help="weight column (default none)")
    parser.add_argument("--omega-m", type=float, default=0.3, help="flat background Omega_m")
    parser.add_argument(
        "--ra-range",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        help="footprint RA bounds, deg (default the catalogue's range)",
    )
    parser.add_argument(
        "--dec-range",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        help="footprint Dec bounds, deg (default the catalogue's range)",
    )
    parser.add_argument(
        "--max-distance",
        type=float,
        default=None,
        metavar="MPC_H",
        help="depth, comoving Mpc/h (default the farthest galaxy)",
    )
    parser.add_argument(
        "--min-distance",
        type=float,
        default=0.0,
        metavar="MPC_H",
        help="near edge, comoving Mpc/h: nearer galaxies are left out and the wedges start "
        "there (default 0; cz 6000 km/s is 60 Mpc/h)",
    )
    parser.add_argument(
        "--smoothing",
        type=float,
        default=None,
        metavar="MPC_H",
        help="Gaussian sigma, Mpc/h (default the shot-noise floor)",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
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
    parser.set_defaults(handler=run)


def _read(path, args):
    from ..survey.catalog import read_catalog

    return read_catalog(
        path,
        ra=args.ra_col,
        dec=args.dec_col,
        redshift=args.z_col,
        cz=args.cz_col,
        weight=args.weight_col,
        omega_m=args.omega_m,
    )


def command_line(name, args):
    """The options a command ran with, as a dict for its provenance."""
    options = {k: v for k, v in vars(args).items() if k not in ("handler", "command")}
    return {"command": f"bullseye {name}", "options": options}


def _provenance(args, footprint):
    """What the report shows first: the command, the footprint and a mock's own provenance."""
    from .._errors import BullseyeError
    from ..survey.catalog import catalog_provenance, read_table

    out = {**command_line("survey", args), "footprint": footprint.attributes()}
    try:
        out["catalogue provenance"] = catalog_provenance(read_table(args.catalog))
    except BullseyeError:
        out["catalogue provenance"] = "none (not a bullseye mock)"
    return out


def _write_outputs(out, args, rows, real_rows, catalog, null, footprint, randoms):
    """The statistics and their summary over slabs (one catalogue: errors from a jackknife
    over sky regions), then (unless --no-report) the figures and report.html."""
    from ..survey.ensemble import survey_ensemble
    from ..survey.figures import write_csv
    from ..survey.report import make_survey_figures, write_survey_report

    out.mkdir(exist_ok=True)
    write_csv(out / "slab_statistics.csv", rows)
    if real_rows is not None:
        write_csv(out / "null_slab_statistics.csv", real_rows)
    label = [{**r, "realization": 0} for r in rows]
    null_label = None if real_rows is None else [{**r, "realization": 0} for r in real_rows]
    ensemble = survey_ensemble(label, null_label)
    write_csv(out / "survey_ensemble.csv", ensemble)
    if args.no_report:
        return
    figures = make_survey_figures(
        out,
        catalog,
        footprint,
        rows,
        null,
        real_rows,
        randoms,
        args.max_distance,
        args.wedge_slab,
        min_distance=args.min_distance,
    )
    write_survey_report(
        out / "report.html",
        _provenance(args, footprint),
        figures,
        rows,
        real_rows,
        ensemble_rows=ensemble,
    )


def _check_distances(args):
    """Refuse a near edge that is negative or not nearer than the depth, before any reading."""
    from .._errors import BullseyeError

    if not args.min_distance >= 0:
        raise BullseyeError(f"--min-distance must be >= 0 Mpc/h, got {args.min_distance:g}")
    if args.max_distance is not None and not args.min_distance < args.max_distance:
        raise BullseyeError(
            f"--min-distance {args.min_distance:g} must be less than --max-distance "
            f"{args.max_distance:g} Mpc/h"
        )


def run(args):
    from pathlib import Path

    import numpy as np

    from .._errors import BullseyeError
    from ..survey.footprint import Footprint
    from ..survey.statistics import double_ratio, survey_cut, survey_statistics
    from .slices import check_output

    _check_distances(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise BullseyeError(f"{out} exists and is not a directory")
    check_output(out)
    catalog = _read(args.catalog, args)
    ra = args.ra_range or (float(catalog.ra.min()), float(np.nextafter(catalog.ra.max(), 361)))
    dec = args.dec_range or (float(catalog.dec.min()), float(catalog.dec.max()))
    footprint = Footprint.from_bounds(*ra, *dec)
    randoms = _read(args.randoms, args).position if args.randoms else None
    options = dict(
        max_distance=args.max_distance,
        min_distance=args.min_distance,
        smoothing_length=args.smoothing,
    )
    rows = survey_statistics(catalog, footprint, randoms, **options)
    null = real = None
    if args.null:
        null = _read(args.null, args)
        real = survey_statistics(null, footprint, randoms, **options)
        for kind in ("void", "structure"):
            for row, value in zip(rows, double_ratio(rows, real, kind), strict=True):
                row[f"{kind}_double_ratio"] = float(value)
    slabs = len({r["slab"] for r in rows})
    if args.wedge_slab is not None and not 0 <= args.wedge_slab < slabs:
        raise BullseyeError(f"--wedge-slab {args.wedge_slab} is not a slab (0 to {slabs - 1})")
    _write_outputs(out, args, rows, real, catalog, null, footprint, randoms)
    used, _ = survey_cut(catalog, footprint, args.max_distance, args.min_distance)
    at_01 = [r["void_ratio"] for r in rows if r["filling_factor"] == 0.1]
    print(
        f"{out / 'slab_statistics.csv'}: {slabs} slabs, "
        f"{used.n_galaxies} galaxies in the footprint and distance range; "
        "median void ratio at phi = 0.1: "
        f"{np.nanmedian(at_01):.4g}"
    )
    if not args.no_report:
        print(f"report: {out / 'report.html'}")  # the last line names the report
    return 0
