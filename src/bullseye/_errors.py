"""The one exception type for mistakes a user can make (bad input, bad files).

The CLI turns a :class:`BullseyeError` into a one-line message on stderr and
exit status 2; anything else is a programming error and stays a traceback.
A system error (:class:`OSError`: a full disk, a lost mount) is no programming
error either: :func:`os_error_message` gives its one line.
"""

import os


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
