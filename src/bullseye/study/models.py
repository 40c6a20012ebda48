"""The models of a study: where each one's particles come from, its seeds, and pairing.

A study is a list of models (``[[models]]`` in a config file, docs/config.md). A
model has exactly one source of particles:

- its own particle-mesh simulations (the default), with a cosmology and seeds;
- snapshot files (``snapshots = "pattern"`` or a list; realization i is the i-th file);
- a tagged subset of another model's particles (``tag = {of = "high", nu = 1.0}``):
  the Lagrangian bias of Thomas et al. (2003, sec. 2), whose biased model is the
  subset of the high-Omega run where the linear density, CIC-smoothed, exceeds 1 sigma;
- tracers of a registered kind drawn from another model's particles (``[models.tracers]
  kind = "hod"``, :mod:`bullseye.study.tracer_models`), at a number density;
- a view of another model (``view_of = "high"``): its particles (and tags), sliced with
  the view's own slice settings, with no simulation or tagging of its own.

Any model may set its own slice settings (``slicing = {thickness = 2}``); what it
leaves out is the study's ``[slices]``.

Seeds: realization r of a simulated model starts from the seed
sha256(base seed, seed group, r), the seed group being the model's name unless
``seed_group`` says otherwise. Models of one seed group share their initial phases
(common random numbers); the others are independent.

Pairing: two samples are paired when they come from the same particles or the same
initial phases, so that they can also be tested realization by realization
(docs/science.md sec. 6). That follows from provenance alone (:func:`paired`) and is never
declared.
"""

import dataclasses
import hashlib
from dataclasses import dataclass

from .._errors import BullseyeError
from ..sim.camb_table import PLANCK18_H, PLANCK18_N_S
from ..sim.cosmology import Cosmology
from ..tracers.tagging import PAPER_TAGGING_RADIUS, TAGGING_KERNELS
from . import _schema
from .comparisons import Comparison
from .tracer_models import Tracers, parse_tracers

#: Linear spectra of a simulated model (:class:`bullseye.sim.cosmology.Cosmology`): BBKS
#: with shape ``gamma`` (h/Mpc) and index ``n_s``; a tabulated P(k); a tabulated T(k) with
#: P = A k^n_s T^2; camb's Planck 2018 T(k) (flat, h and n_s Planck's unless given, which
#: the table refuses). Every one is normalised to ``sigma8``.
SPECTRA = ("bbks", "power_table", "transfer_table", "camb_planck18")
SPACES = ("real", "redshift")

#: Per-slice statistics a comparison can test (columns of ``slice_results.csv``), and
#: whether each is measured per filling factor (True) or once per slice (False).
STATISTICS = {"void_ratio": True, "structure_ratio": True, "delta_phi": False}


@dataclass(frozen=True)
class Tag:
    """Lagrangian bias tagging of another model's particles (a model's ``tag`` table).

    Attributes
    ----------
    of : Model
        The model whose particles are tagged: simulated, or snapshots that carry
        ``ic/delta_linear``; not itself tagged.
    nu : float
        Threshold in standard deviations of the linear density (used when
        ``target_bias`` is 0); 1 tags 15.9% of a Gaussian field.
    target_bias : float
        When > 0, tag each realization at the nu whose b = sigma8(tagged) /
        sigma8(all) equals it (the paper's b is 1.8); 0 is off.
    kernel : str
        The tagging field, one of :data:`bullseye.tracers.tagging.TAGGING_KERNELS`: ``"cic"``
        (the default: delta_linear times the CIC window of one cell, the paper's "R = 1 Mpc
        (Cloud in Cell smoothing)"), ``"painted"``, ``"gaussian"`` or ``"grid"``.
    radius : float or None
        Radius R of the ``"gaussian"`` kernel, Mpc/h (default
        :data:`~bullseye.tracers.tagging.PAPER_TAGGING_RADIUS`, the paper's 1 Mpc); None for
        the other kernels.
    """

    of: "Model"
    nu: float = 1.0
    target_bias: float = 0.0
    kernel: str = "cic"
    radius: float | None = None

    def __post_init__(self):
        # Resolved here, so that a gaussian tag written back (to_dict) reads back equal.
        if self.kernel == "gaussian" and self.radius is None:
            object.__setattr__(self, "radius", PAPER_TAGGING_RADIUS)

    def to_dict(self):
        """The ``tag`` table: the model tagged, its threshold, its kernel (and radius)."""
        d = {"of": self.of.name}
        if self.target_bias:
            d["target_bias"] = self.target_bias
        else:
            d["nu"] = self.nu
        d["kernel"] = self.kernel
        if self.radius is not None:
            d["radius"] = self.radius
        return d

    def describe(self):
        """The tagging in words: threshold and kernel."""
        threshold = (
            f"at the nu giving b = {self.target_bias:g}"
            if self.target_bias
            else f"above nu = {self.nu:g} sigma"
        )
        field = f"{self.kernel} field"
        if self.radius is not None:
            field = f"{self.kernel} field of R = {self.radius:g} Mpc/h"
        return f"{threshold} of the {field}"


