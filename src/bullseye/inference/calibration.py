"""The calibration file: the grid's per-realization summaries with their provenance.

One HDF5 file (docs/estimate.md), written atomically:

- root attributes: ``format`` (:data:`FORMAT`), ``format_version``, ``bullseye_version``,
  ``config_hash`` (sha256 of the calibration study, :meth:`RunConfig.hash`),
  ``created_utc``;
- ``provenance/``: attributes ``config_toml`` (the calibration config's text),
  ``held_out`` (JSON: the ``[held_out]`` table, its seed group and the grid's, declared
  before the calibration was frozen) and any further provenance (JSON values);
- ``setup/``: the :class:`~.setup.Setup`, one attribute per quantity with its unit, and
  ``json``, the whole of it (what is read back);
- ``summaries/``: attributes ``names`` and ``units`` of the vector's components;
- ``nodes/<model>/``: one group per node (order: ``nodes`` attribute ``order``) with
  attributes ``omega_m``, ``omega_lambda``, ``sigma8`` (of the mass at a = 1), ``nu``
  (NaN when untagged), ``background``, and datasets ``values`` (m, d), ``b`` (m,),
  ``realization`` (m,), ``seed`` (m,), ``tracer_density`` (m,), each with ``units``;
- ``emulator/`` (optional): a dict of arrays and strings (nested dicts as groups).

Values read back bit for bit (floats are stored as float64). What a calibration gives
the estimator is here too: its fitted model (:func:`model_of`), its nodes' arrays
(:func:`node_arrays`) and the study settings data must be measured with
(:func:`study_data`); the shipped file is :func:`default_calibration_path`.
"""

import dataclasses
import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path

import h5py
import numpy as np

from .._errors import BullseyeError
from .._io import HDF5_WRITE, atomic_path, attribute_value, create_checked, read_dataset
from .._version import __version__
from ..stats.emulator import Emulator
from .grid import DEFAULT_CONFIG
from .posterior import CalibratedModel, node_means
from .setup import Setup

#: The calibration shipped with the package (made by ``bullseye calibrate``).
DEFAULT_CALIBRATION = "calibration_default.h5"

#: The root ``format`` attribute of a calibration file, and its version.
FORMAT = "bullseye-calibration"
FORMAT_VERSION = 1

#: Units of the setup's attributes.
SETUP_UNITS = {
    "cell_size": "Mpc/h",
    "box_size": "Mpc/h",
    "slice_side": "Mpc/h",
    "thickness": "cells",
    "stride": "planes",
    "path_stride": "cells",
    "gamma": "h/Mpc",
    "tracer_density": "tracers per (Mpc/h)^3: lowest, highest",
    "tracer_kind": "a kind of bullseye.tracers.registry (none recorded: lagrangian)",
}
#: Units of each node's datasets.
NODE_UNITS = {
    "values": "dimensionless summary components (summaries/names)",
    "b": "dimensionless: sigma8(tracers) / sigma8(all particles), measured",
    "realization": "realization index",
    "seed": "seed of the realization's simulation (-1: snapshot files)",
    "tracer_density": "tracers per (Mpc/h)^3",
}


@dataclass(frozen=True, eq=False)
class Node:
    """One calibration node: a model of the grid and its per-realization summaries.

    Attributes
    ----------
    model : str
    omega_m, omega_lambda, sigma8 : float
        Of the node's simulations (sigma8 of the mass at a = 1).
    nu : float or None
        Tagging threshold (sigma of the linear density); None for all particles.
    background : str
        ``flat`` or ``open``.
    values : (m, d) float
        Summary vectors (NaN where missing).
    b : (m,) float
        Measured bias per realization.
    realizations, seeds : (m,) int
        Realization index and the seed of its simulation.
    tracer_density : (m,) float
        Tracers per (Mpc/h)^3.
    role : str
        ``grid`` (a node of the common-random-number grid) or ``anchor`` (independent
        boxes at one grid node: :class:`~bullseye.inference.posterior.AnchoredEmulator`).
    """

    model: str
    omega_m: float
    omega_lambda: float
    sigma8: float
    nu: float | None
    background: str
    values: np.ndarray
    b: np.ndarray
    realizations: np.ndarray
    seeds: np.ndarray
    tracer_density: np.ndarray
    role: str = "grid"


