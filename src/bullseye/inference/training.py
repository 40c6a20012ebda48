"""The galaxy calibration's training data: one row per tracer draw of one box (issue 26).

A box is one simulation with its own seed at one (Omega_m, sigma8); each box gets several
tracer draws (HOD galaxies, or Lagrangian tags) from the tracer prior. The draws of a box
share its density field, so their summaries share a box-level fluctuation: the rows carry
the box id so that the emulator's error is tested by leaving out boxes, and the likelihood
models that shared fluctuation (:mod:`.galaxy_covariance`).

The file (HDF5, written atomically): root attributes ``format`` (:data:`FORMAT`),
``format_version``, ``bullseye_version``, ``created_utc``, ``provenance`` (JSON); one dataset
per column, each with ``units`` and fletcher32 checksums; ``tracer_names``, ``names`` and
``units`` as attributes of ``tracer_params`` and ``values``.

:func:`synthetic_training_set` makes a training set with a known answer for the tests: a
smooth mean of the parameters, a box-level random effect and per-draw noise whose variance
grows with the shot noise 1/n_g.
"""

import functools
import json
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import h5py
import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path, attribute_value, open_readable_hdf5
from .._version import __version__
from ..sim.cosmology import growth_rates_today

FORMAT = "bullseye-training-set"
FORMAT_VERSION = 1
#: Tracer families: HOD galaxies, Lagrangian tags subsampled to a galaxy density, every
#: Lagrangian tag (the dense setting of the default ``bullseye run``), and the matter itself.
FAMILIES = ("hod", "lagrangian", "dense", "matter")


@dataclass(frozen=True)
class TracerFamily:
    """The inputs of one tracer family's emulator.

    Attributes
    ----------
    name : str
        One of :data:`FAMILIES`.
    parameters : tuple of str
        The family's tracer parameters (``tracer_params`` column names), sampled with
        omega_m and sigma8 under flat priors.
    prior : dict
        (lo, hi) of each parameter, in its units.
    observed_density : bool
        Whether log10 n_g is an input too: observed, so fixed at the data's value, never
        sampled (the design's n_g moves the tracers' mass threshold, hence the mean).
    """

    name: str
    parameters: tuple
    prior: dict
    observed_density: bool = False


#: Tracer parameters of the synthetic sets the machinery is tested on, in the column order
#: of their ``tracer_params`` (the declared design's draws have their own columns and
#: families, :func:`bullseye.inference.design.design_families`): the HOD of Zheng et al.
#: (2007) with velocity biases (central alpha_c, satellite alpha_s; Guo et al. 2015), or
#: the Lagrangian tags' threshold nu (sigma of the linear density).
TRACER_NAMES = ("log_m1", "alpha", "sigma_log_m", "alpha_c", "alpha_s", "nu")
#: The flat tracer prior of each parameter (log_m1 in log10 Msun/h, the rest dimensionless).
TRACER_PRIOR = {
    "log_m1": (13.0, 14.0),
    "alpha": (0.7, 1.3),
    "sigma_log_m": (0.2, 0.6),
    "alpha_c": (0.0, 0.4),
    "alpha_s": (0.7, 1.3),
    "nu": (0.5, 2.0),
}
#: The synthetic sets' families (n_g enters their noise only).
SYNTHETIC_FAMILIES = {
    "hod": TracerFamily("hod", TRACER_NAMES[:5], {n: TRACER_PRIOR[n] for n in TRACER_NAMES[:5]}),
    "lagrangian": TracerFamily("lagrangian", ("nu",), {"nu": TRACER_PRIOR["nu"]}),
}
#: The flat cosmology prior of the design (issue 26).
COSMOLOGY_PRIOR = {"omega_m": (0.15, 1.0), "sigma8": (0.6, 1.1)}
#: The tracer densities of the design, (h/Mpc)^3.
DENSITY_RANGE = (2e-4, 1e-3)

