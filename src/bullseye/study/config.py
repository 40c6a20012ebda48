"""The study a ``bullseye run`` performs: presets, TOML files, validation, the config hash.

A :class:`RunConfig` is frozen and fully resolved: every value the pipeline
uses is in it, so its hash names the run directory and the same command run
again finds its own work. The schema is documented in docs/config.md.

A TOML file may start from a preset (``preset = "quick"``) and override any
key; unknown keys, wrong types and impossible values raise a one-line
:class:`bullseye.BullseyeError` naming the key.
"""

import dataclasses
import glob
import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .._errors import BullseyeError

#: The three models of the paper (Thomas et al. 2003, section 2).
PAPER_MODELS = ("high", "high_biased", "low")
#: The two simulated runs: the biased model is a subset of the ``high`` run.
SIMULATED_RUNS = ("high", "low")
SPACES = ("real", "redshift")
AXES = ("x", "y", "z")

#: Filling factors of the path-length curves (SCIENCE.md sec. 4: 0.01 to 0.5).
DEFAULT_FILLING_FACTORS = (
    0.01,
    0.02,
    0.03,
    0.05,
    0.075,
    0.1,
    0.125,
    0.15,
    0.2,
    0.25,
    0.3,
    0.35,
    0.4,
    0.45,
    0.5,
)


@dataclass(frozen=True)
class SimulationSettings:
    """Particle-mesh runs (table ``[simulation]``).

    Attributes
    ----------
    n_side : int
        Particles per side (n_side^3 particles).
    box_size : float
        Box side, comoving Mpc/h.
    a_start : float
        Scale factor of the 2LPT initial conditions.
    steps : int
        PM time steps from ``a_start`` to a = 1.
    mesh_factor : int
        PM mesh cells per particle spacing (per side).
    lpt_order : int
        1 (Zel'dovich) or 2 (2LPT) initial conditions.
    sigma8 : float
        Linear-theory normalisation at a = 1 (top hat, 8 Mpc/h).
    gamma : float
        BBKS shape parameter, h/Mpc.
    omega_m_high, omega_m_low : float
        Omega_m of the high and low runs; both open (Omega_Lambda = 0)
        unless ``flat_low`` is true, which makes the low run flat Lambda.
    """

    n_side: int = 128
    box_size: float = 170.667
    a_start: float = 0.05
    steps: int = 30
    mesh_factor: int = 1
    lpt_order: int = 2
    sigma8: float = 0.93
    gamma: float = 0.225
    omega_m_high: float = 1.0
    omega_m_low: float = 0.34
    flat_low: bool = False


@dataclass(frozen=True)
class SliceSettings:
    """Slice ensembles (table ``[slices]``; SCIENCE.md sec. 3).

    Attributes
    ----------
    stride : int
        Keep every ``stride``-th mesh plane.
    thickness : int
        Slice thickness in mesh cells.
    smoothing_fraction : float
        Gaussian smoothing length as a fraction of the slice's correlation length.
    cell_size : float or None
        Mesh cell, Mpc/h; None means the particle spacing (box_size / n_side).
    spaces : tuple of str
        ``real`` and/or ``redshift``.
    axes : tuple of str
        Line-of-sight axes among ``x``, ``y``, ``z``.
    """

    stride: int = 4
    thickness: int = 1
    smoothing_fraction: float = 0.5
    cell_size: float | None = None
    spaces: tuple = SPACES
    axes: tuple = AXES


@dataclass(frozen=True)
class StatisticsSettings:
    """Path lengths, percolation and the tests (table ``[statistics]``).

    Attributes
    ----------
    filling_factors : tuple of float
        Filling factors of the path-length curves, each in (0, 1).
    path_stride : int
        Use every ``path_stride``-th row and column for the paths (SCIENCE.md sec. 4).
    test_filling_factor : float
        Filling factor of the paper's Table 1 (0.1); must be one of ``filling_factors``.
    nu : float
        Bias threshold: particles whose linear density exceeds nu sigma are tagged.
    target_bias : float
        When > 0, ignore ``nu`` and tag at the nu whose b = sigma8(tagged) /
        sigma8(all) equals it, per realization (the paper's b is 1.8); 0 is off.
    """

    filling_factors: tuple = DEFAULT_FILLING_FACTORS
    path_stride: int = 4
    test_filling_factor: float = 0.1
    nu: float = 1.0
    target_bias: float = 0.0