@dataclass(frozen=True, eq=False)
class Calibration:
    """A calibration (module docstring).

    Attributes
    ----------
    provenance : dict
        ``bullseye_version``, ``config_hash``, ``config_toml``, ``created_utc``,
        ``held_out`` (dict) and any further JSON-able entries.
    setup : Setup
    names, units : tuple of str
        The summary components and their units.
    nodes : tuple of Node
    emulator : dict or None
        Arrays and strings (nested dicts allowed), e.g. ``Emulator.to_arrays()``.
    precision : dict or None
        What the calibration can deliver: ``rows`` of
        :data:`bullseye.inference.robustness.PRECISION_COLUMNS` and the ``answer`` lines
        (:func:`bullseye.inference.robustness.precision_table`), made by ``bullseye
        calibrate`` and shown in every estimate's report section.
    """

    provenance: dict
    setup: Setup
    names: tuple
    units: tuple
    nodes: tuple
    emulator: dict | None = field(default=None)
    precision: dict | None = field(default=None)

    def node(self, model):
        """The node of ``model``."""
        for n in self.nodes:
            if n.model == model:
                return n
        raise KeyError(model)


def file_hash(path):
    """sha256 (hex) of a file's bytes (a calibration's identity in validation outputs)."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                digest.update(chunk)
    except FileNotFoundError:
        raise BullseyeError(f"{path}: no such file") from None
    return digest.hexdigest()


def provenance_of(spec, config, created=None, **extra):
    """The provenance of a calibration made from a calibration config.

    Parameters
    ----------
    spec : bullseye.inference.grid.CalibrationSpec
        The parsed config (its text is read again from ``spec.source``).
    config : RunConfig
        The grid study (:func:`bullseye.inference.grid.calibration_config`).
    created : datetime, optional
        Default now (UTC).
    **extra
        Further JSON-able entries.
    """
    if spec.source == f"bullseye/data/{DEFAULT_CONFIG}":
        text = resources.files("bullseye").joinpath("data", DEFAULT_CONFIG).read_text()
    else:
        text = Path(spec.source).read_text()
    held_out = {
        **dataclasses.asdict(spec.held_out),
        "grid_seed_group": spec.grid.seed_group,
    }
    created = created or datetime.now(UTC)
    return {
        "bullseye_version": __version__,
        "config_hash": config.hash(),
        "config_toml": text,
        "config_source": spec.source,
        "created_utc": created.isoformat(timespec="seconds"),
        "held_out": json.loads(json.dumps(held_out)),
        **extra,
    }


def nodes_from_summaries(config, summaries, background, anchor_group=None):
    """:class:`Node` of every simulated or tagged model of ``summaries`` (model ->
    :class:`~.summaries.ModelSummaries`), in their order; those whose particles come from
    seed group ``anchor_group`` are the anchor's (role ``anchor``)."""
    nodes = []
    for name, s in summaries.items():
        if s.parameters is None:
            raise BullseyeError(f"model {name}: a calibration node needs simulated particles")
        root = config.model(name).root
        nu = root.tag.nu if root.source == "tag" and not root.tag.target_bias else None
        nodes.append(
            Node(
                model=name,
                omega_m=float(s.parameters["omega_m"]),
                omega_lambda=float(s.parameters["omega_lambda"]),
                sigma8=float(s.parameters["sigma8"]),
                nu=nu,
                background=background,
                values=np.asarray(s.values, dtype=np.float64),
                b=np.asarray(s.b, dtype=np.float64),
                realizations=np.asarray(s.realizations, dtype=np.int64),
                seeds=np.asarray(s.seeds, dtype=np.int64),
                tracer_density=np.asarray(s.tracer_density, dtype=np.float64),
                role="anchor" if config.model(name).group == anchor_group else "grid",
            )
        )
    return tuple(nodes)


# --- writing -----------------------------------------------------------------------


def _write_dict(group, data):
    """Arrays as datasets, strings and numbers as attributes, dicts as subgroups."""
    for key, value in data.items():
        if isinstance(value, dict):
            _write_dict(group.create_group(key), value)
        elif isinstance(value, str | bytes | int | float | bool | np.generic):
            group.attrs[key] = value
        else:
            array = np.asarray(value)
            if array.dtype.kind in "US":
                group.attrs[key] = array.astype(str).tolist() if array.ndim else str(array)
            else:
                create_checked(group, key, array)  # fletcher32, checked on read


def _write_setup(group, setup):
    group.attrs["json"] = json.dumps(setup.to_dict(), sort_keys=True)
    for key, value in setup.to_dict().items():
        if value is None:
            continue
        group.attrs[key] = value
        if key in SETUP_UNITS:
            group.attrs[f"{key}_units"] = SETUP_UNITS[key]


