"""The calibration grid and the held-out boxes of the estimator, as studies.

A calibration config (``bullseye/data/calibration.toml``, docs/estimate.md) is a study
config (docs/config.md) without ``[[models]]`` plus two tables:

``[grid]``
    ``omega_m`` and ``sigma8`` (of the mass, at a = 1): the nodes, every pair simulated;
    ``background``: ``"flat"`` (Omega_Lambda = 1 - Omega_m, the default) or ``"open"``;
    ``nu``: the Lagrangian-bias thresholds every node is tagged at (sigma of the linear
    density), ``kernel`` the tagging kernel; ``realizations`` per node; ``seed_group``,
    shared by all nodes (common random numbers).
``[anchor]`` (optional)
    ``omega_m``, ``sigma8``: one node of the grid; ``realizations`` boxes there, each from
    its own seed of ``seed_group`` (not the grid's): the independent boxes that fix the
    absolute level of the common-random-number means (see
    :class:`~bullseye.inference.posterior.CalibratedModel`). The grid's nodes share one
    set of seeds, so their means are off by that set's fluctuation, the same at every node;
    leave-one-out cannot see it, and it biases every estimate alike.
``[[anchor_sets]]`` (optional, any number)
    Independent boxes off the grid, each table written like ``[held_out]`` (``omega_m``,
    ``sigma8``, ``nu``, ``realizations``, ``seed_group``, each node its own group): a
    held-out set once it has been estimated, retired into the calibration. Each set is a
    study of its own, run in ``<run dir>/anchor_sets/<seed_group>``; its tagged subsets
    join the anchor's levels, so the grid's common-seed offset is measured at several
    nodes (:class:`~bullseye.inference.posterior.AnchoredEmulator`). Their seed groups
    must differ from the grid's, the anchor's, the held-out set's and each other's.
``[held_out]``
    ``omega_m``, ``sigma8``: off-grid nodes; ``b``: the biases each box is tagged at (the
    nu giving that b = sigma8(tagged) / sigma8(all) in that box); ``realizations`` per
    node; ``seed_group``, which must differ from the grid's, so that no held-out box
    shares a seed with a calibration box (each held-out node draws from its own group,
    ``<seed_group>_<node>``, so that the held-out boxes are independent of each other).

:func:`calibration_config` and :func:`held_out_config` expand them into ordinary
:class:`~bullseye.study.config.RunConfig` studies, run by the usual resumable pipeline.
"""

import dataclasses
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .._errors import BullseyeError
from ..study import _schema
from ..study import config as config_module

BACKGROUNDS = ("flat", "open")

_GRID_KEYS = ("omega_m", "sigma8", "background", "nu", "kernel", "realizations", "seed_group")
_HELD_OUT_KEYS = ("omega_m", "sigma8", "b", "nu", "realizations", "seed_group")
_ANCHOR_KEYS = ("omega_m", "sigma8", "realizations", "seed_group")


def _tag(value):
    """A number in a model name: 0.93 -> 0p93."""
    return f"{value:.2f}".replace(".", "p").replace("-", "m")


def node_name(omega_m, sigma8, prefix="om"):
    """The model name of a node, e.g. ``om0p30_s0p93``."""
    return f"{prefix}{_tag(omega_m)}_s{_tag(sigma8)}"


