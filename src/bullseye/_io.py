"""Atomic file output: write to a temporary name beside the target, then rename.

A reader never sees a half-written file, and an interrupted write leaves only a
temporary file, ``.<name>.<host>.<pid>.<token>.tmp``: the host and process that
wrote it (so that its staleness is judged on the host that can see that process,
:func:`temporary_is_stale`) and a random token (so that a reused pid or a second
writer in one process never picks the same name).
"""

import contextlib
import os
import re
import secrets
import socket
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
    tmp = directory / temporary_name(path.name)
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


def host_name():
    """This machine's name as temporaries and task records carry it (no dots: the short name)."""
    return socket.gethostname().split(".")[0] or "localhost"


def temporary_name(name):
    """``.<name>.<host>.<pid>.<token>.tmp``: a temporary of ``name`` written by this process."""
    return f".{name}.{host_name()}.{os.getpid()}.{secrets.token_hex(4)}.tmp"


#: A temporary's name: ``.<name>.<host>.<pid>.<token>.tmp``, or before 0.9
#: ``.<name>.<pid>.tmp`` (written on this host).
_TEMPORARY = re.compile(
    r"^\..+?(?:\.(?P<host>[A-Za-z0-9_-]+)\.(?P<pid>\d+)\.(?P<token>[0-9a-f]{8})"
    r"|\.(?P<old_pid>\d+))\.tmp$"
)


def _process_start_time(pid):
    """The Unix time (s) a live process started, from /proc; None where it cannot be read."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            # The name (field 2) is in parentheses and may hold spaces: split after it.
            fields = f.read().rsplit(b")", 1)[1].split()
        with open("/proc/stat", "rb") as f:
            boot = next(int(line.split()[1]) for line in f if line.startswith(b"btime"))
    except (OSError, StopIteration, IndexError, ValueError):
        return None
    return boot + int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22: starttime, ticks


def process_alive(pid):
    """True while a process ``pid`` exists on this host (signal 0 checks, sends nothing;
    another user's process counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def temporary_is_stale(path):
    """True for a temporary of a writer on this host that is gone (never for another host's).

    Its writer is gone when no process has its pid, or when the process with that pid
    started after the temporary was last written (the pid was reused: a writer touches
    its temporary only while it runs). Another host's temporary is left alone: its
    processes cannot be seen from here (a shared file system); that host's next run
    judges it. Names that are no temporary of :func:`temporary_name` are never stale.
    """
    path = Path(path)
    match = _TEMPORARY.match(path.name)
    if match is None:
        return False
    if match["host"] is not None and match["host"] != host_name():
        return False
    pid = int(match["pid"] or match["old_pid"])
    if not process_alive(pid):
        return True
    started = _process_start_time(pid)
    try:
        written = path.stat().st_mtime
    except FileNotFoundError:
        return False  # its writer renamed or removed it meanwhile
    # /proc's start time has clock-tick resolution and btime whole seconds: 1 s of slack.
    return started is not None and started > written + 1.0


#: ``h5py.File`` options of every HDF5 file bullseye writes: no chunk cache, so each chunk
#: is filtered and written when the data are (a full disk fails that write), and none is
#: left dirty for the close. With the cache, a close that failed left chunks that HDF5 then
#: tried to flush as Python freed h5py's objects, and the process crashed (SIGSEGV, 3 of 3
#: runs writing a 32^3 snapshot with 0.1-0.8 MB free; 0 of 3 without the cache).
HDF5_WRITE = {"rdcc_nbytes": 0}

#: Bytes in one HDF5 chunk of a checksummed dataset: each chunk carries its own
#: fletcher32 checksum, so a damaged chunk is found however large the dataset.
CHUNK_BYTES = 1 << 20


def checksummed(shape, dtype):
    """``create_dataset`` options for a dataset stored with a fletcher32 checksum per chunk.

    Parameters
    ----------
    shape : tuple of int
        The dataset's shape.
    dtype : numpy dtype
        Its element type.

    Returns
    -------
    dict
        ``fletcher32`` and ``chunks`` (whole rows along the first axis, in equal
        chunks of at most about :data:`CHUNK_BYTES`); empty for a scalar, which HDF5
        cannot chunk.
    """
    shape = tuple(int(n) for n in shape)
    if not shape:
        return {}
    if 0 in shape:
        return {"fletcher32": True}  # h5py picks the chunks of an empty dataset
    row = int(np.dtype(dtype).itemsize * np.prod(shape[1:], dtype=np.int64))
    # Equal chunks: HDF5 stores the last chunk whole, so rows of CHUNK_BYTES // row each
    # would waste up to a chunk (110592 rows of 12 B took 2 MiB for 1.3 MB of data).
    n_chunks = -(-shape[0] * row // CHUNK_BYTES)  # ceil
    rows = max(1, -(-shape[0] // max(n_chunks, 1)))
    return {"fletcher32": True, "chunks": (rows, *shape[1:])}


def create_checked(group, name, data=None, *, shape=None, dtype=None):
    """``group.create_dataset`` with a fletcher32 checksum (:func:`checksummed`)."""
    if data is not None:
        data = np.asarray(data) if dtype is None else np.asarray(data, dtype=dtype)
        shape, dtype = data.shape, data.dtype
    options = checksummed(shape, dtype)
    return group.create_dataset(name, shape=shape, dtype=dtype, data=data, **options)


def read_dataset(f, name, path):
    """The whole dataset ``name`` of the open HDF5 file ``f``, read from ``path``.

    A dataset HDF5 cannot read (its fletcher32 checksum does not match: the file was
    damaged after it was written; or its chunk index is damaged) is a one-line
    :class:`BullseyeError` naming the file and the dataset. A system error (a lost
    mount: HDF5 quotes the errno) stays one. Files written without checksums (before
    0.9) read as before: HDF5 checks nothing there.
    """
    dataset = f[name]
    try:
        return dataset[()]
    except (OSError, RuntimeError) as exc:
        error = system_error(exc)
        if error is not None and error.errno is not None:
            raise error from exc  # HDF5 quoted a failed system call: not the file's fault
        reason = " ".join(str(exc).split())
        name = dataset.name.lstrip("/")  # its full path in the file
        raise BullseyeError(
            f"{path}: dataset {name} is corrupt ({reason}): the file was damaged after it "
            "was written; remake or copy it again"
        ) from None


def open_readable_hdf5(path):
    """Open ``path`` for reading with h5py, or raise the one-line :class:`BullseyeError`
    ``"PATH: not a readable HDF5 file (reason)"`` (missing, unreadable or not HDF5): the
    opening of the inference stage's files (training sets, calibrations)."""
    import h5py

    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise BullseyeError(f"{path}: not a readable HDF5 file ({exc.strerror or exc})") from None


def open_hdf5(path, what="an HDF5 file"):
    """Open ``path`` for reading with h5py, or raise a one-line :class:`BullseyeError`:
    ``"PATH: no such file"``, or ``"PATH: not WHAT (reason)"`` for a file h5py cannot
    open (``what`` names the kind of file the caller wanted, e.g. ``"an HDF5 snapshot"``)."""
    import h5py

    try:
        return h5py.File(path, "r")
    except FileNotFoundError:
        raise BullseyeError(f"{path}: no such file") from None
    except OSError as exc:
        reason = " ".join(str(exc).split())  # one line, whatever h5py's message holds
        raise BullseyeError(f"{path}: not {what} ({reason})") from None
