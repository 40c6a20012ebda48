"""The galaxy calibration's design: boxes over cosmology, tracer draws over the tracer prior.

Issue 26 asks for a calibration from independent boxes, not a common-seed grid:

- **Design boxes**: a scrambled Sobol sequence (Owen scrambling, :class:`scipy.stats.qmc.Sobol`;
  Sobol 1967, Owen 1998) over the flat cosmology prior, Omega_m in [0.15, 1.0] and sigma8 in
  [0.6, 1.1], ``n_boxes`` of them (>= 200), each its own simulation seed: no common random
  numbers. The spectrum is camb's Planck 2018 T(k) (:mod:`bullseye.sim.camb_table`), flat.
- **Tracer draws** of each box (>= 4), from the flat tracer prior: HOD galaxies (Zheng et al.
  2007 with the velocity biases alpha_c, alpha_s of Guo et al. 2015; log M_min solved for the
  draw's n_g with M_0 and M_1 tied to it, the ``hod_scaled`` kind), Lagrangian tags at the
  same densities, and Lagrangian tags at the dense setting of the default ``bullseye run``
  (every tag, no subsample). n_g is log-uniform in
  [2e-4, 1e-3] (h/Mpc)^3, what halos of 20 or more particles allow at 128^3 in
  170.667 Mpc/h (docs/tracers.md). The tracer parameters come from a second scrambled Sobol
  sequence per family, so they fill their prior too, independently of the cosmology.
- **Held-out boxes** (>= 120): truths drawn at random from the same flat prior (random, not
  Sobol: simulation-based calibration needs draws from the prior; Talts et al. 2018), with
  seeds of their own, one random tracer draw each, none closer to a design point or an
  earlier validation point than :data:`MIN_SEPARATION` (in prior-scaled units).
- **Covariance points**: two cosmologies with ``covariance_seeds`` (30) boxes each and fixed
  tracers, for the check of the parameter-dependent covariance.

Everything follows from :class:`DesignSpec` (its ``seed`` above all) and is declared in
``data/galaxy_calibration.toml`` before any calibration is made; the file records the spec's
hash and the held-out truths, and :func:`check_declaration` verifies both against a fresh
regeneration. Units: Omega_m, sigma8 dimensionless; n_g in (h/Mpc)^3; HOD masses in
dex relative to M_min; velocity biases in units of sigma_vir; nu in units of the linear sigma.
"""

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .training import TracerFamily

#: The declared design file shipped with bullseye.
DECLARATION = "galaxy_calibration.toml"
FAMILIES = ("hod", "lagrangian", "dense")
#: Flat priors of the tracer parameters: the ``hod_scaled`` kind's (M_0 and M_1 in dex
#: relative to M_min, alpha_c and alpha_s in units of sigma_vir; :mod:`bullseye.tracers.hod_scaled`)
#: and the Lagrangian threshold nu (units of the linear sigma); the rest dimensionless.
#: M_1 / M_min from 6 to 30 and M_0 / M_min from 0.3 to 3 hold the Zheng et al. (2007) fits.
HOD_PRIOR = {
    "sigma_log_m": (0.2, 0.6),
    "log_m0_offset": (-0.5, 0.5),
    "log_m1_offset": (0.8, 1.5),
    "alpha": (0.7, 1.3),
    "alpha_c": (0.0, 0.4),
    "alpha_s": (0.7, 1.3),
}
LAGRANGIAN_PRIOR = {"nu": (0.5, 2.0)}
#: Tracer parameter columns (NaN where a family lacks one): the design's HOD parameters
#: (offsets in dex from M_min, velocity biases of sigma_vir), the Lagrangian nu, and the log
#: M_min (log10 Msun/h) the draw solved (or was floored at).
DRAW_COLUMNS = (
    "log_m1_offset",
    "alpha",
    "sigma_log_m",
    "alpha_c",
    "alpha_s",
    "nu",
    "log_m0_offset",
    "log_m_min",
)
#: Held-out truths keep this distance (in units of each prior's width) from design points.
MIN_SEPARATION = 1e-3
#: Points of earlier held-out sets (issue 14's third set), never reused.
EARLIER_VALIDATION_POINTS = ((0.27, 0.80), (0.55, 0.93), (0.9, 0.78))


