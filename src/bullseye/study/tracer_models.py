"""A model's tracers of a registered kind: the ``[models.tracers]`` table.

The new form of a model that draws tracers from another model's particles::

    [[models]]
    name = "galaxies"
    [models.tracers]
    of = "high"
    kind = "hod"                  # a kind of bullseye.tracers.registry
    number_density = 1e-3         # (h/Mpc)^3; optional
    sigma_log_m = 0.3             # the kind's own parameters

Every parameter of the kind may be set (the others take the kind's defaults, which
are written out so that the task keys name all of them). A ``lagrangian`` model may
give ``target_bias`` instead of ``nu``: each realization is tagged at the nu whose
b = sigma8(tagged) / sigma8(all) equals it, then subsampled. The old form, ``tag =
{of = ..., nu = ...}``, keeps its own tasks and keys (:class:`bullseye.study.models.Tag`);
it is the ``lagrangian`` kind at its full density (:meth:`Tracers.from_tag`).
"""

from dataclasses import dataclass

from .._errors import BullseyeError
from ..tracers.registry import KINDS, check_number_density, kind_parameters, tracer_kind
from . import _schema

#: Keys of a ``[models.tracers]`` table besides the kind's own parameters.
TABLE_KEYS = ("of", "kind", "number_density", "target_bias")


@dataclass(frozen=True)
class Tracers:
    """Tracers of a registered kind drawn from another model's particles.

    Attributes
    ----------
    of : Model
        The model whose snapshots the tracers are drawn from (with particles of its own).
    kind : str
        A kind of :data:`bullseye.tracers.registry.KINDS`.
    params : tuple of (str, value)
        Every parameter of the kind (defaults filled in), sorted by name.
    number_density : float or None
        Wanted n_g, (h/Mpc)^3; None keeps every selected particle (``hod``: the given
        log M_min).
    target_bias : float
        ``lagrangian`` only: when > 0, the nu whose tags have this b (then ``nu`` is
        unused); 0 is off.
    """

    of: "object"
    kind: str
    params: tuple = ()
    number_density: float | None = None
    target_bias: float = 0.0

    @property
    def parameters(self):
        """The kind's parameters as a dict."""
        return dict(self.params)

    def to_dict(self):
        """The ``tracers`` table: every key, so that it reads back equal."""
        d = {"of": self.of.name, "kind": self.kind, **self.parameters}
        d = {k: v for k, v in d.items() if v is not None}
        if self.number_density is not None:
            d["number_density"] = self.number_density
        if self.target_bias:
            d["target_bias"] = self.target_bias
            d.pop("nu", None)
        return d

    def describe(self):
        """The tracers in words: kind, density and what was set."""
        density = f" at n_g = {self.number_density:g} (h/Mpc)^3" if self.number_density else ""
        bias = f", at the nu giving b = {self.target_bias:g}" if self.target_bias else ""
        return f"{self.kind} tracers of {self.of.name}{density}{bias}"

    @classmethod
    def from_tag(cls, tag):
        """The old ``tag`` table as the ``lagrangian`` kind (no subsample)."""
        params = {"nu": tag.nu, "kernel": tag.kernel, "radius": tag.radius}
        return cls(tag.of, "lagrangian", tuple(sorted(params.items())), None, tag.target_bias)


def _coerce(key, value, default):
    """A kind parameter from TOML, as the type of its default (a number when None)."""
    if isinstance(default, bool):
        return _schema.check_type(key, value, bool)
    if isinstance(default, int):
        return _schema.check_type(key, value, int)
    if isinstance(default, float) or (default is None and not isinstance(value, str)):
        return _schema.check_type(key, value, float)
    return _schema.check_type(key, value, str)


def parse_tracers(key, table, own):
    """A ``[models.tracers]`` table as :class:`Tracers`; ``own``: the models with particles.

    Unknown kinds and parameters, wrong types and a density that is not positive are
    one-line errors naming the key.
    """
    if not isinstance(table, dict):
        raise BullseyeError(f"{key}: expected a table [models.tracers]")
    for required in ("of", "kind"):
        if required not in table:
            raise BullseyeError(f"{key}.{required}: a tracers table needs one")
    of = _schema.check_label(f"{key}.of", table["of"])
    if of not in own:
        raise BullseyeError(f"{key}.of: {of!r} is not a model with particles of its own")
    name = _schema.check_type(f"{key}.kind", table["kind"], str)
    if name not in KINDS:
        raise BullseyeError(f"{key}.kind: {name!r} is not one of {', '.join(KINDS)}")
    defaults = tracer_kind(name).parameters
    given = {k: v for k, v in table.items() if k not in TABLE_KEYS}
    unknown = sorted(set(given) - set(defaults))
    if unknown:
        known = ", ".join(defaults) or "none"
        raise BullseyeError(
            f"{key}.{unknown[0]}: not a parameter of the {name} kind (its parameters: {known})"
        )
    values = {k: _coerce(f"{key}.{k}", v, defaults[k]) for k, v in given.items()}
    target_bias = 0.0
    if "target_bias" in table:
        if name != "lagrangian":
            raise BullseyeError(f"{key}.target_bias: only the lagrangian kind has a target bias")
        if "nu" in table:
            raise BullseyeError(f"{key}: give nu or target_bias, not both")
        target_bias = _schema.coerce(f"{key}.target_bias", table["target_bias"], float)
    density = None
    if "number_density" in table:
        raw = _schema.coerce(f"{key}.number_density", table["number_density"], float)
        try:
            density = check_number_density(raw)
        except BullseyeError as exc:
            raise BullseyeError(f"{key}.number_density: {exc}") from None
    params = kind_parameters(name, values)
    return Tracers(own[of], name, tuple(sorted(params.items())), density, target_bias)