COLUMN_UNITS = {
    "box": "box id (draws of one box share its density field)",
    "seed": "seed of the box's simulation",
    "omega_m": "dimensionless, a = 1",
    "sigma8": "linear rms of the mass in 8 Mpc/h top-hat spheres, a = 1",
    "family": "tracer family: hod, lagrangian, dense or matter",
    "tracer_params": "masses log10 Msun/h (offsets dex), else dimensionless; NaN: not its family",
    "number_density": "tracers per (Mpc/h)^3",
    "b_eff": "dimensionless: P_tm / P_mm of the draw's tracers",
}


@dataclass(frozen=True)
class TrainingSet:
    """Summaries of the design's tracer draws, one row per draw of one box.

    Attributes
    ----------
    box, seed : ndarray of int, (n,)
        Box id and its simulation's seed; draws of a box share one density field.
    omega_m, sigma8 : ndarray, (n,)
        Cosmology of the box (dimensionless; sigma8 of the linear mass at a = 1).
    family : ndarray of str, (n,)
        One of :data:`FAMILIES`.
    tracer_params : ndarray, (n, p)
        Tracer parameters (columns ``tracer_names``; NaN where a family lacks one).
    number_density : ndarray, (n,)
        Tracers per (Mpc/h)^3.
    b_eff : ndarray, (n,)
        Effective bias P_tm / P_mm of the draw (dimensionless).
    values : ndarray, (n, d)
        Summary vectors (components ``names`` in ``units``).
    tracer_names, names, units : tuple of str
    provenance : dict
        How the rows were made (JSON-able), stored with the file.
    """

    box: np.ndarray
    seed: np.ndarray
    omega_m: np.ndarray
    sigma8: np.ndarray
    family: np.ndarray
    tracer_params: np.ndarray
    number_density: np.ndarray
    b_eff: np.ndarray
    values: np.ndarray
    tracer_names: tuple = TRACER_NAMES
    names: tuple = ()
    units: tuple = ()
    provenance: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.box)
        shapes = {k: np.shape(getattr(self, k)) for k in COLUMN_UNITS}
        if any(s[0] != n for s in shapes.values()) or np.shape(self.values)[0] != n:
            raise BullseyeError(f"training set: columns of unequal length {shapes}")
        if np.shape(self.tracer_params)[1] != len(self.tracer_names):
            raise BullseyeError("training set: tracer_params and tracer_names differ in width")
        if np.shape(self.values)[1] != len(self.names) or len(self.units) != len(self.names):
            raise BullseyeError("training set: values, names and units differ in width")
        unknown = sorted(set(np.asarray(self.family).tolist()) - set(FAMILIES))
        if unknown:
            raise BullseyeError(f"training set: unknown tracer family {', '.join(unknown)}")

    def rows(self, mask):
        """The training set of the rows where ``mask`` is true."""
        columns = {k: np.asarray(getattr(self, k))[mask] for k in (*COLUMN_UNITS, "values")}
        return TrainingSet(
            **columns,
            tracer_names=self.tracer_names,
            names=self.names,
            units=self.units,
            provenance=self.provenance,
        )

    def parameters(self, names):
        """(n, 2 + len(names)) inputs: omega_m, sigma8 and the tracer parameters ``names``."""
        columns = [self.tracer_names.index(n) for n in names]
        return np.column_stack([self.omega_m, self.sigma8, self.tracer_params[:, columns]])


def write_columns(group, training):
    """Write ``training``'s columns into an HDF5 group (fletcher32 on every dataset)."""
    group.attrs["provenance"] = json.dumps(training.provenance, sort_keys=True)
    for key, unit in COLUMN_UNITS.items():
        data = np.asarray(getattr(training, key))
        data = data.astype("S") if key == "family" else data
        group.create_dataset(key, data=data, fletcher32=True).attrs["units"] = unit
    group["tracer_params"].attrs["tracer_names"] = list(training.tracer_names)
    values = group.create_dataset("values", data=training.values, fletcher32=True)
    values.attrs["names"] = list(training.names)
    values.attrs["units"] = list(training.units)