@dataclass(frozen=True)
class RunConfig:
    """One fully resolved study.

    Attributes
    ----------
    name : str
        The preset it started from (informational; not part of the hash).
    realizations : int
        Independent boxes per simulated model.
    seed : int
        Base seed; each run's seed is derived from it (see :meth:`seed_for`).
    share_seeds : bool
        Use the same seed for the high and low runs of one realization.
    simulation, slices, statistics
        The sections above.
    snapshots : tuple of (str, tuple of str)
        Existing snapshot files per model label (``[snapshots]``); when given,
        nothing is simulated. Paths are resolved and sorted.
    """

    name: str = "quick"
    realizations: int = 1
    seed: int = 0
    share_seeds: bool = False
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    slices: SliceSettings = field(default_factory=SliceSettings)
    statistics: StatisticsSettings = field(default_factory=StatisticsSettings)
    snapshots: tuple = ()

    def to_dict(self):
        """Plain nested dict of the config (lists for tuples), TOML/JSON friendly."""
        d = dataclasses.asdict(self)
        d["snapshots"] = {label: list(paths) for label, paths in self.snapshots}
        return json.loads(json.dumps(d))

    def hash(self):
        """sha256 (hex) of everything that determines the results (not ``name``)."""
        d = self.to_dict()
        d.pop("name")
        if self.snapshots:
            d.pop("simulation")
            d.pop("realizations")
            d.pop("seed")
            d.pop("share_seeds")
        text = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def default_out_dir(self):
        """``bullseye-run-<first 12 hex digits of the hash>``."""
        return Path(f"bullseye-run-{self.hash()[:12]}")

    def seed_for(self, run, realization):
        """Deterministic seed of one simulated run.

        Derived from the base seed, the run (``high`` or ``low``, left out when
        ``share_seeds``) and the realization index, so that models get
        distinct seeds by default and adding realizations keeps earlier ones.
        """
        tag = "shared" if self.share_seeds else run
        text = f"bullseye-seed:{self.seed}:{tag}:{realization}"
        return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")

    @property
    def models(self):
        """Model labels analysed: the paper's three, or the labels of ``snapshots``."""
        if not self.snapshots:
            return PAPER_MODELS
        labels = [label for label, _ in self.snapshots]
        if "high" in labels and "high_biased" not in labels:
            labels.insert(labels.index("high") + 1, "high_biased")
        return tuple(labels)

    @property
    def cell_size(self):
        """Slice mesh cell in Mpc/h (simulated runs)."""
        if self.slices.cell_size is not None:
            return self.slices.cell_size
        return self.simulation.box_size / self.simulation.n_side


# --- presets -----------------------------------------------------------------------

#: Named studies. ``quick`` is the default of ``bullseye run``.
PRESETS = {
    "tiny": RunConfig(
        name="tiny",
        realizations=1,
        simulation=SimulationSettings(n_side=48, box_size=64.0, a_start=0.05, steps=8),
        slices=SliceSettings(stride=2),
        statistics=StatisticsSettings(path_stride=2),
    ),
    "quick": RunConfig(
        name="quick",
        realizations=1,
        simulation=SimulationSettings(n_side=128, box_size=170.667, a_start=0.05, steps=30),
    ),
    "paper": RunConfig(
        name="paper",
        realizations=3,
        simulation=SimulationSettings(n_side=256, box_size=341.333, a_start=0.05, steps=30),
    ),
}


