"""``bullseye run``: the whole study of the paper, or any study in a TOML file, in one command."""


def register(subparsers):
    p = subparsers.add_parser(
        "run",
        help="simulate, slice, measure and test; write tables, figures and report.html",
        description="Run (or resume) a study, a list of models (docs/config.md; the presets: "
        "the paper's high, high-biased and low models): their PM runs, existing snapshots or "
        "tagged subsets, real- and redshift-space slices, path-length and percolation "
        "statistics, the tests between them, tables, figures and report.html. Finished work in "
        "the run directory is recognised and skipped.",
    )
    p.add_argument(
        "--preset",
        default=None,
        help="tiny, quick (the default) or paper; with --config, the base the file overrides",
    )
    p.add_argument("--config", metavar="FILE.toml", help="study config (docs/config.md)")
    p.add_argument(
        "--realizations",
        type=int,
        metavar="N",
        help="boxes per simulated model without a count of its own",
    )
    p.add_argument(
        "--snapshots",
        nargs="+",
        metavar="LABEL=PATTERN",
        help="models of existing snapshots instead of the config's, e.g. high='a/*.h5' "
        "low='b/*.h5' (a high label also gets high_biased by tagging)",
    )
    p.add_argument(
        "--out", metavar="DIR", help="run directory (default bullseye-run-<config hash>)"
    )
    p.add_argument(
        "--backend",
        metavar="NAME",
        help='PM engine of the simulated models: "cpu" or "gpu" (JAX; needs the [gpu] extra); '
        "overrides [simulation] backend and enters the config hash",
    )
    p.add_argument("--workers", type=int, default=1, metavar="N", help="local worker processes")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the tasks on this Dask scheduler")
    p.add_argument(
        "--dask-local", type=int, metavar="N", help="start a Dask cluster of N workers here"
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument(
        "--no-estimate",
        action="store_true",
        help="skip the Omega_m estimate with the shipped calibration (docs/estimate.md)",
    )
    p.set_defaults(handler=handle)


def handle(args):
    import dataclasses

    from ..study import config as cfg
    from ..study.executor import make_executor
    from ..study.pipeline import check_out_dir, run
    from ..study.rundir import remove_stale_temporaries

    base = cfg.preset(args.preset) if args.preset else None
    config = cfg.load(args.config, base=base) if args.config else (base or cfg.preset("quick"))
    config = cfg.with_overrides(config, realizations=args.realizations, snapshots=args.snapshots)
    if args.backend is not None:  # SimulationConfig checks the name (and that JAX is there)
        simulation = dataclasses.replace(config.simulation, backend=args.backend)
        config = dataclasses.replace(config, simulation=simulation)
    out_dir = args.out or config.default_out_dir()
    check_out_dir(out_dir)  # before starting workers: nothing is written for a bad --out
    try:
        with make_executor(args.workers, args.scheduler, args.dask_local) as executor:
            # The estimate samples beside the tables and figures (run's ``ahead``) and goes
            # into the report with the run directory still locked (its ``then``).
            estimate = None if args.no_estimate else _RunEstimate(executor, args.quiet)
            hooks = {} if estimate is None else {"ahead": estimate.start, "then": estimate.finish}
            run(config, out_dir, executor=executor, quiet=args.quiet, **hooks)
    finally:
        # A worker that failed writing may still have been alive when the error was
        # reported; once the pool is shut down its temporaries are stale.
        remove_stale_temporaries(out_dir)
    return 0


class _RunEstimate:
    """The shipped calibration's estimate of the run: its sampling started beside the
    study's figures (:meth:`start`), then put into the report (:meth:`finish`), or the line
    saying why not."""

    def __init__(self, executor, quiet):
        self.executor, self.quiet, self.ahead = executor, quiet, None

    def start(self, out_dir):
        from ..inference.calibration import default_calibration_path
        from ..inference.run_estimate import start_estimate

        if default_calibration_path().exists():
            self.ahead = start_estimate(out_dir)

    def finish(self, out_dir):
        _estimate(out_dir, self.executor, self.quiet, self.ahead)


def _estimate(out_dir, executor, quiet, ahead=None):
    """The shipped calibration's estimate into the report, or the line saying why not."""
    import sys

    from ..inference.calibration import default_calibration_path
    from ..inference.run_estimate import estimate_run

    if not default_calibration_path().exists():
        return
    from .._errors import os_error_message, system_error
    from ..study.kernels import compile_note

    if not quiet and (note := compile_note(["estimate"])) is not None:
        print(note, file=sys.stderr, flush=True)

    made = True
    try:  # redone only when the run's outputs or the calibration changed
        refused, made = estimate_run(out_dir, executor=executor, ahead=ahead)
    except (OSError, RuntimeError) as exc:
        if (error := system_error(exc)) is None:
            raise
        refused = os_error_message(error)  # the study's outputs stand; only this is lost
    if not quiet:  # the last line names the report, as docs/cli.md says
        report = out_dir / "report.html"
        line = f"estimate: not made: {refused}; report: {report}" if refused else None
        line = line or f"estimate: in the report{'' if made else ' (up to date)'} {report}"
        print(line, file=sys.stderr, flush=True)
