"""``bullseye tracers``: tracers of a registered kind from a snapshot, written to a file."""


def _parameter(text):
    """``NAME=VALUE`` of ``--param``: VALUE an integer, a number, ``none`` or text."""
    import argparse

    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    if value.lower() == "none":
        return name, None
    for kind in (int, float):
        try:
            return name, kind(value)
        except ValueError:
            pass
    return name, value


def register(subparsers):
    # The kinds are checked by the registry when the command runs, so that --help does
    # not import the science code.
    parser = subparsers.add_parser(
        "tracers",
        help="tracers of a kind (lagrangian, density, fof, particles, hod) from a snapshot",
        description="Draw the tracers of one registered kind from a snapshot (and, for a "
        "kind in halos, its halos) and write them to a tracer file (HDF5: positions Mpc/h, "
        "velocities km/s, provenance). A number density keeps exactly round(n_g V) of the "
        "selected particles, drawn by --seed. The kinds and their parameters: docs/cli.md.",
    )
    parser.add_argument("snapshot", metavar="SNAPSHOT.h5", help="bullseye snapshot (HDF5)")
    parser.add_argument(
        "--kind",
        required=True,
        help="the tracer kind: lagrangian, density, fof, particles or hod (once halos exist)",
    )
    parser.add_argument(
        "--param",
        type=_parameter,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter of the kind (repeatable), e.g. nu=1.5, kernel=gaussian, "
        "log_m1=14.2; the rest take the kind's defaults (docs/cli.md)",
    )
    parser.add_argument(
        "--number-density",
        type=float,
        default=None,
        metavar="N_G",
        help="wanted tracers per (Mpc/h)^3 (hod: log M_min is solved for it)",
    )
    parser.add_argument(
        "--target-bias", type=float, default=None, help="lagrangian: the nu giving this b"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of every random draw (0)")
    parser.add_argument("--halos", metavar="FILE", help="halo catalogue of the snapshot (hod)")
    parser.add_argument("--out", required=True, metavar="TRACERS.h5", help="tracer file")
    parser.add_argument("--threads", type=int, default=None, help="FFT threads (default all cores)")
    parser.set_defaults(handler=run)


def run(args):
    from .._errors import BullseyeError
    from .._fft import set_workers
    from ..fields.bias import draw_tracers
    from ..snapshots.format import read_snapshot
    from ..tracers.registry import kind_parameters, tracer_kind
    from ..tracers.tracer_file import write_tracers

    if args.threads is not None:
        set_workers(args.threads)
    params = dict(args.param)
    if len(params) != len(args.param):
        raise BullseyeError("--param: a parameter is given twice")
    kind_parameters(args.kind, params)  # unknown names refused before the snapshot is read
    halos = None
    if args.halos is not None:
        if not tracer_kind(args.kind).needs_halos:
            raise BullseyeError(f"--halos: the {args.kind} kind reads no halos")
        from ..tracers.halos import read_halos

        halos = read_halos(args.halos)
    snapshot = read_snapshot(args.snapshot, load_initial_conditions=args.kind == "lagrangian")
    tracers = draw_tracers(
        snapshot, args.kind, args.seed, args.number_density, halos,
        target_bias=args.target_bias or 0.0, **params,
    )  # fmt: skip
    write_tracers(args.out, tracers)
    print(f"{args.kind} tracers: {tracers.n_tracers} in {tracers.box_size:g} Mpc/h")
    print(f"number density {tracers.number_density:.6g} (h/Mpc)^3")
    for key in ("nu", "log_m_min_used"):
        if tracers.provenance.get(key) is not None:
            print(f"{key} {float(tracers.provenance[key]):.4f}")
    print(f"written to {args.out}")
    return 0