def read_columns(group):
    """The :class:`TrainingSet` of a group of :func:`write_columns`."""
    columns = {k: group[k][()] for k in COLUMN_UNITS}
    columns["family"] = columns["family"].astype(str)

    def strings(values):
        return tuple(str(attribute_value(v)) for v in values)

    return TrainingSet(
        **columns,
        values=group["values"][()],
        tracer_names=strings(group["tracer_params"].attrs["tracer_names"]),
        names=strings(group["values"].attrs["names"]),
        units=strings(group["values"].attrs["units"]),
        provenance=json.loads(attribute_value(group.attrs["provenance"])),
    )


def write_training_set(path, training):
    """Write ``training`` to ``path`` (HDF5, atomically; the format of the module docstring)."""
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["bullseye_version"] = __version__
        f.attrs["created_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
        write_columns(f, training)
    return path


def read_training_set(path):
    """The :class:`TrainingSet` of a file of :func:`write_training_set`."""
    f = open_readable_hdf5(path)
    with f:
        if attribute_value(f.attrs.get("format", "")) != FORMAT:
            raise BullseyeError(f"{path}: not a bullseye training set")
        return read_columns(f)


# ------------------------------------------------------------------ the synthetic set


#: Summary components of the synthetic set and the noise model's constants: draw noise
#: variance (DRAW_FLOOR + SHOT / n_g) * NOISE^2, box effect variance BOX^2 * NOISE^2.
SYNTHETIC_D = 8
NOISE = 0.02
BOX = 0.8
DRAW_FLOOR = 0.3
SHOT = 2e-4


#: Omega_m nodes of the growth-rate table: 4001 uniform in ln Omega_m over [0.01, 1] (f is
#: nearly a power of Omega_m, so linear interpolation in ln Omega_m is within 5e-8 of it).
GROWTH_NODES = np.exp(np.linspace(np.log(0.01), 0.0, 4001))
GROWTH_NODES[-1] = 1.0


@functools.cache
def _growth_table():
    """(ln Omega_m, f) at :data:`GROWTH_NODES`."""
    return np.log(GROWTH_NODES), growth_rates_today(GROWTH_NODES, 1.0 - GROWTH_NODES)


def flat_growth_rate(omega_m):
    """Linear growth rate f at a = 1 in a flat background (dimensionless), for any array.

    Heath's integral (:func:`bullseye.sim.cosmology.growth_rates_today`) at
    :data:`GROWTH_NODES`, interpolated linearly in ln Omega_m (error below 1e-7: the
    posterior evaluates f at every sample, where a quadrature per value would cost
    seconds); outside the nodes' range, the integral itself.
    """
    omega_m = np.asarray(omega_m, dtype=np.float64)
    f = np.asarray(np.interp(np.log(omega_m), *_growth_table()))
    outside = (omega_m < GROWTH_NODES[0]) | (omega_m > 1.0)
    if np.any(outside):
        f = np.array(f, copy=True)
        f[outside] = growth_rates_today(omega_m[outside], 1.0 - omega_m[outside])
    return f


def synthetic_bias(family, tracer_params):
    """The synthetic tracers' effective bias (dimensionless) from their parameters."""
    p = np.atleast_2d(tracer_params)
    if family == "hod":
        return 1.0 + 0.8 * (p[:, 0] - 13.0) + 0.3 * (p[:, 1] - 1.0) - 0.5 * (p[:, 2] - 0.4)
    return 1.0 + 0.4 * p[:, -1]


def synthetic_mean(family, parameters):
    """The synthetic set's noise-free summary vector, (n, SYNTHETIC_D), dimensionless.

    Smooth in every input (omega_m, sigma8 and the family's tracer parameters, the
    columns of :meth:`TrainingSet.parameters`): features f sigma8, b sigma8, f, b and the
    velocity biases, mixed by a fixed matrix so that every component sees several.
    """
    x = np.atleast_2d(parameters)
    f = flat_growth_rate(x[:, 0])
    b = synthetic_bias(family, x[:, 2:])
    v_c, v_s = (x[:, 5], x[:, 6]) if family == "hod" else (0.0 * f, 1.0 + 0.0 * f)
    sigma8 = x[:, 1]
    features = np.column_stack(
        [f * sigma8, b * sigma8, f, b, v_c * f, (v_s - 1.0) * f, (f * sigma8) ** 2]
    )
    mixing = np.random.default_rng(26).normal(0.0, 1.0, (features.shape[1], SYNTHETIC_D))
    return features @ mixing


def _draw_parameters(rng, family, n):
    names = SYNTHETIC_FAMILIES[family].parameters
    columns = np.full((n, len(TRACER_NAMES)), np.nan)
    for name in names:
        columns[:, TRACER_NAMES.index(name)] = rng.uniform(*TRACER_PRIOR[name], n)
    return columns


def synthetic_training_set(n_boxes, draws_per_box, seed, family="hod", first_box=0):
    """A training set with a known answer: the truth is :func:`synthetic_mean`.

    Each box has a cosmology from the flat prior and its own seed; its draws share a
    box-level random effect N(0, (BOX NOISE)^2) per component and carry independent draw
    noise N(0, (DRAW_FLOOR + SHOT / n_g) NOISE^2), n_g uniform in :data:`DENSITY_RANGE`
    (tracers per (Mpc/h)^3), so the noise follows shot noise.

    Parameters
    ----------
    n_boxes, draws_per_box : int
    seed : int
        Fixes every random number (box b uses the stream ``(seed, first_box + b)``).
    family : str
    first_box : int
        Id of the first box (held-out sets take new ids and new seeds).

    Returns
    -------
    TrainingSet
    """
    rows = []
    for box in range(first_box, first_box + n_boxes):
        rng = np.random.default_rng([seed, box])
        cosmology = [rng.uniform(*COSMOLOGY_PRIOR[k]) for k in ("omega_m", "sigma8")]
        effect = rng.normal(0.0, BOX * NOISE, SYNTHETIC_D)
        tracers = _draw_parameters(rng, family, draws_per_box)
        density = rng.uniform(*DENSITY_RANGE, draws_per_box)
        inputs = np.column_stack(
            [np.tile(cosmology, (draws_per_box, 1)), tracers[:, ~np.isnan(tracers[0])]]
        )
        scale = NOISE * np.sqrt(DRAW_FLOOR + SHOT / density)[:, None]
        noise = rng.normal(0.0, 1.0, (draws_per_box, SYNTHETIC_D)) * scale
        values = synthetic_mean(family, inputs) + effect + noise
        b_eff = synthetic_bias(family, inputs[:, 2:]) + rng.normal(0.0, 0.01, draws_per_box)
        rows.append((box, int(rng.integers(2**31)), cosmology, tracers, density, b_eff, values))
    m = draws_per_box
    return TrainingSet(
        box=np.repeat([r[0] for r in rows], m),
        seed=np.repeat([r[1] for r in rows], m),
        omega_m=np.repeat([r[2][0] for r in rows], m),
        sigma8=np.repeat([r[2][1] for r in rows], m),
        family=np.array([family] * (n_boxes * m)),
        tracer_params=np.concatenate([r[3] for r in rows]),
        number_density=np.concatenate([r[4] for r in rows]),
        b_eff=np.concatenate([r[5] for r in rows]),
        values=np.concatenate([r[6] for r in rows]),
        names=tuple(f"synthetic_{j}" for j in range(SYNTHETIC_D)),
        units=("dimensionless",) * SYNTHETIC_D,
        provenance={"synthetic": True, "seed": seed, "family": family, "first_box": first_box},
    )