def preset(name):
    """The preset called ``name`` (``tiny``, ``quick`` or ``paper``)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise BullseyeError(
            f"preset: unknown preset {name!r} (choose from {', '.join(PRESETS)})"
        ) from None


# --- validation ----------------------------------------------------------------------

_SECTIONS = {
    "simulation": SimulationSettings,
    "slices": SliceSettings,
    "statistics": StatisticsSettings,
}
_TOP_KEYS = ("preset", "realizations", "seed", "share_seeds", "snapshots", *_SECTIONS)
_LABEL = re.compile(r"^[a-z][a-z0-9_]*$")


def _type_name(value):
    return {bool: "boolean", int: "integer", float: "number", str: "string"}.get(
        type(value), type(value).__name__
    )


def _check_type(key, value, kind):
    """Coerce ``value`` to ``kind`` or raise a one-line error naming ``key``."""
    if kind is bool:
        if not isinstance(value, bool):
            raise BullseyeError(f"{key}: expected true or false, got {_type_name(value)} {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise BullseyeError(f"{key}: expected an integer, got {_type_name(value)} {value!r}")
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise BullseyeError(f"{key}: expected a number, got {_type_name(value)} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise BullseyeError(f"{key}: expected a finite number, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise BullseyeError(f"{key}: expected a string, got {_type_name(value)} {value!r}")
        return value
    raise AssertionError(kind)


_FIELD_KINDS = {
    # simulation
    "simulation.n_side": int,
    "simulation.box_size": float,
    "simulation.a_start": float,
    "simulation.steps": int,
    "simulation.mesh_factor": int,
    "simulation.lpt_order": int,
    "simulation.sigma8": float,
    "simulation.gamma": float,
    "simulation.omega_m_high": float,
    "simulation.omega_m_low": float,
    "simulation.flat_low": bool,
    # slices
    "slices.stride": int,
    "slices.thickness": int,
    "slices.smoothing_fraction": float,
    "slices.cell_size": float,
    "slices.spaces": (str,),
    "slices.axes": (str,),
    # statistics
    "statistics.filling_factors": (float,),
    "statistics.path_stride": int,
    "statistics.test_filling_factor": float,
    "statistics.nu": float,
    "statistics.target_bias": float,
    # top level
    "realizations": int,
    "seed": int,
    "share_seeds": bool,
}


def _coerce(key, value):
    kind = _FIELD_KINDS[key]
    if isinstance(kind, tuple):
        if not isinstance(value, list | tuple) or not value:
            raise BullseyeError(f"{key}: expected a non-empty list, got {_type_name(value)}")
        return tuple(_check_type(f"{key}[{i}]", v, kind[0]) for i, v in enumerate(value))
    return _check_type(key, value, kind)


def _check_string_choice(key, values, choices):
    for v in values:
        if not isinstance(v, str) or v not in choices:
            raise BullseyeError(f"{key}: {v!r} is not one of {', '.join(choices)}")
    if len(set(values)) != len(values):
        raise BullseyeError(f"{key}: repeated entries in {list(values)}")


def _positive(key, value, strict=True):
    if (value <= 0) if strict else (value < 0):
        raise BullseyeError(
            f"{key}: must be {'positive' if strict else 'non-negative'}, got {value}"
        )


def validate(config):
    """Check every value of ``config`` for possibility; return it unchanged.

    Raises a one-line :class:`BullseyeError` naming the offending key.
    """
    s, sl, st = config.simulation, config.slices, config.statistics
    _positive("realizations", config.realizations)
    _positive("seed", config.seed, strict=False)
    if s.n_side < 8:
        raise BullseyeError(f"simulation.n_side: must be at least 8, got {s.n_side}")
    if s.n_side > 2048:
        raise BullseyeError(f"simulation.n_side: at most 2048 on one machine, got {s.n_side}")
    _positive("simulation.box_size", s.box_size)
    if not 0 < s.a_start < 1:
        raise BullseyeError(f"simulation.a_start: must lie in (0, 1), got {s.a_start}")
    _positive("simulation.steps", s.steps)
    _positive("simulation.mesh_factor", s.mesh_factor)
    if s.lpt_order not in (1, 2):
        raise BullseyeError(f"simulation.lpt_order: must be 1 or 2, got {s.lpt_order}")
    _positive("simulation.sigma8", s.sigma8)
    _positive("simulation.gamma", s.gamma)
    for key in ("omega_m_high", "omega_m_low"):
        value = getattr(s, key)
        if not 0 < value <= 2:
            raise BullseyeError(f"simulation.{key}: must lie in (0, 2], got {value}")
    _positive("slices.stride", sl.stride)
    _positive("slices.thickness", sl.thickness)
    if not 0 < sl.smoothing_fraction <= 4:
        raise BullseyeError(
            f"slices.smoothing_fraction: must lie in (0, 4], got {sl.smoothing_fraction}"
        )
    if sl.cell_size is not None:
        _positive("slices.cell_size", sl.cell_size)
    _check_string_choice("slices.spaces", sl.spaces, SPACES)
    _check_string_choice("slices.axes", sl.axes, AXES)
    if not config.snapshots and sl.stride > s.n_side:
        raise BullseyeError(
            f"slices.stride: {sl.stride} exceeds simulation.n_side {s.n_side} (no slice left)"
        )
    for i, phi in enumerate(st.filling_factors):
        if not 0 < phi < 1:
            raise BullseyeError(f"statistics.filling_factors[{i}]: must lie in (0, 1), got {phi}")
    if list(st.filling_factors) != sorted(set(st.filling_factors)):
        raise BullseyeError("statistics.filling_factors: must be increasing without repeats")
    _positive("statistics.path_stride", st.path_stride)
    if not any(abs(phi - st.test_filling_factor) < 1e-12 for phi in st.filling_factors):
        raise BullseyeError(
            f"statistics.test_filling_factor: {st.test_filling_factor} is not one of "
            "statistics.filling_factors"
        )
    if not -5 < st.nu < 5:
        raise BullseyeError(f"statistics.nu: must lie in (-5, 5) sigma, got {st.nu}")
    if not (st.target_bias == 0 or 1 < st.target_bias < 10):
        raise BullseyeError(
            f"statistics.target_bias: must be 0 (off) or in (1, 10), got {st.target_bias}"
        )
    for label, paths in config.snapshots:
        if not paths:
            raise BullseyeError(f"snapshots.{label}: no files")
    return config


def _resolve_snapshots(key, table, base_dir):
    """``{label: pattern or [patterns]}`` -> sorted tuple of (label, (paths...))."""
    if not isinstance(table, dict) or not table:
        raise BullseyeError(f"{key}: expected a table of label = pattern(s)")
    result = []
    for label, patterns in table.items():
        name = f"{key}.{label}"
        if not _LABEL.match(label):
            raise BullseyeError(f"{name}: labels are lower-case letters, digits and _")
        if label == "high_biased":
            raise BullseyeError(f"{name}: high_biased is made by tagging the high snapshots")
        if isinstance(patterns, str):
            patterns = [patterns]
        if not isinstance(patterns, list) or not all(isinstance(p, str) for p in patterns):
            raise BullseyeError(f"{name}: expected a path pattern or a list of them")
        paths = []
        for pattern in patterns:
            full = Path(pattern).expanduser()
            if not full.is_absolute():
                full = Path(base_dir) / full
            matched = sorted(glob.glob(str(full)))
            if not matched:
                raise BullseyeError(f"{name}: no file matches {pattern!r}")
            paths.extend(str(Path(p).resolve()) for p in matched)
        result.append((label, tuple(dict.fromkeys(paths))))
    return tuple(result)


def from_dict(data, base=None, base_dir="."):
    """Build a validated :class:`RunConfig` from a nested dict (a parsed TOML file).

    Parameters
    ----------
    data : dict
        Keys as in docs/config.md. ``preset`` picks the starting point.
    base : RunConfig or None
        Starting point when ``data`` names no preset (default: ``quick``).
    base_dir : path
        Directory that relative snapshot patterns are taken from.
    """
    if not isinstance(data, dict):
        raise BullseyeError("config: expected a table")
    for key in data:
        if key not in _TOP_KEYS:
            raise BullseyeError(f"{key}: unknown key (known: {', '.join(_TOP_KEYS)})")
    if "preset" in data:
        if not isinstance(data["preset"], str):
            raise BullseyeError("preset: expected a string")
        base = preset(data["preset"])
    elif base is None:
        base = PRESETS["quick"]
    changes = {}
    for section, cls in _SECTIONS.items():
        if section not in data:
            continue
        table = data[section]
        if not isinstance(table, dict):
            raise BullseyeError(f"{section}: expected a table [{section}]")
        known = [f.name for f in dataclasses.fields(cls)]
        values = {}
        for key, value in table.items():
            if key not in known:
                raise BullseyeError(f"{section}.{key}: unknown key (known: {', '.join(known)})")
            values[key] = _coerce(f"{section}.{key}", value)
        changes[section] = dataclasses.replace(getattr(base, section), **values)
    for key in ("realizations", "seed", "share_seeds"):
        if key in data:
            changes[key] = _coerce(key, data[key])
    if "snapshots" in data:
        changes["snapshots"] = _resolve_snapshots("snapshots", data["snapshots"], base_dir)
    return validate(dataclasses.replace(base, **changes))


def load(path, base=None):
    """Read and validate a TOML config file; see :func:`from_dict`."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise BullseyeError(f"{path}: no such config file") from None
    except OSError as exc:
        raise BullseyeError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BullseyeError(f"{path}: not valid TOML ({exc})") from None
    try:
        return from_dict(data, base=base, base_dir=path.parent)
    except BullseyeError as exc:
        raise BullseyeError(f"{path}: {exc}") from None