@dataclass(frozen=True)
class Slicing:
    """A model's own slice settings (its ``slicing`` table); None takes the study's ``[slices]``.

    Attributes
    ----------
    smoothing_fraction : float or None
        Gaussian smoothing length over the slice's correlation length (lambda / r0).
    thickness : int or None
        Slice thickness in mesh cells.
    """

    smoothing_fraction: float | None = None
    thickness: int | None = None

    def to_dict(self):
        """The keys that are set."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclass(frozen=True)
class Model:
    """One model of a study. The defaults are the paper's (sec. 2), at Omega_m = 1.

    Attributes
    ----------
    name : str
        Label (lower-case letters, digits, _), used in task and file names.
    omega_m, omega_lambda : float
        Matter and cosmological-constant densities today; open when omega_lambda is 0.
    h : float
        H0 / (100 km/s/Mpc); only enters conversions (lengths stay Mpc/h).
    sigma8 : float
        Linear-theory rms in top-hat spheres of 8 Mpc/h at a = 1.
    spectrum : str
        One of :data:`SPECTRA`.
    gamma : float
        BBKS shape, h/Mpc (0.225 is the paper's Gamma h = 0.15 / Mpc for h = 2/3).
    n_s : float
        Primordial index (bbks and transfer_table).
    spectrum_file : str or None
        The table of a power_table or transfer_table spectrum (k in h/Mpc, then
        P in (Mpc/h)^3 or T), resolved.
    realizations : int or None
        Boxes of a simulated model; None is the study's ``realizations``.
    seed_group : str or None
        Models of one group share seeds; None is the model's own name.
    snapshots : tuple of str
        Snapshot files (resolved, sorted): the model's particles instead of simulations.
    tag : Tag or None
        The model is a tagged subset of another's particles.
    tracers : Tracers or None
        The model is tracers of a registered kind drawn from another's particles.
    view_of : Model or None
        The model is a view of another (never itself a view): the same particles and
        tags, sliced with this model's ``slicing``.
    slicing : Slicing
        The model's own slice settings; those left None are the study's.
    """

    name: str
    omega_m: float = 1.0
    omega_lambda: float = 0.0
    h: float = 2.0 / 3.0
    sigma8: float = 0.93
    spectrum: str = "bbks"
    gamma: float = 0.225
    n_s: float = 1.0
    spectrum_file: str | None = None
    realizations: int | None = None
    seed_group: str | None = None
    snapshots: tuple = ()
    tag: Tag | None = None
    tracers: Tracers | None = None
    view_of: "Model | None" = None
    slicing: Slicing = Slicing()

    @property
    def source(self):
        """``"simulate"``, ``"snapshots"``, ``"tag"``, ``"tracers"`` or ``"view"``."""
        if self.view_of is not None:
            return "view"
        if self.tag is not None:
            return "tag"
        if self.tracers is not None:
            return "tracers"
        return "snapshots" if self.snapshots else "simulate"

    @property
    def root(self):
        """The model whose snapshots (and tags) this one slices: the model a view shows,
        or itself."""
        return self.view_of if self.view_of is not None else self

    @property
    def particles(self):
        """The model whose particles this one uses: itself, the model it tags, or that of
        the model it views."""
        if self.view_of is not None:
            return self.view_of.particles
        if self.tracers is not None:
            return self.tracers.of
        return self.tag.of if self.tag is not None else self

    @property
    def group(self):
        """The seed group of the simulations this model's particles come from."""
        own = self.particles
        return own.seed_group or own.name

    def cosmology_params(self):
        """Keyword arguments of :class:`bullseye.sim.cosmology.Cosmology` (simulated models)."""
        params = {
            "omega_m": self.omega_m,
            "omega_lambda": self.omega_lambda,
            "h": self.h,
            "sigma8": self.sigma8,
        }
        if self.spectrum == "bbks":
            return {**params, "gamma": self.gamma, "n_s": self.n_s}
        if self.spectrum == "camb_planck18":
            return {**params, "n_s": self.n_s, "spectrum": self.spectrum}
        kind = "power" if self.spectrum == "power_table" else "transfer"
        params["power_spectrum_file"] = self.spectrum_file
        params["power_spectrum_kind"] = kind
        return params if kind == "power" else {**params, "n_s": self.n_s}

    def cosmology(self):
        """The model's :class:`~bullseye.sim.cosmology.Cosmology` (validated)."""
        return Cosmology(**self.cosmology_params())

    def to_dict(self):
        """The model's ``[[models]]`` entry: only the keys that apply to its source.

        ``slicing`` is written only when the model sets one of its keys, so a study
        without it writes (and hashes) as before.
        """
        d = self._source_dict()
        slicing = self.slicing.to_dict()
        return {**d, "slicing": slicing} if slicing else d

    def _source_dict(self):
        if self.view_of is not None:
            return {"name": self.name, "view_of": self.view_of.name}
        if self.tag is not None:
            return {"name": self.name, "tag": self.tag.to_dict()}
        if self.tracers is not None:
            return {"name": self.name, "tracers": self.tracers.to_dict()}
        if self.snapshots:
            return {"name": self.name, "snapshots": list(self.snapshots)}
        d = {"name": self.name, **self.cosmology_params(), "spectrum": self.spectrum}
        if "power_spectrum_file" in d:
            d["spectrum_file"] = d.pop("power_spectrum_file")
            d.pop("power_spectrum_kind")
        for key in ("realizations", "seed_group"):
            if getattr(self, key) is not None:
                d[key] = getattr(self, key)
        return d

    def describe(self):
        """One line: the model's source (and cosmology), for the report and the log."""
        if self.view_of is not None:
            text = f"{self.name}: a view of {self.view_of.name}"
        elif self.tag is not None:
            text = f"{self.name}: particles of {self.tag.of.name} tagged {self.tag.describe()}"
        elif self.tracers is not None:
            text = f"{self.name}: {self.tracers.describe()}"
        elif self.snapshots:
            text = f"{self.name}: {len(self.snapshots)} snapshot files"
        else:
            text = f"{self.name}: {self.cosmology().summary()}, seed group {self.group}"
        own = self.slicing.to_dict()
        if own:
            words = {"smoothing_fraction": "smoothing fraction", "thickness": "thickness (cells)"}
            text += ", sliced at " + ", ".join(f"{words[k]} {v:g}" for k, v in own.items())
        return text


def derive_seed(base_seed, group, realization):
    """The seed of realization ``realization`` of seed group ``group`` (32 bits).

    Adding realizations keeps the earlier ones; the groups ``high`` and ``low`` (or
    ``shared`` for both) give the seeds of bullseye 0.3.
    """
    text = f"bullseye-seed:{base_seed}:{group}:{realization}"
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")


def provenance(model):
    """What a model's particles are made from: its files, or its simulations' seed group.

    The simulation settings are one ``[simulation]`` table for the whole study, so
    the seed group is all that tells two simulated models' initial phases apart.
    """
    own = model.particles
    if own.snapshots:
        return ("snapshots", own.snapshots)
    return ("simulated", own.group)


def paired(model_a, model_b):
    """True when two models' samples can be tested pair by pair (docs/science.md sec. 6).

    That is the same model, a tagged subset of the same run, a view of either, or
    simulations with the same seed group (common random numbers): realization r of one
    and of the other then come from the same particles or the same initial phases.
    """
    return provenance(model_a) == provenance(model_b)


# --- reading ``[[models]]`` ------------------------------------------------------------

_COSMOLOGY_KEYS = ("omega_m", "omega_lambda", "h", "sigma8", "spectrum", "gamma", "n_s")
_KEYS = ("name", *_COSMOLOGY_KEYS, "spectrum_file", "realizations", "seed_group")
_KEYS += ("snapshots", "tag", "tracers", "view_of", "slicing")
_SOURCES = ("snapshots", "tag", "tracers", "view_of")
_KINDS = {
    "omega_m": float,
    "omega_lambda": float,
    "h": float,
    "sigma8": float,
    "spectrum": str,
    "gamma": float,
    "n_s": float,
    "realizations": int,
    "seed_group": str,
}
_TAG_KEYS = ("of", "nu", "target_bias", "kernel", "radius")
_SLICING_KINDS = {"smoothing_fraction": float, "thickness": int}


def parse_models(items, base_dir="."):
    """The ``[[models]]`` list of a config file as a tuple of :class:`Model`.

    Parameters
    ----------
    items : list of dict
        The parsed TOML tables.
    base_dir : path
        Directory that relative snapshot patterns and spectrum files are taken from.
    """
    if not isinstance(items, list) or not items:
        raise BullseyeError("models: expected a non-empty list of [[models]] tables")
    entries = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise BullseyeError(f"models[{i}]: expected a table [[models]]")
        if "name" not in item:
            raise BullseyeError(f"models[{i}].name: every model needs a name")
        name = _schema.check_label(f"models[{i}].name", item["name"])
        key = f"models.{name}"
        _schema.check_table(key, item, _KEYS)
        if any(name == other for _, other, _ in entries):
            raise BullseyeError(f"{key}: two models are called {name!r}")
        sources = [k for k in _SOURCES if k in item]
        if len(sources) > 1:
            raise BullseyeError(
                f"{key}.{sources[1]}: a model has one source of particles, not "
                f"{' and '.join(sources)}"
            )
        entries.append((key, name, item))
    own = {
        name: _own_particles(key, name, item, base_dir)
        for key, name, item in entries
        if not any(k in item for k in ("tag", "tracers", "view_of"))
    }
    shown = {**own}
    for key, name, item in entries:
        if "tag" in item:
            shown[name] = _tagged(key, name, item, own)
        elif "tracers" in item:
            shown[name] = _drawn(key, name, item, own)
    views = {name: (key, item) for key, name, item in entries if "view_of" in item}
    for name in views:
        shown[name] = _view(name, views, shown)
    return tuple(shown[name] for _, name, _ in entries)


def _slicing(key, item):
    """A model's ``slicing`` table as :class:`Slicing` (empty when it has none)."""
    if "slicing" not in item:
        return Slicing()
    table = _schema.check_table(f"{key}.slicing", item["slicing"], tuple(_SLICING_KINDS))
    values = {
        k: _schema.coerce(f"{key}.slicing.{k}", v, _SLICING_KINDS[k]) for k, v in table.items()
    }
    slicing = Slicing(**values)
    check_slicing(f"{key}.slicing", slicing.smoothing_fraction, slicing.thickness)
    return slicing


def _own_particles(key, name, item, base_dir):
    """A model of simulations or of snapshot files."""
    slicing = _slicing(key, item)
    if "snapshots" in item:
        extra = [k for k in item if k not in ("name", "snapshots", "slicing")]
        if extra:
            raise BullseyeError(
                f"{key}.{extra[0]}: a model of snapshots takes its cosmology and its "
                "realizations from the files"
            )
        paths = _schema.resolve_patterns(f"{key}.snapshots", item["snapshots"], base_dir)
        return Model(name, snapshots=paths, slicing=slicing)
    if "omega_m" not in item:
        raise BullseyeError(
            f"{key}.omega_m: a simulated model needs omega_m (or snapshots, a tag, view_of)"
        )
    values = {k: _schema.coerce(f"{key}.{k}", v, _KINDS[k]) for k, v in item.items() if k in _KINDS}
    spectrum = values.get("spectrum", "bbks")
    _schema.check_choice(f"{key}.spectrum", [spectrum], SPECTRA)
    if spectrum != "bbks" and "gamma" in item:
        raise BullseyeError(f"{key}.gamma: only the bbks spectrum has a shape parameter")
    if spectrum == "power_table" and "n_s" in item:
        raise BullseyeError(f"{key}.n_s: a power_table is the whole spectral shape")
    if spectrum in ("bbks", "camb_planck18") and "spectrum_file" in item:
        raise BullseyeError(f"{key}.spectrum_file: the {spectrum} spectrum reads no file")
    if spectrum == "camb_planck18":
        # The table's own flat Planck 2018 background, unless the config says otherwise
        # (then Cosmology refuses it in one line).
        values.setdefault("omega_lambda", 1.0 - values["omega_m"])
        values.setdefault("h", PLANCK18_H)
        values.setdefault("n_s", PLANCK18_N_S)
    elif spectrum != "bbks":
        if "spectrum_file" not in item:
            raise BullseyeError(f"{key}.spectrum_file: a {spectrum} spectrum needs its file")
        values["spectrum_file"] = _schema.resolve_file(
            f"{key}.spectrum_file", item["spectrum_file"], base_dir
        )
    if values.get("seed_group") == name:
        del values["seed_group"]  # the default, written once
    return Model(name, **values, slicing=slicing)


def _tagged(key, name, item, own):
    """A model of tagged particles of another model (``own``: the models with particles)."""
    extra = [k for k in item if k not in ("name", "tag", "slicing")]
    if extra:
        raise BullseyeError(
            f"{key}.{extra[0]}: a tagged model has the cosmology, realizations and seeds of "
            "the model it tags"
        )
    tag = _schema.check_table(f"{key}.tag", item["tag"], _TAG_KEYS)
    if "of" not in tag:
        raise BullseyeError(f"{key}.tag.of: name the model whose particles are tagged")
    of = _schema.check_label(f"{key}.tag.of", tag["of"])
    if of not in own:
        raise BullseyeError(f"{key}.tag.of: {of!r} is not a model with particles of its own")
    if "nu" in tag and "target_bias" in tag:
        raise BullseyeError(f"{key}.tag: give nu or target_bias, not both")
    nu = _schema.coerce(f"{key}.tag.nu", tag.get("nu", 1.0), float)
    target_bias = _schema.coerce(f"{key}.tag.target_bias", tag.get("target_bias", 0.0), float)
    kernel = _schema.check_type(f"{key}.tag.kernel", tag.get("kernel", "cic"), str)
    radius = None
    if "radius" in tag:
        radius = _schema.coerce(f"{key}.tag.radius", tag["radius"], float)
    check_tagging(f"{key}.tag", kernel, radius)
    tagging = Tag(own[of], nu, target_bias, kernel, radius)
    return Model(name, tag=tagging, slicing=_slicing(key, item))


def _drawn(key, name, item, own):
    """A model of tracers of a registered kind drawn from another model's particles."""
    extra = [k for k in item if k not in ("name", "tracers", "slicing")]
    if extra:
        raise BullseyeError(
            f"{key}.{extra[0]}: a model of tracers has the cosmology, realizations and seeds "
            "of the model it draws from"
        )
    tracers = parse_tracers(f"{key}.tracers", item["tracers"], own)
    return Model(name, tracers=tracers, slicing=_slicing(key, item))


def _view(name, views, shown):
    """The view ``name`` of ``views`` (name -> (key, table)), a view of a view being one of
    the root; ``shown``: the models that are not views."""
    key, item = views[name]
    extra = [k for k in item if k not in ("name", "view_of", "slicing")]
    if extra:
        raise BullseyeError(
            f"{key}.{extra[0]}: a view has the particles, cosmology and tags of the model it "
            "views; it takes only name, view_of and slicing"
        )
    chain = [name]
    while chain[-1] in views:
        parent_key, parent = views[chain[-1]]
        of = _schema.check_label(f"{parent_key}.view_of", parent["view_of"])
        if of in chain:
            raise BullseyeError(f"{key}.view_of: the views {' -> '.join([*chain, of])} loop")
        if of not in shown and of not in views:
            raise BullseyeError(f"{parent_key}.view_of: {of!r} is not a model of the study")
        chain.append(of)
    return Model(name, view_of=shown[chain[-1]], slicing=_slicing(key, item))


def check_tag(key, nu, target_bias):
    """The possible thresholds of a tagging; ``key`` names the table they came from."""
    if not -5 < nu < 5:
        raise BullseyeError(f"{key}.nu: must lie in (-5, 5) sigma, got {nu}")
    if not (target_bias == 0 or 1 < target_bias < 10):
        raise BullseyeError(f"{key}.target_bias: must be 0 (off) or in (1, 10), got {target_bias}")


def check_tagging(key, kernel, radius):
    """A tagging kernel, and the radius (Mpc/h) that only the gaussian one takes."""
    _schema.check_choice(f"{key}.kernel", [kernel], TAGGING_KERNELS)
    if kernel != "gaussian" and radius is not None:
        raise BullseyeError(
            f"{key}.radius: only the gaussian tagging kernel has a radius, not {kernel!r}"
        )
    if radius is not None and not radius > 0:
        raise BullseyeError(f"{key}.radius: must be positive (Mpc/h), got {radius}")


def check_slicing(key, smoothing_fraction, thickness):
    """Slice settings of ``[slices]`` or of a model (None: not set); ``key`` names the table."""
    if thickness is not None:
        _schema.positive(f"{key}.thickness", thickness)
    if smoothing_fraction is not None and not 0 < smoothing_fraction <= 4:
        raise BullseyeError(
            f"{key}.smoothing_fraction: must lie in (0, 4], got {smoothing_fraction}"
        )


_COSMOLOGY_NAMES = ("omega_m", "omega_lambda", "h", "sigma8", "gamma", "n_s")


def validate_models(models):
    """Check a study's models for possibility; one-line errors naming the model.

    Each simulated model's cosmology is validated by building it
    (:class:`~bullseye.sim.cosmology.Cosmology` checks its own values).
    """
    if not models:
        raise BullseyeError("models: a study needs at least one model")
    names = [m.name for m in models]
    for m in models:
        key = f"models.{m.name}"
        _schema.check_label(f"{key}.name", m.name)
        if names.count(m.name) > 1:
            raise BullseyeError(f"{key}: two models are called {m.name!r}")
        check_slicing(f"{key}.slicing", m.slicing.smoothing_fraction, m.slicing.thickness)
        if m.source == "view":
            if m.view_of not in models or m.view_of.source == "view":
                raise BullseyeError(
                    f"{key}.view_of: {m.view_of.name!r} is not a model of this study that is "
                    "not itself a view"
                )
        elif m.source == "tag":
            if m.tag.of not in models or m.tag.of.source in ("tag", "tracers", "view"):
                raise BullseyeError(
                    f"{key}.tag.of: {m.tag.of.name!r} is not a model of this study with "
                    "particles of its own"
                )
            check_tag(f"{key}.tag", m.tag.nu, m.tag.target_bias)
            check_tagging(f"{key}.tag", m.tag.kernel, m.tag.radius)
        elif m.source == "tracers":
            if m.tracers.of not in models or m.tracers.of.source in ("tag", "tracers", "view"):
                raise BullseyeError(
                    f"{key}.tracers.of: {m.tracers.of.name!r} is not a model of this study "
                    "with particles of its own"
                )
        elif m.source == "simulate":
            _schema.check_choice(f"{key}.spectrum", [m.spectrum], SPECTRA)
            if m.realizations is not None:
                _schema.positive(f"{key}.realizations", m.realizations)
            if m.seed_group is not None:
                _schema.check_label(f"{key}.seed_group", m.seed_group)
            try:
                m.cosmology()
            except BullseyeError as exc:
                raise _schema.rename_error(key, exc, _COSMOLOGY_NAMES) from None
    return models


# --- reading ``[[comparisons]]`` -------------------------------------------------------

_COMPARISON_KEYS = ("table", "statistic", "model_a", "space_a", "model_b", "space_b")
_COMPARISON_KEYS += ("filling_factor",)


def parse_comparisons(items, models, test_filling_factor):
    """The ``[[comparisons]]`` list as :class:`~bullseye.study.comparisons.Comparison` records.

    ``space_a`` and ``space_b`` default to ``redshift``, ``table`` to ``"comparisons"``,
    and a per-filling-factor statistic's ``filling_factor`` to ``test_filling_factor``.
    ``paired`` follows from the models (:func:`paired`); a ``paired`` key is an error.
    """
    if not isinstance(items, list) or not items:
        raise BullseyeError("comparisons: expected a non-empty list of [[comparisons]] tables")
    by_name = {m.name: m for m in models}
    comparisons = []
    for i, item in enumerate(items):
        key = f"comparisons[{i}]"
        if isinstance(item, dict) and "paired" in item:
            raise BullseyeError(
                f"{key}.paired: follows from the models (same run, a tagged subset, or "
                "shared seeds) and is never set by hand"
            )
        _schema.check_table(key, item, _COMPARISON_KEYS)
        for required in ("statistic", "model_a", "model_b"):
            if required not in item:
                raise BullseyeError(f"{key}.{required}: every comparison needs one")
        values = {
            k: _schema.check_type(f"{key}.{k}", item.get(k, default), str)
            for k, default in (
                ("table", "comparisons"),
                ("statistic", None),
                ("model_a", None),
                ("space_a", "redshift"),
                ("model_b", None),
                ("space_b", "redshift"),
            )
        }
        statistic = values["statistic"]
        phi = None
        if STATISTICS.get(statistic):
            phi = _schema.coerce(
                f"{key}.filling_factor", item.get("filling_factor", test_filling_factor), float
            )
        elif "filling_factor" in item:
            raise BullseyeError(f"{key}.filling_factor: {statistic!r} is one value per slice")
        model_a, model_b = by_name.get(values["model_a"]), by_name.get(values["model_b"])
        pair = model_a is not None and model_b is not None and paired(model_a, model_b)
        comparisons.append(Comparison(**values, filling_factor=phi, paired=pair))
    return tuple(comparisons)


def check_comparisons(comparisons, models, spaces, filling_factors):
    """Every comparison names two samples the study has, of a statistic it measures."""
    by_name = {m.name: m for m in models}
    for i, c in enumerate(comparisons):
        key = f"comparisons[{i}]"
        if c.statistic not in STATISTICS:
            raise BullseyeError(
                f"{key}.statistic: {c.statistic!r} is not one of {', '.join(STATISTICS)}"
            )
        for side in ("a", "b"):
            model, space = getattr(c, f"model_{side}"), getattr(c, f"space_{side}")
            if model not in by_name:
                raise BullseyeError(f"{key}.model_{side}: {model!r} is not a model of the study")
            if space not in spaces:
                raise BullseyeError(
                    f"{key}.space_{side}: {space!r} is not one of slices.spaces "
                    f"({', '.join(spaces)})"
                )
        if (c.model_a, c.space_a) == (c.model_b, c.space_b):
            raise BullseyeError(f"{key}: compares {c.model_a} in {c.space_a} space with itself")
        if STATISTICS[c.statistic]:
            if c.filling_factor is None or not any(
                abs(c.filling_factor - phi) < 1e-12 for phi in filling_factors
            ):
                raise BullseyeError(
                    f"{key}.filling_factor: {c.filling_factor} is not one of "
                    "statistics.filling_factors"
                )
        elif c.filling_factor is not None:
            raise BullseyeError(f"{key}.filling_factor: {c.statistic!r} is one value per slice")
        if c.paired != paired(by_name[c.model_a], by_name[c.model_b]):
            raise BullseyeError(f"{key}.paired: does not follow from the models' provenance")
    return comparisons