def _write_node(group, node, n_names):
    if node.values.ndim != 2 or node.values.shape[1] != n_names:
        raise BullseyeError(
            f"node {node.model}: values must be (m, {n_names}), got {node.values.shape}"
        )
    m = node.values.shape[0]
    for key in ("b", "realizations", "seeds", "tracer_density"):
        if np.shape(getattr(node, key)) != (m,):
            raise BullseyeError(f"node {node.model}: {key} must have {m} entries")
    group.attrs["omega_m"] = float(node.omega_m)
    group.attrs["omega_lambda"] = float(node.omega_lambda)
    group.attrs["sigma8"] = float(node.sigma8)
    group.attrs["sigma8_units"] = "linear rms of the mass in 8 Mpc/h top-hat spheres, a = 1"
    group.attrs["nu"] = float("nan") if node.nu is None else float(node.nu)
    group.attrs["nu_units"] = "sigma of the linear density (NaN: all particles)"
    group.attrs["background"] = node.background
    group.attrs["role"] = node.role
    datasets = {
        "values": np.asarray(node.values, dtype=np.float64),
        "b": np.asarray(node.b, dtype=np.float64),
        "realization": np.asarray(node.realizations, dtype=np.int64),
        "seed": np.asarray(node.seeds, dtype=np.int64),
        "tracer_density": np.asarray(node.tracer_density, dtype=np.float64),
    }
    for key, data in datasets.items():
        create_checked(group, key, data).attrs["units"] = NODE_UNITS[key]


def write_calibration(path, calibration):
    """Write a :class:`Calibration` to ``path`` (HDF5, atomically)."""
    c = calibration
    if len(c.names) != len(c.units):
        raise BullseyeError(f"{len(c.names)} summary names but {len(c.units)} units")
    names = [n.model for n in c.nodes]
    if len(set(names)) != len(names):
        raise BullseyeError("two calibration nodes have the same model name")
    provenance = dict(c.provenance)
    # HDF5 1.10's file format: a chunked (checksummed) dataset's index is a few bytes, not
    # the 1.8 format's B-tree of ~2 KB, which for hundreds of small arrays tripled the file.
    with atomic_path(path) as tmp, h5py.File(tmp, "w", libver="v110", **HDF5_WRITE) as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        for key in ("bullseye_version", "config_hash", "created_utc"):
            f.attrs[key] = str(provenance.get(key, ""))
        g = f.create_group("provenance")
        for key, value in provenance.items():
            g.attrs[key] = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
        g.attrs["json_keys"] = json.dumps(
            sorted(k for k, v in provenance.items() if not isinstance(v, str))
        )
        _write_setup(f.create_group("setup"), c.setup)
        s = f.create_group("summaries")
        s.attrs["names"] = list(c.names)
        s.attrs["units"] = list(c.units)
        nodes = f.create_group("nodes")
        nodes.attrs["order"] = names
        for node in c.nodes:
            _write_node(nodes.create_group(node.model), node, len(c.names))
        if c.emulator is not None:
            _write_dict(f.create_group("emulator"), c.emulator)
        if c.precision is not None:
            p = f.create_group("precision")
            p.attrs["json"] = json.dumps(c.precision, sort_keys=True)
            p.attrs["units"] = "sigma_*: half widths of 68% intervals, dimensionless"


# --- reading -----------------------------------------------------------------------


def _read_dict(group, path):
    out = {k: attribute_value(v) for k, v in group.attrs.items()}
    for key, value in out.items():
        if isinstance(value, np.ndarray) and value.dtype.kind in "OSU":
            out[key] = [attribute_value(v) for v in value.tolist()]
    for key, item in group.items():
        is_group = hasattr(item, "keys")
        out[key] = _read_dict(item, path) if is_group else read_dataset(group, key, path)
    return out


def _strings(values):
    return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in values)


def _read_node(name, g, path):
    nu = float(g.attrs["nu"])
    return Node(
        model=name,
        omega_m=float(g.attrs["omega_m"]),
        omega_lambda=float(g.attrs["omega_lambda"]),
        sigma8=float(g.attrs["sigma8"]),
        nu=None if np.isnan(nu) else nu,
        background=str(attribute_value(g.attrs["background"])),
        values=read_dataset(g, "values", path),
        b=read_dataset(g, "b", path),
        realizations=read_dataset(g, "realization", path),
        seeds=read_dataset(g, "seed", path),
        tracer_density=read_dataset(g, "tracer_density", path),
        role=str(attribute_value(g.attrs.get("role", "grid"))),
    )