def with_overrides(config, realizations=None, snapshots=None, base_dir="."):
    """The config with command-line overrides applied and validated.

    ``snapshots`` is a list of ``LABEL=PATTERN`` strings (``--snapshots``).
    """
    changes = {}
    if realizations is not None:
        changes["realizations"] = _coerce("realizations", realizations)
    if snapshots:
        table = {}
        for item in snapshots:
            label, sep, pattern = item.partition("=")
            if not sep or not label or not pattern:
                raise BullseyeError(f"--snapshots: expected LABEL=PATTERN, got {item!r}")
            table.setdefault(label, []).append(pattern)
        changes["snapshots"] = _resolve_snapshots("--snapshots", table, base_dir)
    return validate(dataclasses.replace(config, **changes))


def to_toml(config):
    """The resolved config as TOML text (what the run directory's config.toml holds)."""
    d = config.to_dict()
    lines = [f"# bullseye run config (resolved); hash {config.hash()}", f'preset = "{d["name"]}"']
    for key in ("realizations", "seed", "share_seeds"):
        lines.append(f"{key} = {_toml_value(d[key])}")
    for section in _SECTIONS:
        lines.append(f"\n[{section}]")
        for key, value in d[section].items():
            if value is None:
                lines.append(f"# {key} unset (default)")
            else:
                lines.append(f"{key} = {_toml_value(value)}")
    if d["snapshots"]:
        lines.append("\n[snapshots]")
        for label, paths in d["snapshots"].items():
            lines.append(f"{label} = {_toml_value(paths)}")
    return "\n".join(lines) + "\n"


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)
