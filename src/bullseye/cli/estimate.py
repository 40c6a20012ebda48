"""``bullseye estimate``: f, f sigma8, Omega_m and b of a data set (docs/estimate.md)."""


def _prior(text):
    import argparse

    try:
        name, bounds = text.split("=")
        low, high = (float(v) for v in bounds.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=LOW,HIGH, got {text!r}") from None
    return name.strip(), (low, high)


def register(subparsers):
    p = subparsers.add_parser(
        "estimate",
        help="f, f sigma8, Omega_m and b from a run directory, snapshots or slices",
        description="Estimate the growth rate f, f sigma8, Omega_m (for the calibration's "
        "background) and the bias b of a data set from its Bull's Eye statistics and its "
        "Kaiser beta, with a calibration (default: the shipped one). Each statistic alone, "
        "the Bull's Eye statistics together, Kaiser beta with b known, and all jointly; "
        "medians with 68% and 95% intervals. A data setup that differs from the "
        "calibration's is refused.",
    )
    p.add_argument(
        "inputs", nargs="+", metavar="INPUT", help="a run directory, snapshot files or slice files"
    )
    p.add_argument("--calibration", metavar="FILE.h5", help="default: the shipped calibration")
    p.add_argument("--output", metavar="CSV", help="default: RUN_DIR/estimate/estimate.csv")
    p.add_argument("--models", nargs="+", metavar="NAME", help="the run's models to estimate")
    p.add_argument("--b", type=float, metavar="B", help="the tracers' bias, when known")
    p.add_argument(
        "--prior",
        type=_prior,
        action="append",
        default=[],
        metavar="NAME=LOW,HIGH",
        help="flat prior on omega_m, sigma8 or b (default: the calibration's range)",
    )
    p.add_argument(
        "--no-figures",
        action="store_true",
        help="only the CSV (and the report section): no posterior or calibration figures",
    )
    p.add_argument("--workers", type=int, default=1, metavar="N", help="local worker processes")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(handler=handle)


def handle(args):
    from ..inference.estimate import estimate, format_rows
    from ..study.executor import make_executor

    with make_executor(args.workers, None, None) as executor:
        result = estimate(
            args.inputs,
            calibration=args.calibration,
            output=args.output,
            models=args.models,
            b=args.b,
            priors=dict(args.prior),
            figures=not args.no_figures,
            executor=executor,
            quiet=args.quiet,
        )
    import sys

    for line in result.refused:
        print(f"bullseye estimate: not estimated: {line}", file=sys.stderr)
    print(format_rows(result.rows))
    print(f"wrote {result.output}")
    if len(args.inputs) == 1:
        from pathlib import Path

        from ..inference.calibrate import default_calibration_path
        from ..inference.calibration import read_calibration
        from ..inference.report import estimate_html, insert_estimate_section

        run_dir = Path(args.inputs[0])
        if (run_dir / "report.html").exists():
            precision = read_calibration(args.calibration or default_calibration_path()).precision
            label = args.calibration or "the shipped calibration"
            section = estimate_html(result, run_dir, label, precision)
            if insert_estimate_section(run_dir / "report.html", section):
                print(f"report: {run_dir / 'report.html'}")  # the last line names it
    return 0