def read_calibration(path):
    """Read a calibration file; one-line :class:`BullseyeError` naming the file otherwise.

    Returns
    -------
    Calibration
    """
    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise BullseyeError(f"{path}: no such file") from None
    except OSError:
        raise BullseyeError(f"{path}: not a calibration file (not HDF5)") from None
    with f:
        found = attribute_value(f.attrs.get("format", ""))
        if found != FORMAT:
            raise BullseyeError(f"{path}: not a calibration file (no format = {FORMAT!r})")
        version = int(f.attrs.get("format_version", -1))
        if version != FORMAT_VERSION:
            raise BullseyeError(
                f"{path}: calibration format version {version}; this bullseye reads "
                f"{FORMAT_VERSION}"
            )
        try:
            return _read(f, path)
        except (KeyError, ValueError, TypeError) as exc:
            raise BullseyeError(f"{path}: damaged calibration file ({exc})") from None


def _read(f, path):
    g = f["provenance"]
    json_keys = set(json.loads(attribute_value(g.attrs["json_keys"])))
    provenance = {}
    for key, value in g.attrs.items():
        if key == "json_keys":
            continue
        value = attribute_value(value)
        provenance[key] = json.loads(value) if key in json_keys else value
    setup = Setup.from_dict(json.loads(attribute_value(f["setup"].attrs["json"])))
    names = _strings(f["summaries"].attrs["names"])
    units = _strings(f["summaries"].attrs["units"])
    order = _strings(f["nodes"].attrs["order"])
    nodes = tuple(_read_node(name, f["nodes"][name], path) for name in order)
    emulator = _read_dict(f["emulator"], path) if "emulator" in f else None
    precision = None
    if "precision" in f:
        precision = json.loads(attribute_value(f["precision"].attrs["json"]))
    return Calibration(provenance, setup, names, units, nodes, emulator, precision)


def as_calibration(calibration):
    """``calibration`` itself, or the :class:`Calibration` read from that path."""
    return calibration if isinstance(calibration, Calibration) else read_calibration(calibration)


def default_calibration_path():
    """Path of the shipped calibration file (``bullseye/data/calibration_default.h5``)."""
    return Path(str(resources.files("bullseye").joinpath("data", DEFAULT_CALIBRATION)))


# --- the calibration's model and data ------------------------------------------------------


def grid_and_anchor(nodes):
    """The grid's nodes and the anchor's (role ``anchor``), each in their order."""
    return (
        [n for n in nodes if n.role != "anchor"],
        [n for n in nodes if n.role == "anchor"],
    )


def node_parameters(nodes):
    """(n, 3): Omega_m, sigma8 of the mass and mean measured b of each node."""
    return np.array([[n.omega_m, n.sigma8, float(np.nanmean(n.b))] for n in nodes])


def node_arrays(nodes):
    """Node parameters (n, 3), mean summaries (n, d) and their standard errors (n, d)."""
    means, errors, _ = node_means([n.values for n in nodes])
    return node_parameters(nodes), means, errors


def fit_model(names, nodes, background, emulator=None):
    """The :class:`~bullseye.inference.posterior.CalibratedModel` of calibration nodes
    (the grid's; anchored to the anchor's when there are any)."""
    grid, anchor = grid_and_anchor(nodes)
    anchors = None
    if anchor:
        boxes = [tuple(sorted(np.asarray(n.seeds).tolist())) for n in anchor]
        anchors = (node_parameters(anchor), [n.values for n in anchor], boxes)
    return CalibratedModel.from_nodes(
        names,
        node_parameters(grid),
        [n.values for n in grid],
        background,
        emulator=emulator,
        anchors=anchors,
    )


def model_of(calibration):
    """The fitted model of a calibration (its stored emulator; refitted when absent)."""
    emulator = Emulator.from_arrays(calibration.emulator) if calibration.emulator else None
    return fit_model(
        calibration.names, calibration.nodes, calibration.nodes[0].background, emulator=emulator
    )


def study_data(calibration):
    """The calibration config's study part (a dict for ``config.from_dict``): the settings
    data must be sliced and measured with."""
    data = tomllib.loads(calibration.provenance["config_toml"])
    for table in ("grid", "anchor", "anchor_sets", "held_out"):
        data.pop(table, None)
    return data
