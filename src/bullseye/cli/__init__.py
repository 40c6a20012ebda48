"""The ``bullseye`` command line: a thin layer over the public API.

Each subcommand lives in its own module here, exposing ``register(subparsers)``
which adds its parser and sets ``handler`` (a function of the parsed args that
returns an exit status). Modules import the heavy science code inside their
handlers so that ``bullseye --help`` stays fast.

A :class:`bullseye.BullseyeError` becomes one line on stderr and exit status 2, and
so does an :class:`OSError` (a full disk, a lost mount: the file and the reason).
Run as the program (``bullseye``, ``python -m bullseye``: ``main()`` without
``argv``), a command that failed leaves through :func:`os._exit` once stdout,
stderr and the log files are flushed: after HDF5 failed to close a file (a full
disk), the interpreter's teardown frees h5py's objects of it and can crash
(SIGSEGV, exit 139) after the one line was printed. Called with ``argv`` (tests,
notebooks) it returns the status instead.
"""

import argparse
import importlib
import os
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
    "survey_calibrate",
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


def _failed(status, owns_process):
    """Leave a failed command: the status, or as the program ``os._exit`` once flushed.

    ``os._exit`` skips the interpreter's teardown, where HDF5's objects of a file it
    could not close crash the process (module docstring); what a command writes is
    written atomically, so nothing half-written is left behind for that.
    """
    if not owns_process:
        return status
    import contextlib
    import logging

    logging.shutdown()  # flushes (and closes) every log file
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(status)


def main(argv=None):
    owns_process = argv is None  # the program's own command line (module docstring)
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
        return _failed(2, owns_process)
    except (OSError, RuntimeError) as exc:
        error = system_error(exc)  # h5py reports some as RuntimeError
        if error is None:
            raise
        print(f"bullseye {args.command}: error: {os_error_message(error)}", file=sys.stderr)
        return _failed(2, owns_process)
    except KeyboardInterrupt:
        print(f"bullseye {args.command}: interrupted", file=sys.stderr)
        return _failed(130, owns_process)


if __name__ == "__main__":
    sys.exit(main())
