"""The ``bullseye`` command line: a thin layer over the public API.

Each subcommand lives in its own module here, exposing ``register(subparsers)``
which adds its parser and sets ``handler`` (a function of the parsed args that
returns an exit status). Modules import the heavy science code inside their
handlers so that ``bullseye --help`` stays fast.

A :class:`bullseye.BullseyeError` becomes one line on stderr and exit status 2, and
so does an :class:`OSError` (a full disk, a lost mount: the file and the reason).
"""

import argparse
import importlib
import sys

from .._errors import BullseyeError, hide_hdf5_teardown_reports, os_error_message, system_error
from .._version import __version__

#: Subcommand modules, in the order of the data flow.
COMMANDS = [
    "simulate",
    "import_",
    "run",
    "bias",
    "tracers",
    "slices",
    "multipoles",
    "measure",
    "mock",
    "survey",
    "calibrate",
    "design",
    "estimate",
]


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        # argparse's own usage dump is several lines; keep it to one.
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser():
    parser = _Parser(
        prog="bullseye",
        description="Measure the Bull's Eye redshift-space distortion (Thomas, Melott, "
        "Feldman & Shandarin) with path-length and percolation statistics.",
    )
    parser.add_argument("--version", action="version", version=f"bullseye {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f".{name}", __name__).register(sub)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    hide_hdf5_teardown_reports()
    try:
        return int(args.handler(args) or 0)
    except BullseyeError as exc:
        print(f"bullseye {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (OSError, RuntimeError) as exc:
        error = system_error(exc)  # h5py reports some as RuntimeError
        if error is None:
            raise
        print(f"bullseye {args.command}: error: {os_error_message(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"bullseye {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
