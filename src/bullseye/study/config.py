"""The study a ``bullseye run`` performs: presets, TOML files, validation, the config hash.

A study is a list of models (:mod:`bullseye.study.models`) simulated, sliced and
measured with one set of settings, and a list of comparisons between them. A
:class:`RunConfig` is frozen and fully resolved: every value the pipeline uses is
in it, so its hash names the run directory and the same command run again finds
its own work. The schema is documented in docs/config.md.

A TOML file may start from a preset (``preset = "quick"``) and override any key;
unknown keys, wrong types and impossible values raise a one-line
:class:`bullseye.BullseyeError` naming the key. The model keys of bullseye 0.3
(``omega_m_high``, ``[snapshots]``, ...) still work (:mod:`bullseye.study.legacy`).
"""

import dataclasses
import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .._errors import BullseyeError
from ..sim.config import SimulationConfig
from . import _schema, legacy
from .models import (
    SPACES,
    check_comparisons,
    check_slicing,
    derive_seed,
    paired,
    parse_comparisons,
    parse_models,
    validate_models,
)

AXES = ("x", "y", "z")

#: ``[statistics] pairs``: the model pairs of the paper's Tables 1 and 3. ``all``: the
#: paper's pairs, then every pair with a model the paper lacks; ``paper``: only the
#: paper's pairs among high, high_biased and low.
PAIRS = ("all", "paper")

#: Filling factors of the path-length curves (docs/science.md sec. 4: 0.01 to 0.5).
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
class SliceSettings:
    """Slice ensembles (table ``[slices]``; docs/science.md sec. 3).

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
        Use every ``path_stride``-th row and column for the paths (docs/science.md sec. 4).
    test_filling_factor : float
        Filling factor of the paper's Table 1 (0.1); must be one of ``filling_factors``.
    contour_filling_factor : float
        Filling factor of the contour maps and path examples (the paper's Figs. 3
        and 4 use 0.15).
    pairs : str
        The model pairs of the paper's Tables 1 and 3 (one of :data:`PAIRS`): ``"all"``,
        the paper's pairs then every pair with a model the paper lacks; ``"paper"``, only
        the paper's pairs among high, high_biased and low. Table 2 is per model either way.
    """

    filling_factors: tuple = DEFAULT_FILLING_FACTORS
    path_stride: int = 4
    test_filling_factor: float = 0.1
    contour_filling_factor: float = 0.15
    pairs: str = "all"


def _quick_simulation():
    # The seed of a settings table is unused: each model's runs get their own (seed_for).
    return SimulationConfig(n_side=128, box_size=170.667, a_start=0.05, steps=30)


