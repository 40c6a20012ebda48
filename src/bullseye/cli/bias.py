"""``bullseye bias``: tag particles by their initial density and measure the bias b."""


def add_tagging_arguments(parser):
    """``--tagging`` and ``--smoothing-radius``: the field the tags are drawn from."""
    parser.add_argument(
        "--tagging",
        choices=("cic", "painted", "gaussian", "grid"),
        default="cic",
        help="tagging field: delta_linear times the CIC window of one cell (cic, default), "
        "the PM's paint of the a_start particles (painted), a Gaussian of --smoothing-radius "
        "(gaussian) or delta_linear as stored (grid)",
    )
    parser.add_argument(
        "--smoothing-radius",
        type=float,
        default=None,
        metavar="MPC_H",
        help="radius R of --tagging gaussian, exp(-r^2/2R^2), Mpc/h (default 0.6667: the "
        "paper's 1 Mpc at h = 2/3)",
    )


def register(subparsers):
    parser = subparsers.add_parser(
        "bias",
        help="tagged fraction and bias b of the Lagrangian-tagged particles of a snapshot",
        description="Tag the particles whose initial density (ic/delta_linear on the "
        "Lagrangian grid, smoothed by the --tagging kernel) exceeds NU sigma, or read tags "
        "from a file, and measure "
        "b = sigma8(tagged)/sigma8(all) and sqrt(P_tagged/P_all) below K_MAX on the final "
        "real-space meshes (Poisson noise of the tagged set removed). With --target-bias, "
        "first find the NU that gives that b.",
    )
    parser.add_argument("snapshot", metavar="SNAPSHOT.h5", help="bullseye snapshot (HDF5)")
    parser.add_argument("--nu", type=float, default=1.0, help="tagging threshold (default 1)")
    parser.add_argument(
        "--target-bias", type=float, default=None, help="find the nu giving this b (paper 1.8)"
    )
    parser.add_argument(
        "--tags", metavar="FILE", help="tags per particle id from FILE instead of thresholding"
    )
    add_tagging_arguments(parser)
    parser.add_argument(
        "--k-max",
        type=float,
        default=None,
        help="upper end of the power ratio, h/Mpc, for the measurement and the --target-bias "
        "search (default 0.1, or 1.5 k_f = 3 pi / L in a box under 94.2 Mpc/h)",
    )
    parser.add_argument("--cell-size", type=float, default=None, metavar="MPC_H")
    parser.add_argument(
        "--write-tags", metavar="FILE", help="also write the tags used (HDF5 id, tagged)"
    )
    parser.add_argument("--threads", type=int, default=None, help="FFT threads (default all cores)")
    parser.set_defaults(handler=run)


def run(args):
    from .._errors import BullseyeError
    from .._fft import set_workers
    from ..fields.bias import find_nu_for_bias, measure_bias, read_tags, tag_particles, write_tags
    from ..snapshots.format import read_snapshot

    if args.threads is not None:
        set_workers(args.threads)
    if args.tags is not None and args.target_bias is not None:
        raise BullseyeError("--target-bias chooses the tags itself: it cannot take --tags")
    snapshot = read_snapshot(args.snapshot, load_initial_conditions=args.tags is None)
    nu = None
    if args.tags is not None:
        tags = read_tags(args.tags, snapshot.id)
    else:
        nu = args.nu
        if args.target_bias is not None:
            nu = find_nu_for_bias(
                snapshot,
                args.target_bias,
                kernel=args.tagging,
                smoothing_radius=args.smoothing_radius,
                cell_size=args.cell_size,
                k_max=args.k_max,
            )
        tags = tag_particles(snapshot, nu, args.tagging, args.smoothing_radius)
    if not tags.any():
        raise BullseyeError("no particle is tagged")
    result = measure_bias(snapshot, tags, nu=nu, cell_size=args.cell_size, k_max=args.k_max)
    if args.write_tags:
        write_tags(args.write_tags, snapshot.id, tags)
    print(f"tagged fraction {result['tagged_fraction']:.4f} ({result['n_tagged']} particles)")
    print(f"nu {'from tag file' if nu is None else f'{nu:.4f} (tagging {args.tagging})'}")
    print(f"b (sigma8 ratio) {result['b_sigma8']:.4f}")
    print(f"b (sqrt P ratio, k <= {result['k_max']:.4g} h/Mpc) {result['b_power']:.4f}")
    print(
        f"b (P_tm / P_mm, k <= {result['k_max']:.4g} h/Mpc) {result['b_cross']:.4f} "
        f"+- {result['b_cross_error']:.4f}"
    )
    return 0