@dataclass(frozen=True)
class DesignSpec:
    """Everything the design is made from (module docstring); frozen, hashed.

    Attributes
    ----------
    seed : int
        Fixes every random number of the design (the Sobol scrambles, the held-out truths,
        the tracer draws) and is the study's base seed of the boxes' simulations.
    n_boxes, n_held_out : int
        Design boxes (>= 200 for the calibration) and held-out boxes (>= 120).
    hod_draws, lagrangian_draws, dense_draws : int
        Tracer draws per design box of each family (together >= 4).
    omega_m_range, sigma8_range : (float, float)
        The flat cosmology prior (dimensionless).
    density_range : (float, float)
        n_g of the sparse draws, (h/Mpc)^3, log-uniform.
    covariance_points : tuple of (omega_m, sigma8)
    covariance_seeds : int
        Boxes at each covariance point.
    covariance_densities : tuple of float
        n_g of the covariance points' HOD draws, (h/Mpc)^3 (shot noise changes the
        covariance with n_g).
    n_side, box_size : int, float
        Particles per side and box side, Mpc/h.
    steps, a_start : int, float
        PM steps from a_start to a = 1.
    spectrum : str
        ``camb_planck18`` (the calibration) or ``bbks`` (the paper presets' shape).
    """

    seed: int = 26
    n_boxes: int = 200
    n_held_out: int = 120
    hod_draws: int = 2
    lagrangian_draws: int = 1
    dense_draws: int = 1
    omega_m_range: tuple = (0.15, 1.0)
    sigma8_range: tuple = (0.6, 1.1)
    density_range: tuple = (2e-4, 1e-3)
    covariance_points: tuple = ((0.31, 0.81), (0.7, 0.95))
    covariance_seeds: int = 30
    covariance_densities: tuple = (3e-4, 1e-3)
    n_side: int = 128
    box_size: float = 170.667
    steps: int = 30
    a_start: float = 0.05
    spectrum: str = "camb_planck18"
    hod_prior: tuple = tuple(sorted(HOD_PRIOR.items()))
    lagrangian_prior: tuple = tuple(sorted(LAGRANGIAN_PRIOR.items()))
    _checked: bool = field(default=False, repr=False, compare=False)

    def __post_init__(self):
        for name in ("n_boxes", "n_held_out", "covariance_seeds", "n_side", "steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise BullseyeError(f"design.{name}: a positive integer, got {value!r}")
        for name in ("hod_draws", "lagrangian_draws", "dense_draws", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise BullseyeError(f"design.{name}: a non-negative integer, got {value!r}")
        if self.draws_per_box < 1:
            raise BullseyeError("design: every box needs at least one tracer draw")
        for name in ("omega_m_range", "sigma8_range", "density_range"):
            lo, hi = _range(f"design.{name}", getattr(self, name))
            object.__setattr__(self, name, (lo, hi))
        if self.density_range[0] <= 0:
            raise BullseyeError("design.density_range: n_g must be positive, (h/Mpc)^3")
        if self.spectrum not in ("camb_planck18", "bbks"):
            raise BullseyeError(f"design.spectrum: camb_planck18 or bbks, got {self.spectrum!r}")
        points = tuple((float(om), float(s8)) for om, s8 in self.covariance_points)
        object.__setattr__(self, "covariance_points", points)
        object.__setattr__(
            self, "covariance_densities", tuple(map(float, self.covariance_densities))
        )
        object.__setattr__(self, "box_size", float(self.box_size))
        object.__setattr__(self, "a_start", float(self.a_start))

    @property
    def a_end(self):
        """The boxes' epoch: a = 1 (the calibration's snapshots are today's)."""
        return 1.0

    @property
    def draws_per_box(self):
        """Tracer draws of one design box."""
        return self.hod_draws + self.lagrangian_draws + self.dense_draws

    def to_dict(self):
        """The spec as plain JSON/TOML types."""
        d = asdict(self)
        del d["_checked"]
        d["hod_prior"] = {k: list(v) for k, v in self.hod_prior}
        d["lagrangian_prior"] = {k: list(v) for k, v in self.lagrangian_prior}
        return json.loads(json.dumps(d))

    def hash(self):
        """sha256 (hex) of the spec: the design's config hash."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def spectrum_label(spectrum, gamma=0.225, n_s=1.0):
    """A linear spectrum's identity: ``camb_planck18``, or ``bbks gamma G n_s N`` (gamma in
    h/Mpc): what a calibration's setup records and a study's model must share."""
    if spectrum == "bbks":
        return f"bbks gamma {gamma:g} n_s {n_s:g}"
    return spectrum


def design_families(spec):
    """The emulator families of the design's training rows (:class:`~.training.TracerFamily`).

    - ``hod``: the six HOD parameters of :data:`HOD_PRIOR` (M_0 and M_1 as offsets from
      M_min, dex; velocity biases of sigma_vir) and log10 n_g as an observed input: the
      draw's M_min is solved for its n_g, so n_g moves the mean (8 sampled dimensions, 9
      inputs);
    - ``lagrangian``: the tags' threshold nu (linear sigma) and log10 n_g, observed;
    - ``dense``: nu alone: every tag of the threshold, so n_g follows from nu and the field;
    - ``matter``: the box's own particles (b = 1), cosmology alone.
    """
    hod = dict(spec.hod_prior)
    lagrangian = dict(spec.lagrangian_prior)
    return {
        "hod": TracerFamily("hod", tuple(HOD_PRIOR), {k: hod[k] for k in HOD_PRIOR}, True),
        "lagrangian": TracerFamily("lagrangian", ("nu",), lagrangian, True),
        "dense": TracerFamily("dense", ("nu",), lagrangian, False),
        "matter": TracerFamily("matter", (), {}, False),
    }


def _range(key, value):
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise BullseyeError(f"{key}: two numbers (low, high), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise BullseyeError(f"{key}: needs finite low < high, got {value!r}")
    return lo, hi


def spec_from_dict(data):
    """A :class:`DesignSpec` from the ``[design]`` table of a declaration (one-line errors)."""
    if not isinstance(data, dict):
        raise BullseyeError("design: expected a table [design]")
    known = {f for f in DesignSpec.__dataclass_fields__ if not f.startswith("_")}
    unknown = sorted(set(data) - known)
    if unknown:
        raise BullseyeError(f"design.{unknown[0]}: not a design key ({', '.join(sorted(known))})")
    values = dict(data)
    for name in ("hod_prior", "lagrangian_prior"):
        if name in values:
            table = values[name]
            defaults = HOD_PRIOR if name == "hod_prior" else LAGRANGIAN_PRIOR
            if not isinstance(table, dict) or set(table) != set(defaults):
                raise BullseyeError(f"design.{name}: a table of exactly {', '.join(defaults)}")
            values[name] = tuple(
                sorted((k, _range(f"design.{name}.{k}", v)) for k, v in table.items())
            )
    for name in ("covariance_points",):
        if name in values:
            values[name] = tuple(tuple(p) for p in values[name])
    return DesignSpec(**values)


@dataclass(frozen=True)
class Draw:
    """One tracer draw of a box: its family, n_g ((h/Mpc)^3, None: every tag) and parameters."""

    label: str
    family: str
    number_density: float | None
    params: tuple

    @property
    def parameters(self):
        return dict(self.params)


@dataclass(frozen=True)
class Box:
    """One simulation of the design: label, set, cosmology, its draws and its realizations."""

    label: str
    role: str
    omega_m: float
    sigma8: float
    draws: tuple
    realizations: int = 1


def _scale(unit, ranges):
    """Unit-cube points (n, d) onto the flat prior ranges [(lo, hi), ...]."""
    lo = np.array([r[0] for r in ranges])
    hi = np.array([r[1] for r in ranges])
    return lo + unit * (hi - lo)


def _sobol(d, n, seed):
    """n points of a scrambled Sobol sequence in [0, 1)^d (the first n of the next power of
    2: any prefix keeps the sequence's low discrepancy, Owen 1998)."""
    # scipy.stats (0.2 s) only where the design is drawn, not where a calibration is read
    from scipy.stats import qmc

    m = max(0, math.ceil(math.log2(n)))
    return qmc.Sobol(d, scramble=True, seed=seed).random_base2(m)[:n]


def _seeds(spec, n):
    """Independent generator seeds of the design's parts, from ``spec.seed``."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(spec.seed).spawn(n)]


def _tracer_draws(spec, family, n, seed, unit=None):
    """n draws of a family (HOD or sparse/dense Lagrangian) from its flat prior."""
    prior = dict(spec.hod_prior if family == "hod" else spec.lagrangian_prior)
    names = sorted(prior)
    dense = family == "dense"
    d = len(names) + (0 if dense else 1)
    unit = _sobol(d, n, seed) if unit is None else unit
    values = _scale(unit[:, : len(names)], [prior[k] for k in names])
    log_lo, log_hi = (math.log(v) for v in spec.density_range)
    out = []
    for row, point in zip(values, unit, strict=True):
        density = None if dense else float(math.exp(log_lo + point[-1] * (log_hi - log_lo)))
        params = tuple((k, float(v)) for k, v in zip(names, row, strict=True))
        out.append((family, density, params))
    return out


def design_boxes(spec):
    """The design's boxes (:class:`Box`), ``spec.n_boxes`` of them, each with its draws."""
    seeds = _seeds(spec, 8)
    cosmology = _scale(_sobol(2, spec.n_boxes, seeds[0]), [spec.omega_m_range, spec.sigma8_range])
    counts = {"hod": spec.hod_draws, "lagrangian": spec.lagrangian_draws, "dense": spec.dense_draws}
    per_family = {}
    for i, family in enumerate(FAMILIES):
        n = spec.n_boxes * counts[family]
        draws = _tracer_draws(spec, family, n, seeds[1 + i]) if n else []
        # a random pairing of boxes and tracer points: the two sequences stay independent
        order = np.random.default_rng(seeds[4 + i]).permutation(n)
        per_family[family] = [draws[j] for j in order]
    boxes = []
    for b, (omega_m, sigma8) in enumerate(cosmology):
        label = f"d{b:03d}"
        draws = []
        for family in FAMILIES:
            for j in range(counts[family]):
                kind, density, params = per_family[family][b * counts[family] + j]
                draws.append(Draw(f"{label}_{family[:3]}{j}", kind, density, params))
        boxes.append(Box(label, "design", float(omega_m), float(sigma8), tuple(draws)))
    return tuple(boxes)


def held_out_boxes(spec, design=None):
    """The held-out boxes: truths from the flat prior at random, one random draw each.

    A candidate closer than :data:`MIN_SEPARATION` (prior-scaled) to a design point or to
    an earlier validation point is redrawn, so none is a design point.
    """
    design = design_boxes(spec) if design is None else design
    rng = np.random.default_rng(_seeds(spec, 9)[8])
    ranges = [spec.omega_m_range, spec.sigma8_range]
    width = np.array([r[1] - r[0] for r in ranges])
    taken = np.array(
        [(b.omega_m, b.sigma8) for b in design] + list(EARLIER_VALIDATION_POINTS)
    ).reshape(-1, 2)
    weights = np.array([spec.hod_draws, spec.lagrangian_draws, spec.dense_draws], float)
    boxes = []
    while len(boxes) < spec.n_held_out:
        point = _scale(rng.random((1, 2)), ranges)[0]
        if np.min(np.max(np.abs(taken - point) / width, axis=1)) < MIN_SEPARATION:
            continue
        family = FAMILIES[rng.choice(3, p=weights / weights.sum())]
        prior = dict(spec.hod_prior if family == "hod" else spec.lagrangian_prior)
        unit = rng.random((1, len(prior) + (0 if family == "dense" else 1)))
        ((kind, density, params),) = _tracer_draws(spec, family, 1, None, unit=unit)
        label = f"h{len(boxes):03d}"
        draw = Draw(f"{label}_{family[:3]}0", kind, density, params)
        boxes.append(Box(label, "held_out", float(point[0]), float(point[1]), (draw,)))
    return tuple(boxes)


def covariance_boxes(spec):
    """The covariance points: ``covariance_seeds`` boxes each, HOD draws at the prior's
    centre at each of ``covariance_densities``."""
    centre = tuple((k, 0.5 * (lo + hi)) for k, (lo, hi) in spec.hod_prior)
    boxes = []
    for i, (omega_m, sigma8) in enumerate(spec.covariance_points):
        label = f"c{i}"
        draws = tuple(
            Draw(f"{label}_hod{j}", "hod", float(n_g), centre)
            for j, n_g in enumerate(spec.covariance_densities)
        )
        boxes.append(Box(label, "covariance", omega_m, sigma8, draws, spec.covariance_seeds))
    return tuple(boxes)


def all_boxes(spec):
    """Every box of the design, by role: ``{"design": ..., "held_out": ..., "covariance": ...}``."""
    design = design_boxes(spec)
    return {
        "design": design,
        "held_out": held_out_boxes(spec, design),
        "covariance": covariance_boxes(spec),
    }


# --------------------------------------------------------------------- the declaration


def declaration_text(spec):
    """The declaration file of ``spec``: the spec, its hash, the held-out truths (TOML)."""
    from ..study.config import _toml_value

    lines = [
        "# The galaxy calibration's design, declared before any calibration (issue 26).",
        "# Made by bullseye.inference.design.write_declaration; the held-out truths below",
        "# are regenerated from [design] and checked (check_declaration).",
        f'design_hash = "{spec.hash()}"',
        "",
        "[design]",
    ]
    d = spec.to_dict()
    for key in sorted(d):
        if not isinstance(d[key], dict):
            lines.append(f"{key} = {_toml_value(d[key])}")
    for key in ("hod_prior", "lagrangian_prior"):
        lines += ["", f"[design.{key}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in sorted(d[key].items())]
    for box in held_out_boxes(spec):
        (draw,) = box.draws
        lines += ["", "[[held_out]]", f'label = "{box.label}"']
        lines += [f"omega_m = {box.omega_m!r}", f"sigma8 = {box.sigma8!r}"]
        lines += [f'family = "{draw.family}"']
        if draw.number_density is not None:
            lines.append(f"number_density = {draw.number_density!r}")
        lines += [f"{k} = {v!r}" for k, v in draw.params]
    return "\n".join(lines) + "\n"


def write_declaration(spec, path):
    """Write the declaration of ``spec`` to ``path`` atomically; returns the path."""
    from .._io import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        Path(tmp).write_text(declaration_text(spec))
    return path


def read_declaration(path=None):
    """(spec, declared hash, declared held-out rows) of a declaration (default: the shipped)."""
    if path is None:
        text = (resources.files("bullseye") / "data" / DECLARATION).read_text()
        where = DECLARATION
    else:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise BullseyeError(f"{path}: cannot read ({exc.strerror or exc})") from None
        where = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BullseyeError(f"{where}: not valid TOML ({exc})") from None
    if "design" not in data:
        raise BullseyeError(f"{where}: no [design] table")
    return spec_from_dict(data["design"]), data.get("design_hash"), data.get("held_out", [])


def check_declaration(path=None):
    """The spec of a declaration, after checking its hash and its held-out truths against a
    fresh regeneration (one-line error naming the first difference)."""
    spec, declared, rows = read_declaration(path)
    if declared != spec.hash():
        raise BullseyeError(
            f"design declaration: design_hash {str(declared)[:12]} is not the [design] "
            f"table's {spec.hash()[:12]} (the design changed after it was declared)"
        )
    fresh = held_out_boxes(spec)
    if len(rows) != len(fresh):
        raise BullseyeError(
            f"design declaration: {len(rows)} held-out boxes declared, the design makes "
            f"{len(fresh)}"
        )
    for row, box in zip(rows, fresh, strict=True):
        (draw,) = box.draws
        want = {"omega_m": box.omega_m, "sigma8": box.sigma8, **draw.parameters}
        if draw.number_density is not None:
            want["number_density"] = draw.number_density
        if row.get("family") != draw.family or any(
            not math.isclose(float(row.get(k, math.nan)), v, rel_tol=1e-12) for k, v in want.items()
        ):
            raise BullseyeError(
                f"design declaration: held-out box {box.label} differs from its regeneration"
            )
    return spec