@dataclass(frozen=True)
class Grid:
    """The ``[grid]`` table: the calibration nodes (see the module docstring).

    Attributes
    ----------
    omega_m, sigma8 : tuple of float
        Matter density today and the mass's sigma8 at a = 1 of the nodes.
    background : str
        ``flat`` or ``open``.
    nu : tuple of float
        Tagging thresholds (standard deviations of the linear density).
    kernel : str
        Tagging kernel (:data:`bullseye.fields.bias.TAGGING_KERNELS`).
    realizations : int
        Boxes per node.
    seed_group : str
    """

    omega_m: tuple = (0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
    sigma8: tuple = (0.75, 0.93, 1.1)
    background: str = "flat"
    nu: tuple = (0.5, 1.0, 1.5)
    kernel: str = "cic"
    realizations: int = 10
    seed_group: str = "calibration"


@dataclass(frozen=True)
class HeldOut:
    """The ``[held_out]`` table: the validation boxes (see the module docstring).

    Attributes
    ----------
    omega_m, sigma8 : tuple of float
    b : tuple of float
        Target biases of the tagged subsets of every box (each box searched for the nu
        giving it), used when ``nu`` is empty.
    nu : tuple of float
        Tagging thresholds of the subsets instead (each box's measured b is its truth):
        a search per box costs about ten taggings.
    realizations : int
        Boxes per node.
    seed_group : str
    """

    omega_m: tuple = (0.35, 0.45, 0.7)
    sigma8: tuple = (0.85, 1.0)
    b: tuple = (1.3, 2.0)
    nu: tuple = ()
    realizations: int = 17
    seed_group: str = "held_out"


@dataclass(frozen=True)
class Anchor:
    """The ``[anchor]`` table: independent boxes at one grid node (module docstring).

    Attributes
    ----------
    omega_m, sigma8 : float
        The node (one of the grid's).
    realizations : int
        Boxes, each from its own seed.
    seed_group : str
    """

    omega_m: float
    sigma8: float
    realizations: int = 40
    seed_group: str = "anchor"


@dataclass(frozen=True)
class CalibrationSpec:
    """A parsed calibration config.

    Attributes
    ----------
    base : dict
        The study part of the file (everything but ``[grid]``, ``[anchor]``,
        ``[[anchor_sets]]`` and ``[held_out]``).
    grid : Grid
    held_out : HeldOut
    source : str
    source : str
        Where it came from (a path, or ``bullseye/data/calibration.toml``).
    anchor : Anchor or None
    anchor_sets : tuple of HeldOut
        The ``[[anchor_sets]]``, in the file's order.
    """

    base: dict
    grid: Grid
    held_out: HeldOut
    source: str
    anchor: Anchor | None = None
    anchor_sets: tuple = ()


def _floats(key, values, low, high):
    out = _schema.coerce(key, values, (float,))
    for v in out:
        if not low < v <= high:
            raise BullseyeError(f"{key}: {v} is outside ({low}, {high}]")
    if len(set(out)) != len(out):
        raise BullseyeError(f"{key}: a value is repeated")
    return tuple(sorted(out))


def _read_grid(table):
    _schema.check_table("grid", table, _GRID_KEYS)
    changes = {}
    if "omega_m" in table:
        changes["omega_m"] = _floats("grid.omega_m", table["omega_m"], 0.0, 1.0)
    if "sigma8" in table:
        changes["sigma8"] = _floats("grid.sigma8", table["sigma8"], 0.0, 3.0)
    if "nu" in table:
        changes["nu"] = _floats("grid.nu", table["nu"], -3.0, 4.0)
    if "background" in table:
        background = _schema.check_type("grid.background", table["background"], str)
        if background not in BACKGROUNDS:
            raise BullseyeError(f"grid.background: expected flat or open, got {background!r}")
        changes["background"] = background
    if "kernel" in table:
        changes["kernel"] = _schema.check_type("grid.kernel", table["kernel"], str)
    if "realizations" in table:
        changes["realizations"] = _schema.coerce("grid.realizations", table["realizations"], int)
        if changes["realizations"] < 2:
            raise BullseyeError("grid.realizations: at least 2 per node (the covariance)")
    if "seed_group" in table:
        changes["seed_group"] = _schema.check_label("grid.seed_group", table["seed_group"])
    return dataclasses.replace(Grid(), **changes)


def _read_held_out(table, where="held_out"):
    _schema.check_table(where, table, _HELD_OUT_KEYS)
    changes = {}
    if "omega_m" in table:
        changes["omega_m"] = _floats(f"{where}.omega_m", table["omega_m"], 0.0, 1.0)
    if "sigma8" in table:
        changes["sigma8"] = _floats(f"{where}.sigma8", table["sigma8"], 0.0, 3.0)
    if "b" in table:
        changes["b"] = _floats(f"{where}.b", table["b"], 0.0, 10.0)
    if "nu" in table:
        changes["nu"] = _floats(f"{where}.nu", table["nu"], -3.0, 4.0)
    if "realizations" in table:
        n = _schema.coerce(f"{where}.realizations", table["realizations"], int)
        if n < 1:
            raise BullseyeError(f"{where}.realizations: at least 1 per node")
        changes["realizations"] = n
    if "seed_group" in table:
        changes["seed_group"] = _schema.check_label(f"{where}.seed_group", table["seed_group"])
    return dataclasses.replace(HeldOut(), **changes)


def _read_anchor_sets(tables):
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise BullseyeError("anchor_sets: expected [[anchor_sets]] tables")
    sets = []
    for i, table in enumerate(tables):
        where = f"anchor_sets[{i}]"
        if "seed_group" not in table:
            raise BullseyeError(f"{where}.seed_group: missing (each set names its own)")
        sets.append(_read_held_out(table, where))
    return tuple(sets)


def _read_anchor(table, grid):
    _schema.check_table("anchor", table, _ANCHOR_KEYS)
    for key in ("omega_m", "sigma8"):
        if key not in table:
            raise BullseyeError(f"anchor.{key}: missing (the anchor is one node of the grid)")
    omega_m = _schema.coerce("anchor.omega_m", table["omega_m"], float)
    sigma8 = _schema.coerce("anchor.sigma8", table["sigma8"], float)
    if omega_m not in grid.omega_m or sigma8 not in grid.sigma8:
        raise BullseyeError(
            f"anchor: Omega_m {omega_m:g}, sigma8 {sigma8:g} is not a node of the grid"
        )
    changes = {}
    if "realizations" in table:
        changes["realizations"] = _schema.coerce("anchor.realizations", table["realizations"], int)
        if changes["realizations"] < 2:
            raise BullseyeError("anchor.realizations: at least 2 (the level's error)")
    if "seed_group" in table:
        changes["seed_group"] = _schema.check_label("anchor.seed_group", table["seed_group"])
    return dataclasses.replace(Anchor(omega_m, sigma8), **changes)


DEFAULT_CONFIG = "calibration.toml"


def load_spec(path=None):
    """Read a calibration config (default: the package's ``data/calibration.toml``)."""
    if path is None:
        text = resources.files("bullseye").joinpath("data", DEFAULT_CONFIG).read_text()
        source, base_dir = f"bullseye/data/{DEFAULT_CONFIG}", "."
    else:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise BullseyeError(
                f"{path}: cannot read the calibration config ({exc.strerror})"
            ) from None
        source, base_dir = str(path), str(Path(path).parent)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BullseyeError(f"{source}: not valid TOML ({exc})") from None
    if "models" in data:
        raise BullseyeError(f"{source}: models: a calibration config sets [grid], not [[models]]")
    grid = _read_grid(data.pop("grid", {}))
    held_out = _read_held_out(data.pop("held_out", {}))
    anchor = _read_anchor(data.pop("anchor"), grid) if "anchor" in data else None
    anchor_sets = _read_anchor_sets(data.pop("anchor_sets", []))
    if held_out.seed_group == grid.seed_group:
        raise BullseyeError(
            "held_out.seed_group: must differ from grid.seed_group (held-out seeds are never "
            "calibration seeds)"
        )
    if anchor is not None and anchor.seed_group in (grid.seed_group, held_out.seed_group):
        raise BullseyeError(
            "anchor.seed_group: must differ from grid.seed_group and held_out.seed_group "
            "(its boxes are independent of both)"
        )
    taken = {grid.seed_group, held_out.seed_group} | ({anchor.seed_group} if anchor else set())
    for i, s in enumerate(anchor_sets):
        if s.seed_group in taken:
            raise BullseyeError(
                f"anchor_sets[{i}].seed_group: {s.seed_group!r} is taken (by the grid, the "
                "anchor, the held-out set or another anchor set): each set's boxes are "
                "independent of all the others"
            )
        taken.add(s.seed_group)
    data["_base_dir"] = base_dir
    return CalibrationSpec(
        base=data,
        grid=grid,
        held_out=held_out,
        source=source,
        anchor=anchor,
        anchor_sets=anchor_sets,
    )


def _omega_lambda(omega_m, background):
    return round(1.0 - omega_m, 12) if background == "flat" else 0.0


def _study(spec, models):
    data = {k: v for k, v in spec.base.items() if k != "_base_dir"}
    data["models"] = models
    return config_module.from_dict(data, base_dir=spec.base.get("_base_dir", "."))


def _node_models(name, omega_m, sigma8, realizations, seed_group, background, nu, kernel):
    """A node's simulated model and its tagged subsets at each ``nu``."""
    models = [
        {
            "name": name,
            "omega_m": omega_m,
            "omega_lambda": _omega_lambda(omega_m, background),
            "sigma8": sigma8,
            "realizations": realizations,
            "seed_group": seed_group,
        }
    ]
    for level in nu:
        models.append(
            {"name": f"{name}_nu{_tag(level)}", "tag": {"of": name, "nu": level, "kernel": kernel}}
        )
    return models


def grid_node_models(grid, name, omega_m, sigma8, realizations, seed_group):
    """:func:`_node_models` with the grid's background, nu and kernel."""
    return _node_models(
        name, omega_m, sigma8, realizations, seed_group, grid.background, grid.nu, grid.kernel
    )


#: Prefix of the anchor's model names (``an0p40_s0p93``, ``an0p40_s0p93_nu0p50``, ...).
ANCHOR_PREFIX = "an"


def calibration_models(grid, anchor=None):
    """The ``[[models]]`` tables of the grid: each node, then its tagged subsets; then the
    anchor's (:class:`Anchor`), when there is one."""
    models = []
    for om in grid.omega_m:
        for s8 in grid.sigma8:
            name = node_name(om, s8)
            models += grid_node_models(grid, name, om, s8, grid.realizations, grid.seed_group)
    if anchor is not None:
        name = node_name(anchor.omega_m, anchor.sigma8, prefix=ANCHOR_PREFIX)
        models += grid_node_models(
            grid, name, anchor.omega_m, anchor.sigma8, anchor.realizations, anchor.seed_group
        )
    return models


def held_out_models(held_out, background, kernel):
    """The ``[[models]]`` tables of the held-out boxes: each node, then its b subsets."""
    models = []
    for om in held_out.omega_m:
        for s8 in held_out.sigma8:
            name = node_name(om, s8, prefix="ho")
            # A group per node: held-out boxes are independent of each other too.
            group = f"{held_out.seed_group}_{name}"
            models += _node_models(
                name, om, s8, held_out.realizations, group, background, held_out.nu, kernel
            )
            for b in () if held_out.nu else held_out.b:
                models.append(
                    {
                        "name": f"{name}_b{_tag(b)}",
                        "tag": {"of": name, "target_bias": b, "kernel": kernel},
                    }
                )
    return models


def anchor_set_config(spec, anchor_set):
    """One ``[[anchor_sets]]`` table as a study: the held-out study it was (its own
    models, names and seeds), so that a retired held-out run directory is its run."""
    return _study(spec, held_out_models(anchor_set, spec.grid.background, spec.grid.kernel))


def anchor_set_dir(out_dir, anchor_set):
    """Run directory of an anchor set inside the calibration's: ``anchor_sets/<group>``."""
    return Path(out_dir) / "anchor_sets" / anchor_set.seed_group


def calibration_config(spec):
    """The calibration grid as a study (:class:`~bullseye.study.config.RunConfig`)."""
    return _study(spec, calibration_models(spec.grid, spec.anchor))


def held_out_config(spec):
    """The held-out validation boxes as a study."""
    return _study(spec, held_out_models(spec.held_out, spec.grid.background, spec.grid.kernel))
