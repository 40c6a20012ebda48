"""The one exception type for mistakes a user can make (bad input, bad files).

The CLI turns a :class:`BullseyeError` into a one-line message on stderr and
exit status 2; anything else is a programming error and stays a traceback.
A system error (:class:`OSError`: a full disk, a lost mount) is no programming
error either: :func:`os_error_message` gives its one line, h5py's reports of one
become plain OSErrors (:func:`system_error`), and the tracebacks its deallocators
print after a failed write are kept off stderr (:func:`hide_hdf5_teardown_reports`).
"""

import os
import re
import sys
import traceback

#: How HDF5 quotes a failed system call in its error stack ("file write failed: time = ...,
#: filename = '...', file descriptor = 3, errno = 28, error message = 'No space left on device',
#: ..."), which h5py raises as an OSError naming no file or, from a failed flush, a RuntimeError.
_HDF5_SYSTEM_CALL = re.compile(
    r"filename = '(?P<file>[^']*)', file descriptor = -?\d+, "
    r"errno = (?P<errno>\d+), error message = '(?P<reason>[^']*)'"
)


class BullseyeError(Exception):
    """A problem with the user's input: a bad value, a missing or malformed file."""


def os_error_message(exc, path=None):
    """One line for an :class:`OSError`: ``FILE: reason``.

    Parameters
    ----------
    exc : OSError
        The error.
    path : path or None
        The file to name when ``exc`` names none (h5py's errors on writing and
        closing a file do not).

    Returns
    -------
    str
        The file and the C library's text for the error number (h5py puts a
        multi-line HDF5 error stack in ``strerror``), or without a number the
        error's own text on one line.
    """
    name = exc.filename if exc.filename is not None else path
    reason = os.strerror(exc.errno) if exc.errno else " ".join(str(exc).split())
    if isinstance(name, bytes | os.PathLike):
        name = os.fsdecode(name)
    return reason if name is None else f"{name}: {reason}"


def system_error(exc):
    """The :class:`OSError` behind an exception, or None if it is not a system error.

    Parameters
    ----------
    exc : BaseException
        The exception.

    Returns
    -------
    OSError or None
        For h5py's report of a failed system call inside HDF5 (an OSError naming no
        file, or from a failed flush a RuntimeError), a new OSError with the errno and
        the file that HDF5 quotes; any other OSError as it is; None otherwise.
    """
    if not isinstance(exc, OSError | RuntimeError):
        return None
    match = _HDF5_SYSTEM_CALL.search(str(exc))
    if match is not None:
        number = int(match["errno"])
        return OSError(number, os.strerror(number), match["file"])
    return exc if isinstance(exc, OSError) else None


def _is_hdf5_teardown(value, tb):
    """True for a failed system call raised in h5py's own code alone (a deallocator)."""
    files = [frame.f_code.co_filename for frame, _ in traceback.walk_tb(tb)]
    if not files or not all(name.startswith("h5py/") for name in files):
        return False
    return isinstance(value, OSError | RuntimeError) and bool(_HDF5_SYSTEM_CALL.search(str(value)))


def hide_hdf5_teardown_reports():
    """Keep h5py's deallocators from printing tracebacks after HDF5 could not write a file.

    When HDF5 cannot flush a file (a full disk), every object of that file that
    Python then frees fails again in h5py's deallocator, which prints a traceback on
    stderr (through ``sys.excepthook`` and ``sys.unraisablehook``) that no caller can
    catch (h5py issues 914 and 2160); the write's own error says it on one line. Other
    reports pass through. Installed once per process, by the CLI and in workers.
    """
    if getattr(sys.unraisablehook, "hides_hdf5_teardown", False):
        return
    excepthook, unraisablehook = sys.excepthook, sys.unraisablehook

    def quiet_excepthook(kind, value, tb):
        if not _is_hdf5_teardown(value, tb):
            excepthook(kind, value, tb)

    def quiet_unraisablehook(unraisable):
        if not _is_hdf5_teardown(unraisable.exc_value, unraisable.exc_traceback):
            unraisablehook(unraisable)

    quiet_unraisablehook.hides_hdf5_teardown = True
    sys.excepthook, sys.unraisablehook = quiet_excepthook, quiet_unraisablehook
