"""Atomic file output: write to a temporary name beside the target, then rename.

A reader never sees a half-written file, and an interrupted write leaves only a
temporary file that the next write of the same target replaces.
"""

import contextlib
import os
from pathlib import Path

import numpy as np

from ._errors import BullseyeError, system_error


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; rename it to ``path`` on success.

    On an exception the temporary file is removed and ``path`` is untouched. A
    system error comes out as an :class:`OSError` naming the file: h5py's (an OSError
    naming no file, or a RuntimeError) become one with the errno and file that HDF5
    quotes, and one naming no file, or the temporary (gone by the time the error is
    read), is given ``path``.
    Raises :class:`BullseyeError` when the directory cannot be written.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise BullseyeError(f"cannot write {path}: directory {directory} does not exist")
    if not os.access(directory, os.W_OK):
        raise BullseyeError(f"cannot write {path}: directory {directory} is not writable")
    tmp = directory / f".{path.name}.{os.getpid()}.tmp"
    try:
        yield tmp
        os.replace(tmp, path)
    except (OSError, RuntimeError) as exc:
        error = system_error(exc)
        if error is None:
            raise
        if error.filename in (None, tmp, str(tmp)):
            error.filename = str(path)
        if error is exc:
            raise
        raise error from exc
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def attribute_value(value):
    """An HDF5 attribute as a plain Python value (bytes decoded, numpy scalars unwrapped)."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value
