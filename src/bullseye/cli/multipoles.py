"""``bullseye multipoles``: P0, P2, P4 of a snapshot's density field and the Kaiser beta."""

from .slices import add_field_arguments, check_output, load_field_inputs


def register(subparsers):
    parser = subparsers.add_parser(
        "multipoles",
        help="power-spectrum multipoles P0, P2, P4 and beta (Kaiser) of a snapshot",
        description="Measure the multipoles of the CIC density field of SNAPSHOT.h5 (CIC "
        "window deconvolved, shells of width 2 pi / L, mu from the --axis line of sight) "
        "and write columns k (h/Mpc), p0, p2, p4 ((Mpc/h)^3), n_modes. Prints beta from "
        "P2/P0 (Kaiser) and from a Kaiser x Fingers-of-God fit, with errors, against k_max.",
    )
    add_field_arguments(parser)
    parser.add_argument(
        "--subtract-shot-noise",
        action="store_true",
        help="subtract the Poisson noise 1/n (right for tagged subsets; an overestimate at "
        "low k for particles that started on a lattice)",
    )
    parser.add_argument(
        "--k-max",
        default=None,
        metavar="K1,K2,...",
        help="upper ends (h/Mpc) for the beta estimates, none below the fundamental mode "
        "2 pi / L (default 0.05, 0.1, ... to half the Nyquist frequency, from 2 pi / L)",
    )
    parser.add_argument(
        "--damping",
        choices=("lorentzian", "gaussian"),
        default="lorentzian",
        help="Fingers-of-God factor of the fit (default lorentzian)",
    )
    parser.add_argument("--output", "-o", required=True, metavar="POLES.csv")
    parser.set_defaults(handler=run)


def _k_max_values(text):
    from .._errors import BullseyeError

    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise BullseyeError(f"--k-max must be comma-separated numbers, got {text!r}") from None
    if not values or not all(v > 0 for v in values):
        raise BullseyeError(f"--k-max values must be positive h/Mpc, got {text!r}")
    return values


def run(args):
    from ..fields.multipoles import check_k_max, kaiser_beta, snapshot_multipoles, write_multipoles

    k_max_values = _k_max_values(args.k_max)
    check_output(args.output)
    snapshot, tags = load_field_inputs(args)
    if k_max_values is not None:  # before any work: a k_max below every shell is refused
        k_max_values = check_k_max(k_max_values, snapshot.box_size, name="--k-max")
    poles = snapshot_multipoles(
        snapshot,
        args.space,
        args.axis,
        tags=tags,
        cell_size=args.cell_size,
        subtract_shot_noise=args.subtract_shot_noise,
    )
    header = [
        f"snapshot = {args.snapshot}; space = {args.space}; "
        f"biased = {tags is not None}; tagged particles = "
        f"{snapshot.n_particles if tags is None else int(tags.sum())}"
    ]
    write_multipoles(args.output, poles, header=header)
    beta = kaiser_beta(poles, k_max_values, damping=args.damping)
    cosmology = snapshot.cosmology()
    f = float(cosmology.growth_rate(snapshot.scale_factor))
    print(
        f"{args.output}: {len(poles.k)} shells; shot noise 1/n = {poles.shot_noise:.4g} "
        f"(Mpc/h)^3 ({'subtracted' if poles.shot_noise_subtracted else 'not subtracted'}); "
        f"linear f = {f:.4f} (Omega_m^0.6 = {snapshot.omega_m**0.6:.4f})"
    )
    print(
        f"{'k_max':>7} {'modes':>7} {'beta(P2/P0)':>17} {'beta(fit)':>17} "
        f"{'sigma_p Mpc/h':>17} {'chi2/dof':>10}"
    )
    for i in range(len(beta["k_max"])):
        print(
            f"{beta['k_max'][i]:7.3f} {int(beta['n_modes'][i]):7d} "
            f"{beta['beta_ratio'][i]:8.3f} +- {beta['beta_ratio_error'][i]:5.3f} "
            f"{beta['beta_fit'][i]:8.3f} +- {beta['beta_fit_error'][i]:5.3f} "
            f"{beta['sigma_p'][i]:8.3f} +- {beta['sigma_p_error'][i]:5.3f} "
            f"{beta['chi2'][i]:5.1f}/{beta['dof'][i]:<4.0f}"
        )
    return 0
