"""Reading config values: types, labels and file patterns, with one-line errors naming the key.

Shared by :mod:`bullseye.study.config` (the tables) and :mod:`bullseye.study.models`
(the ``[[models]]`` and ``[[comparisons]]`` lists). Only the TOML types are checked
here; whether a value is possible is the business of the type it builds (a
:class:`~bullseye.sim.pm.SimulationConfig`, a :class:`~bullseye.sim.cosmology.Cosmology`).
"""

import glob
import hashlib
import math
import re
from pathlib import Path

from .._errors import BullseyeError

#: Model labels and seed groups: lower-case letters, digits and _, starting with a letter.
LABEL = re.compile(r"^[a-z][a-z0-9_]*$")


def type_name(value):
    return {bool: "boolean", int: "integer", float: "number", str: "string"}.get(
        type(value), type(value).__name__
    )


def check_type(key, value, kind):
    """``value`` as ``kind`` (bool, int, float or str), or a one-line error naming ``key``."""
    if kind is bool:
        if not isinstance(value, bool):
            raise BullseyeError(f"{key}: expected true or false, got {type_name(value)} {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise BullseyeError(f"{key}: expected an integer, got {type_name(value)} {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise BullseyeError(f"{key}: expected a number, got {type_name(value)} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise BullseyeError(f"{key}: expected a finite number, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise BullseyeError(f"{key}: expected a string, got {type_name(value)} {value!r}")
        return value
    raise AssertionError(kind)


def coerce(key, value, kind):
    """Like :func:`check_type`; ``kind`` a 1-tuple means a non-empty list of that type."""
    if isinstance(kind, tuple):
        if not isinstance(value, list | tuple) or not value:
            raise BullseyeError(f"{key}: expected a non-empty list, got {type_name(value)}")
        return tuple(check_type(f"{key}[{i}]", v, kind[0]) for i, v in enumerate(value))
    return check_type(key, value, kind)


def check_table(key, value, known):
    """``value`` is a table whose keys are all in ``known``; return it."""
    if not isinstance(value, dict):
        raise BullseyeError(f"{key}: expected a table")
    for name in value:
        if name not in known:
            raise BullseyeError(f"{key}.{name}: unknown key (known: {', '.join(known)})")
    return value


def check_label(key, value):
    value = check_type(key, value, str)
    if not LABEL.match(value):
        raise BullseyeError(f"{key}: labels are lower-case letters, digits and _, got {value!r}")
    return value


def check_choice(key, values, choices):
    """Every entry of ``values`` is one of ``choices``, none repeated."""
    for v in values:
        if not isinstance(v, str) or v not in choices:
            raise BullseyeError(f"{key}: {v!r} is not one of {', '.join(choices)}")
    if len(set(values)) != len(values):
        raise BullseyeError(f"{key}: repeated entries in {list(values)}")


def positive(key, value, strict=True):
    if (value <= 0) if strict else (value < 0):
        raise BullseyeError(
            f"{key}: must be {'positive' if strict else 'non-negative'}, got {value}"
        )


def rename_error(prefix, exc, names):
    """A validator's ``"name must ..."`` message as ``"prefix.name: must ..."``.

    The frozen types validate themselves with messages that start with the field's
    name; the config names the key the field came from.
    """
    text = str(exc)
    name, _, rest = text.partition(" ")
    if name in names and not rest.startswith("="):
        return BullseyeError(f"{prefix}.{name}: {rest}")
    return BullseyeError(f"{prefix}: {text}")


def resolve_patterns(key, patterns, base_dir):
    """A path pattern or a list of them -> the matching files, resolved, sorted, no repeats.

    Relative patterns are taken from ``base_dir`` (the config file's directory).
    """
    if isinstance(patterns, str):
        patterns = [patterns]
    if not isinstance(patterns, list | tuple) or not all(isinstance(p, str) for p in patterns):
        raise BullseyeError(f"{key}: expected a path pattern or a list of them")
    if not patterns:
        raise BullseyeError(f"{key}: no files")
    paths = []
    for pattern in patterns:
        full = Path(pattern).expanduser()
        if not full.is_absolute():
            full = Path(base_dir) / full
        matched = sorted(glob.glob(str(full)))
        if not matched:
            raise BullseyeError(f"{key}: no file matches {pattern!r}")
        paths.extend(str(Path(p).resolve()) for p in matched)
    return tuple(dict.fromkeys(paths))


def resolve_file(key, path, base_dir):
    """One existing file, resolved (relative paths from ``base_dir``)."""
    path = check_type(key, path, str)
    full = Path(path).expanduser()
    if not full.is_absolute():
        full = Path(base_dir) / full
    if not full.is_file():
        raise BullseyeError(f"{key}: no such file {path!r}")
    return str(full.resolve())


def file_hash(path, chunk=1 << 24):
    """sha256 (hex) of a file's bytes."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            while block := f.read(chunk):
                digest.update(block)
    except OSError as exc:
        raise BullseyeError(f"{path}: cannot read ({exc.strerror})") from None
    return digest.hexdigest()
