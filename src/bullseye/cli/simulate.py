"""``bullseye simulate OUTPUT.h5``: one particle-mesh run to a = 1, written as a snapshot."""

import os

from .._errors import BullseyeError

#: The paper's two models (Thomas et al., section 2): 256^3 particles on a 256^3
#: mesh in 512 Mpc = 341.333 Mpc/h (h = 2/3), BBKS Gamma*h = 0.15 (gamma 0.225 h/Mpc).
PRESETS = {
    "paper-high": {"n_side": 256, "box_size": 1024.0 / 3.0, "omega_m": 1.0, "omega_lambda": 0.0},
    "paper-low": {"n_side": 256, "box_size": 1024.0 / 3.0, "omega_m": 0.34, "omega_lambda": 0.0},
}

#: Without a preset: the paper-high cosmology on 64^3 particles at the paper's 2 Mpc cell.
DEFAULTS = {"n_side": 64, "box_size": 256.0 / 3.0, "omega_m": 1.0, "omega_lambda": 0.0}


def register(subparsers):
    p = subparsers.add_parser(
        "simulate",
        help="run one particle-mesh simulation (to a = 1 by default) and write an HDF5 snapshot",
        description="Run a particle-mesh N-body simulation (2LPT initial conditions, "
        "kick-drift-kick with FastPM factors) from --a-start to --a-end (default a = 1) and "
        "write OUTPUT.h5 "
        "(docs/snapshot-format.md). Without --preset: the paper-high cosmology on 64^3 "
        "particles in 85.333 Mpc/h (seconds). Explicit options override a preset.",
    )
    p.add_argument("output", metavar="OUTPUT.h5", help="snapshot file to write")
    p.add_argument("--preset", choices=sorted(PRESETS), help="the paper's high or low model")
    p.add_argument("--n-side", type=int, metavar="N", help="particles per side (N^3 in all)")
    p.add_argument("--box-size", type=float, metavar="L", help="box side, comoving Mpc/h")
    p.add_argument("--omega-m", type=float, help="matter density today")
    p.add_argument("--omega-lambda", type=float, help="cosmological-constant density today")
    p.add_argument("--h", type=float, help="H0 / (100 km/s/Mpc) (default 2/3)")
    p.add_argument("--sigma8", type=float, help="linear rms in 8 Mpc/h top hats at a = 1")
    p.add_argument(
        "--gamma",
        type=float,
        help="BBKS shape in h/Mpc (default 0.225; the paper's Gamma*h = 0.15 is in 1/Mpc)",
    )
    p.add_argument("--n-s", type=float, help="primordial spectral index (default 1)")
    p.add_argument(
        "--power-spectrum",
        metavar="FILE",
        help="tabulated linear P(k) at a = 1: two columns, k in h/Mpc and P in (Mpc/h)^3",
    )
    p.add_argument("--seed", type=int, help="seed of the initial field (default 0)")
    p.add_argument("--steps", type=int, help="kick-drift-kick steps, linear in a")
    p.add_argument("--a-start", type=float, help="scale factor of the initial conditions")
    p.add_argument(
        "--a-end",
        type=float,
        help="scale factor of the snapshot (default 1; a survey's 1 / (1 + z_eff); sigma8 "
        "stays the amplitude at a = 1)",
    )
    p.add_argument("--mesh-factor", type=int, help="mesh cells per particle spacing (1 or 2)")
    p.add_argument(
        "--backend",
        metavar="NAME",
        help='PM engine: "cpu" (default) or "gpu" (JAX on its default device; needs the '
        "[gpu] extra)",
    )
    p.add_argument("--threads", type=int, metavar="N", help="threads for CIC and FFTs")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(handler=handle)


def _check_output(path):
    directory = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise BullseyeError(f"{path}: is a directory, not an output file")
    if not os.path.isdir(directory):
        raise BullseyeError(f"{path}: directory {directory} does not exist")
    if not os.access(directory, os.W_OK):
        raise BullseyeError(f"{path}: directory {directory} is not writable")


def _settings(args):
    values = dict(PRESETS[args.preset] if args.preset else DEFAULTS)
    for name in ("n_side", "box_size", "omega_m", "omega_lambda"):
        if getattr(args, name) is not None:
            values[name] = getattr(args, name)
    if not 0 < values["omega_m"] <= 2:
        raise BullseyeError(f"--omega-m must be in (0, 2], got {values['omega_m']}")
    if not -1 <= values["omega_lambda"] <= 2:
        raise BullseyeError(f"--omega-lambda must be in [-1, 2], got {values['omega_lambda']}")
    for option in ("n_side", "steps", "mesh_factor", "threads"):
        value = getattr(args, option, None) if option != "n_side" else values["n_side"]
        if value is not None and value < 1:
            flag = "--" + option.replace("_", "-")
            raise BullseyeError(f"{flag} must be a positive integer, got {value}")
    if not values["box_size"] > 0:
        raise BullseyeError(f"--box-size must be positive (Mpc/h), got {values['box_size']}")
    return values


def handle(args):
    import time

    import numba

    from .. import _fft
    from .._progress import Progress
    from ..sim.cosmology import Cosmology
    from ..sim.pm import SimulationConfig, simulate
    from ..snapshots.format import write_snapshot

    values = _settings(args)
    _check_output(args.output)
    cosmology_args = {"omega_m": values["omega_m"], "omega_lambda": values["omega_lambda"]}
    for name in ("h", "sigma8", "gamma", "n_s"):
        if getattr(args, name) is not None:
            cosmology_args[name] = getattr(args, name)
    if args.power_spectrum is not None:
        if not os.path.isfile(args.power_spectrum):
            raise BullseyeError(f"--power-spectrum {args.power_spectrum}: no such file")
        cosmology_args["power_spectrum_file"] = args.power_spectrum
    cosmology = Cosmology(**cosmology_args)
    config_args = {"n_side": values["n_side"], "box_size": values["box_size"]}
    for name in ("seed", "steps", "a_start", "a_end", "mesh_factor", "backend"):
        if getattr(args, name) is not None:
            config_args[name] = getattr(args, name)
    config = SimulationConfig(**config_args)
    if args.threads is not None:
        numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
        _fft.set_workers(args.threads)

    start = time.perf_counter()
    progress = Progress(config.steps, "simulate", enabled=None if not args.quiet else False)
    snapshot = simulate(cosmology, config, progress=progress)
    write_snapshot(args.output, snapshot)
    elapsed = time.perf_counter() - start
    if not args.quiet:
        c = cosmology
        spectrum = (
            f"P(k) table {c.power_spectrum_file}"
            if c.power_spectrum_file is not None
            else f"BBKS gamma = {c.gamma:.4g} h/Mpc (Gamma*h = {c.gamma * c.h:.4g} 1/Mpc)"
        )
        print(
            f"wrote {args.output}: {config.n_side}^3 particles, mesh {config.n_mesh}^3, "
            f"box {config.box_size:.6g} Mpc/h\n"
            f"  omega_m = {c.omega_m:.4g}, omega_lambda = {c.omega_lambda:.4g}, "
            f"h = {c.h:.4g}, sigma8 = {c.sigma8:.4g}, n_s = {c.n_s:.4g}, {spectrum}\n"
            f"  seed {config.seed}, a_start = {config.a_start:.4g} to a_end = "
            f"{config.a_end:.4g}, {config.steps} steps, "
            f"{elapsed:.1f} s"
        )
    return 0