@dataclass(frozen=True)
class RunConfig:
    """One fully resolved study.

    Attributes
    ----------
    name : str
        The preset it started from (informational; not part of the hash).
    realizations : int
        Independent boxes per simulated model that does not set its own.
    seed : int
        Base seed; each run's seed is derived from it (see :meth:`seed_for`).
    simulation : bullseye.sim.pm.SimulationConfig
        The particle-mesh settings of every simulated model (its ``seed`` unused).
    slices, statistics
        The sections above.
    models : tuple of bullseye.study.models.Model
        The models, in the order of the tables and figures.
    comparisons : tuple of bullseye.study.comparisons.Comparison
        Tests between the models' samples; empty means the paper's list.
    """

    name: str = "quick"
    realizations: int = 1
    seed: int = 0
    simulation: SimulationConfig = field(default_factory=_quick_simulation)
    slices: SliceSettings = field(default_factory=SliceSettings)
    statistics: StatisticsSettings = field(default_factory=StatisticsSettings)
    models: tuple = field(default_factory=legacy.paper_models)
    comparisons: tuple = ()

    def to_dict(self):
        """Plain nested dict of the config (lists for tuples), TOML/JSON friendly."""
        simulation = self.simulation.record()
        del simulation["seed"]
        d = {
            "name": self.name,
            "realizations": self.realizations,
            "seed": self.seed,
            "simulation": simulation,
            "slices": dataclasses.asdict(self.slices),
            "statistics": dataclasses.asdict(self.statistics),
            "models": [m.to_dict() for m in self.models],
            "comparisons": [
                {k: v for k, v in dataclasses.asdict(c).items() if k != "paired" and v is not None}
                for c in self.comparisons
            ],
        }
        return json.loads(json.dumps(d))

    def hash(self):
        """sha256 (hex) of everything that determines the results (not ``name``).

        The settings only a simulation uses are left out when no model is
        simulated, and a tabulated spectrum enters by its bytes. A study that
        bullseye 0.3 could express hashes as it did then
        (:func:`bullseye.study.legacy.old_hash_dict`).
        """
        d = legacy.old_hash_dict(self)
        if d is None:
            d = self.to_dict()
            del d["name"]
            if self.statistics.pairs == "all":
                del d["statistics"]["pairs"]  # added in 0.5: at its default, the hash of 0.4
            simulated = [m for m in self.models if m.source == "simulate"]
            if not simulated:
                del d["simulation"], d["seed"]
            if all(m.realizations is not None for m in simulated):
                del d["realizations"]
            files = sorted({m.spectrum_file for m in simulated if m.spectrum_file})
            if files:
                d["spectrum_files"] = {path: _schema.file_hash(path) for path in files}
        text = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def default_out_dir(self):
        """``bullseye-run-<first 12 hex digits of the hash>``."""
        return Path(f"bullseye-run-{self.hash()[:12]}")

    def model(self, name):
        """The model called ``name``."""
        for m in self.models:
            if m.name == name:
                return m
        raise KeyError(name)

    @property
    def model_names(self):
        """The models' names, in order."""
        return tuple(m.name for m in self.models)

    def seed_for(self, model, realization):
        """Deterministic seed of realization ``realization`` of a simulated model (a name).

        Derived from the base seed, the model's seed group and the realization
        index (:func:`bullseye.study.models.derive_seed`), so that models get
        distinct seeds by default and adding realizations keeps earlier ones.
        """
        return derive_seed(self.seed, self.model(model).group, realization)

    def realizations_of(self, model):
        """Boxes of a model (a name): its files, its own count, or the study's."""
        own = self.model(model).particles
        if own.snapshots:
            return len(own.snapshots)
        return own.realizations or self.realizations

    def slices_of(self, model):
        """The slice settings of a model (a name): its own ``slicing``, the study's for the rest."""
        own = self.model(model).slicing.to_dict()
        return dataclasses.replace(self.slices, **own) if own else self.slices

    @property
    def cell_size(self):
        """Slice mesh cell in Mpc/h (simulated runs)."""
        if self.slices.cell_size is not None:
            return self.slices.cell_size
        return self.simulation.box_size / self.simulation.n_side


# --- presets -----------------------------------------------------------------------

