"""``bullseye estimate``: f, f sigma8, Omega_m and b of a data set (docs/estimate.md)."""

import argparse
import sys
from pathlib import Path


def _prior(text):
    try:
        name, bounds = text.split("=")
        low, high = (float(v) for v in bounds.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=LOW,HIGH, got {text!r}") from None
    return name.strip(), (low, high)


def register(subparsers):
    p = subparsers.add_parser(
        "estimate",
        help="f, f sigma8, Omega_m, sigma8 and b_eff of a run's models (galaxy calibration)",
        description="Estimate the growth rate f, f sigma8, Omega_m (flat background), "
        "sigma8 and the tracers' b_eff of each model of a run directory with the galaxy "
        "calibration (default: the shipped bundles, one per spectrum): the Bull's Eye "
        "statistics, the multipoles P0, P2 and both jointly, the tracer model "
        "marginalised; medians with 68% and 95% intervals. A model whose setup differs "
        "from the calibration's is refused in one line. --legacy estimates with the 0.8 "
        "grid calibration (its snapshots and slice-file inputs, --b, --prior).",
    )
    p.add_argument(
        "inputs", nargs="+", metavar="INPUT", help="a run directory, snapshot files or slice files"
    )
    p.add_argument(
        "--calibration", metavar="FILE.h5",
        help="a galaxy calibration bundle (default: the shipped ones); with --legacy a 0.8 file",
    )  # fmt: skip
    p.add_argument(
        "--legacy", action="store_true",
        help="the 0.8 estimator and its grid calibration (Lagrangian tags on common seeds)",
    )  # fmt: skip
    p.add_argument("--output", metavar="CSV", help="default: RUN_DIR/estimate/estimate.csv")
    p.add_argument("--models", nargs="+", metavar="NAME", help="the run's models to estimate")
    p.add_argument("--b", type=float, metavar="B", help="--legacy: the tracers' bias, when known")
    p.add_argument(
        "--prior",
        type=_prior,
        action="append",
        default=[],
        metavar="NAME=LOW,HIGH",
        help="--legacy: flat prior on omega_m, sigma8 or b (default: the calibration's range)",
    )
    p.add_argument(
        "--no-figures",
        action="store_true",
        help="only the CSV (and the report section): no posterior or calibration figures",
    )
    p.add_argument(
        "--pdf",
        action="store_true",
        help="the figures as PDF too (print copies; else PNG only, as the report embeds)",
    )
    p.add_argument("--workers", type=int, default=1, metavar="N", help="local worker processes")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(handler=handle)


def handle(args):
    if args.legacy:
        return handle_legacy(args)
    # the estimators are imported by the handlers only: `bullseye --help` and every other
    # command's parser stay clear of them (start-up time, tests/cli's heavy-module test)
    from .._errors import BullseyeError
    from ..inference.estimate_result import format_rows
    from ..inference.galaxy_run import bundles_for, estimate_run
    from ..inference.report import (
        estimate_html,
        galaxy_precision,
        insert_estimate_section,
        used_bundles,
    )

    if args.b is not None or args.prior:
        raise BullseyeError(
            "--b and --prior belong to --legacy: the galaxy calibration marginalises the "
            "tracer model under its own flat priors"
        )
    run_dir = Path(args.inputs[0])
    if len(args.inputs) != 1 or not (run_dir / "config.toml").exists():
        raise BullseyeError(
            f"{args.inputs[0]}: the galaxy calibration estimates a run directory (one, with "
            "its config.toml); snapshots and slice files go through --legacy"
        )
    bundles = bundles_for(args.calibration)
    result = estimate_run(
        run_dir,
        bundles,
        figures=not args.no_figures,
        output=args.output,
        models=args.models,
        pdf=args.pdf,
    )
    for line in result.refused:
        print(f"bullseye estimate: not estimated: {line}", file=sys.stderr)
    print(format_rows(result.rows))
    print(f"wrote {result.output}")
    if (run_dir / "report.html").exists():
        used = used_bundles(bundles, result.rows)
        precision = galaxy_precision(used, bundles)
        label = ", ".join(str(p) for p in used)
        section = estimate_html(result, run_dir, label, precision)
        if insert_estimate_section(run_dir / "report.html", section):
            print(f"report: {run_dir / 'report.html'}")  # the last line names it
    return 0


def handle_legacy(args):
    """The 0.8 estimator (``--legacy``): run directories, snapshots or slice files with a
    grid calibration of Lagrangian tags."""
    from ..inference.estimate import estimate
    from ..inference.estimate_result import format_rows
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
            pdf=args.pdf,
        )
    for line in result.refused:
        print(f"bullseye estimate: not estimated: {line}", file=sys.stderr)
    print(format_rows(result.rows))
    print(f"wrote {result.output}")
    if len(args.inputs) == 1:
        from ..inference.report import estimate_html, insert_estimate_section

        run_dir = Path(args.inputs[0])
        if (run_dir / "report.html").exists():
            label = args.calibration or "the shipped calibration"
            section = estimate_html(result, run_dir, label, result.precision)
            if insert_estimate_section(run_dir / "report.html", section):
                print(f"report: {run_dir / 'report.html'}")  # the last line names it
    return 0