#: Named studies: the paper's three models (high, high_biased, low) at three sizes.
#: ``quick`` is the default of ``bullseye run``; its low model is flat (see below).
PRESETS = {
    "tiny": RunConfig(
        name="tiny",
        realizations=1,
        simulation=SimulationConfig(n_side=48, box_size=64.0, a_start=0.05, steps=8),
        slices=SliceSettings(stride=2),
        statistics=StatisticsSettings(path_stride=2),
    ),
    # quick's low model is flat (Omega_Lambda = 0.66), the background of the shipped
    # calibration, so that every model of the default run is estimated; the paper's low
    # model is open, and the paper omits Lambda as a small, linear effect on velocities
    # (its sec. 2.1; f differs by about 4%). ``paper`` keeps the paper's open model.
    "quick": RunConfig(name="quick", realizations=1, models=legacy.paper_models(flat_low=True)),
    "paper": RunConfig(
        name="paper",
        realizations=3,
        simulation=SimulationConfig(n_side=256, box_size=341.333, a_start=0.05, steps=30),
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
    "simulation": SimulationConfig,
    "slices": SliceSettings,
    "statistics": StatisticsSettings,
}
_LEGACY = {"simulation": legacy.SIMULATION_KEYS, "statistics": legacy.STATISTICS_KEYS}
_TOP_KEYS = ("preset", "realizations", "seed", "models", "comparisons", *_SECTIONS)
_TOP_KEYS += ("share_seeds", "snapshots")
_KINDS = {"int": int, "float": float, "bool": bool, "str": str}


def _section_keys(section):
    """Key -> kind of a settings table (the simulation's seed comes from the models)."""
    kinds = {}
    for f in dataclasses.fields(_SECTIONS[section]):
        if section == "simulation" and f.name == "seed":
            continue
        kind = _KINDS.get(getattr(f.type, "__name__", f.type))
        kinds[f.name] = kind
    if section == "slices":
        kinds.update(cell_size=float, spaces=(str,), axes=(str,))
    if section == "statistics":
        kinds.update(filling_factors=(float,))
    return kinds


def validate(config):
    """Check every value of ``config`` for possibility; return it unchanged.

    The simulation settings and each model's cosmology validate themselves when
    they are built (:class:`~bullseye.sim.pm.SimulationConfig`,
    :class:`~bullseye.sim.cosmology.Cosmology`); here are the limits of a study.
    Raises a one-line :class:`BullseyeError` naming the offending key.
    """
    s, sl, st = config.simulation, config.slices, config.statistics
    _schema.positive("realizations", config.realizations)
    _schema.positive("seed", config.seed, strict=False)
    validate_models(config.models)
    if s.n_side < 8:
        raise BullseyeError(f"simulation.n_side: must be at least 8, got {s.n_side}")
    if s.n_side > 2048:
        raise BullseyeError(f"simulation.n_side: at most 2048 on one machine, got {s.n_side}")
    _schema.positive("slices.stride", sl.stride)
    check_slicing("slices", sl.smoothing_fraction, sl.thickness)
    if sl.cell_size is not None:
        _schema.positive("slices.cell_size", sl.cell_size)
    _schema.check_choice("slices.spaces", sl.spaces, SPACES)
    _schema.check_choice("slices.axes", sl.axes, AXES)
    simulated = any(m.source == "simulate" for m in config.models)
    if simulated and sl.stride > s.n_side:
        raise BullseyeError(
            f"slices.stride: {sl.stride} exceeds simulation.n_side {s.n_side} (no slice left)"
        )
    for i, phi in enumerate(st.filling_factors):
        if not 0 < phi < 1:
            raise BullseyeError(f"statistics.filling_factors[{i}]: must lie in (0, 1), got {phi}")
    if list(st.filling_factors) != sorted(set(st.filling_factors)):
        raise BullseyeError("statistics.filling_factors: must be increasing without repeats")
    _schema.positive("statistics.path_stride", st.path_stride)
    if not any(abs(phi - st.test_filling_factor) < 1e-12 for phi in st.filling_factors):
        raise BullseyeError(
            f"statistics.test_filling_factor: {st.test_filling_factor} is not one of "
            "statistics.filling_factors"
        )
    _schema.check_choice("statistics.pairs", [st.pairs], PAIRS)
    if not 0 < st.contour_filling_factor < 1:
        raise BullseyeError(
            f"statistics.contour_filling_factor: must lie in (0, 1), got "
            f"{st.contour_filling_factor}"
        )
    check_comparisons(config.comparisons, config.models, sl.spaces, st.filling_factors)
    return config


def _read_section(section, table, base):
    """One settings table over the base's: (new settings, 0.3 model keys it set)."""
    if not isinstance(table, dict):
        raise BullseyeError(f"{section}: expected a table [{section}]")
    kinds, old_kinds = _section_keys(section), _LEGACY.get(section, {})
    values, old = {}, {}
    for key, value in table.items():
        if key in old_kinds:
            old[key] = _schema.coerce(f"{section}.{key}", value, legacy.KINDS[key])
        elif key in kinds:
            values[key] = _schema.coerce(f"{section}.{key}", value, kinds[key])
        else:
            known = ", ".join([*kinds, *old_kinds])
            raise BullseyeError(f"{section}.{key}: unknown key (known: {known})")
    try:
        return dataclasses.replace(getattr(base, section), **values), old
    except BullseyeError as exc:  # SimulationConfig validates itself
        raise _schema.rename_error(section, exc, kinds) from None


def _repaired(comparisons, models):
    """The comparisons with ``paired`` derived again from (new) models."""
    by_name = {m.name: m for m in models}
    return tuple(
        dataclasses.replace(c, paired=paired(by_name[c.model_a], by_name[c.model_b]))
        if c.model_a in by_name and c.model_b in by_name
        else c
        for c in comparisons
    )


def from_dict(data, base=None, base_dir="."):
    """Build a validated :class:`RunConfig` from a nested dict (a parsed TOML file).

    Parameters
    ----------
    data : dict
        Keys as in docs/config.md. ``preset`` picks the starting point.
    base : RunConfig or None
        Starting point when ``data`` names no preset (default: ``quick``).
    base_dir : path
        Directory that relative snapshot patterns and spectrum files are taken from.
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
    changes, old = {}, {}
    for section in _SECTIONS:
        if section in data:
            changes[section], found = _read_section(section, data[section], base)
            old.update(found)
    for key in ("realizations", "seed"):
        if key in data:
            changes[key] = _schema.coerce(key, data[key], int)
    if "share_seeds" in data:
        old["share_seeds"] = _schema.coerce("share_seeds", data["share_seeds"], bool)
    if "snapshots" in data:
        old["snapshots"] = legacy.read_snapshots_table("snapshots", data["snapshots"], base_dir)
    if "models" in data:
        if old:
            raise BullseyeError(
                f"models: cannot be mixed with the old model keys ({', '.join(old)}); "
                "write those as [[models]]"
            )
        changes["models"] = parse_models(data["models"], base_dir)
    elif old:
        changes["models"] = legacy.translate(base.models, old)
    models = changes.get("models", base.models)
    if "comparisons" in data:
        phi = changes.get("statistics", base.statistics).test_filling_factor
        changes["comparisons"] = parse_comparisons(data["comparisons"], models, phi)
    elif "models" in changes:
        changes["comparisons"] = _repaired(base.comparisons, models)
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

    ``snapshots`` is a list of ``LABEL=PATTERN`` strings (``--snapshots``): the
    models become those files (and ``high_biased`` by tagging a ``high`` label).
    """
    changes = {}
    if realizations is not None:
        changes["realizations"] = _schema.coerce("realizations", realizations, int)
    if snapshots:
        table = {}
        for item in snapshots:
            label, sep, pattern = item.partition("=")
            if not sep or not label or not pattern:
                raise BullseyeError(f"--snapshots: expected LABEL=PATTERN, got {item!r}")
            table.setdefault(label, []).append(pattern)
        files = legacy.read_snapshots_table("--snapshots", table, base_dir)
        models = legacy.snapshot_models(files, *legacy.tag_keys(config.models))
        changes["models"] = models
        changes["comparisons"] = _repaired(config.comparisons, models)
    return validate(dataclasses.replace(config, **changes))


def to_toml(config):
    """The resolved config as TOML text (what the run directory's config.toml holds).

    The models are written as ``[[models]]`` whatever form the study was given in;
    the text loads back to the same config, with the same hash.
    """
    d = config.to_dict()
    lines = [f"# bullseye run config (resolved); hash {config.hash()}", f'preset = "{d["name"]}"']
    for key in ("realizations", "seed"):
        lines.append(f"{key} = {_toml_value(d[key])}")
    for section in _SECTIONS:
        lines.append(f"\n[{section}]")
        for key, value in d[section].items():
            if value is None:
                lines.append(f"# {key} unset (default)")
            else:
                lines.append(f"{key} = {_toml_value(value)}")
    for array in ("models", "comparisons"):
        for entry in d[array]:
            lines.append(f"\n[[{array}]]")
            lines.extend(f"{key} = {_toml_value(value)}" for key, value in entry.items())
    return "\n".join(lines) + "\n"


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return repr(value)
