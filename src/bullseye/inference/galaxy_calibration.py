"""The galaxy calibration (0.9, issue 26): an emulator over independent boxes, as an object.

A :class:`Calibration` holds, for one tracer family,

- its data: the :class:`~.training.TrainingSet` rows (one per tracer draw of one box);
- its model: a PCA compression of the summaries (:mod:`bullseye.stats.compression`), a
  Gaussian process per compressed component (:mod:`bullseye.stats.gaussian_process`: an
  ARD kernel plus a random effect shared by a box's draws and a draw noise growing with
  1 / n_g, so that the box's noise is not taken for structure of the mean) over the
  family's parameters (omega_m,
  sigma8 and, for HOD galaxies, the five HOD parameters with velocity biases: 7
  dimensions; the Lagrangian tags' one threshold nu: 3), another for the effective bias
  b = P_tm / P_mm, and the noise: box effect plus draw noise A + B / n_g
  (:mod:`bullseye.stats.box_noise`), estimated from leave-box-out residuals;
- its setup, and the check that data share it (:meth:`Calibration.check`);
- its flat priors: the design's cosmology box and the family's tracer prior.

The likelihood of compressed data y at parameters theta, of a data set of volume V
(Mpc/h)^3, each box of the design having volume V0, is Gaussian with covariance

    C(theta, n_g) = diag(V_emu(theta)) + (C_box + A + B / n_g) / (h V / V0),

the emulator's own variance (which the data's volume does not shrink) plus the box's
noise, scaled by the volume factor V / V0 and by the Hartlap factor h of the box count
(the statistical part is a sample estimate from n_boxes boxes). n_g is observed (the
data's density is matched by subsampling), so it sets the noise, not the mean.

The file (HDF5, atomic): root attributes ``format`` (:data:`FORMAT`), ``format_version``
(:data:`FORMAT_VERSION`), ``bullseye_version``, ``created_utc``; groups ``setup``,
``prior``, ``training``, ``compression``, ``emulator/<component>`` (hyperparameters; the
GPs are rebuilt from the training rows bit for bit), ``bias_emulator``, ``noise``,
``leave_box_out``. Today's (0.8) calibration files are refused in one line.
"""

import json
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import h5py
import numpy as np
from threadpoolctl import threadpool_limits

from .._errors import BullseyeError
from .._io import atomic_path, attribute_value, open_readable_hdf5
from .._version import __version__
from ..stats.box_noise import (
    BoxNoise,
    VaryingNoise,
    fit_box_noise,
    fit_total_noise,
    fit_varying_noise,
    hartlap_factor,
)
from ..stats.compression import Compression, fit_pca
from ..stats.gaussian_process import GaussianProcess, fit_gaussian_process, leave_groups_out
from . import training as training_module
from .training import COSMOLOGY_PRIOR, FAMILIES

FORMAT = "bullseye-galaxy-calibration"
FORMAT_VERSION = 2
#: Versions this code reads: v1 (0.9.0) has a white-noise kernel, which v2 reads as a
#: group effect and shot noise of 0 (the same GP).
READABLE_VERSIONS = (1, 2)
#: The 0.8 calibration's format, refused with what changed.
OLD_FORMAT = "bullseye-calibration"


@dataclass(frozen=True)
class CalibrationSetup:
    """What the data must share with the design.

    Attributes
    ----------
    family : str
        Tracer family (``hod`` or ``lagrangian``).
    slicing_rule : str
        The rule that sets the slicing from n_g (its name, not its values: the data's
        slicing follows the same rule at the data's own n_g).
    density_range : tuple of float
        (lowest, highest) tracers per (Mpc/h)^3 of the design.
    box_volume : float
        Volume of one design box, (Mpc/h)^3.
    spectrum : str
        The linear spectrum's shape (e.g. ``camb-planck2018``, ``bbks-0.225``).
    """

    family: str
    slicing_rule: str
    density_range: tuple
    box_volume: float
    spectrum: str

    def check(self, family, slicing_rule, number_density, spectrum=None):
        """Raise :class:`BullseyeError` (one line) when data do not share this setup."""
        if family != self.family:
            raise BullseyeError(
                f"setup: the data's tracers are {family!r}, the calibration's {self.family!r}"
            )
        if slicing_rule != self.slicing_rule:
            raise BullseyeError(
                f"setup: the data's slicing rule {slicing_rule!r} is not the calibration's "
                f"{self.slicing_rule!r}"
            )
        if spectrum is not None and spectrum != self.spectrum:
            raise BullseyeError(
                f"setup: the data's spectrum {spectrum!r} is not the calibration's "
                f"{self.spectrum!r}"
            )
        lo, hi = self.density_range
        n_g = np.atleast_1d(np.asarray(number_density, dtype=np.float64))
        if not np.all(np.isfinite(n_g)) or np.any(n_g < lo) or np.any(n_g > hi):
            raise BullseyeError(
                f"setup: n_g = {n_g.min():.3g}..{n_g.max():.3g} (h/Mpc)^3 lies outside the "
                f"calibrated range {lo:.3g}..{hi:.3g}"
            )


@dataclass(frozen=True)
class Calibration:
    """The galaxy calibration of one tracer family (module docstring).

    Attributes
    ----------
    setup : CalibrationSetup
    training : TrainingSet
        The family's rows of the design.
    compression : Compression
    emulators : tuple of GaussianProcess
        One per compressed component, over the unit-cube parameters.
    bias_emulator : GaussianProcess
        b_eff (P_tm / P_mm, dimensionless) over the same inputs.
    noise : BoxNoise
        The box effect and the draw noise, constant over the prior (their split; what
        format v1 files use in the likelihood).
    parameter_names : tuple of str
        The inputs: omega_m, sigma8, the family's tracer parameters.
    prior : dict
        Flat prior bounds of each parameter (its units).
    leave_box_out : dict
        ``residual`` (n, k), ``variance`` (n, k) of the leave-box-out GP.
    observed_density : bool
        Whether the emulators take log10 n_g as a last input, observed (the data's own
        n_g), not sampled; unit-scaled over ``setup.density_range``.
    noise_model : VaryingNoise, optional
        The noise of one draw of one box over the emulators' inputs: what the likelihood
        uses (None in format v1 files: ``noise`` then).
    """

    setup: CalibrationSetup
    training: object
    compression: Compression
    emulators: tuple
    bias_emulator: GaussianProcess
    noise: BoxNoise
    parameter_names: tuple
    prior: dict
    leave_box_out: dict = field(default_factory=dict)
    observed_density: bool = False
    noise_model: VaryingNoise | None = None

    @property
    def bounds(self):
        """(D, 2) prior bounds in the order of ``parameter_names``."""
        return np.array([self.prior[n] for n in self.parameter_names], dtype=np.float64)

    def to_unit(self, theta):
        """Parameters (..., D) in the unit cube of the prior."""
        b = self.bounds
        return (np.asarray(theta) - b[:, 0]) / (b[:, 1] - b[:, 0])

    def from_unit(self, unit):
        """Parameters (..., D) from unit-cube coordinates."""
        b = self.bounds
        return b[:, 0] + np.asarray(unit) * (b[:, 1] - b[:, 0])

    def check(self, family, slicing_rule, number_density, spectrum=None):
        """The setup check (:meth:`CalibrationSetup.check`)."""
        self.setup.check(family, slicing_rule, number_density, spectrum)

    def inputs(self, unit, number_density=None):
        """The emulators' inputs (..., D [+ 1]): unit-cube parameters, and the unit-scaled
        log10 n_g where the density is an observed input (``number_density`` in tracers
        per (Mpc/h)^3, of shape ``unit.shape[:-1]`` or a prefix of it)."""
        if not self.observed_density:
            return np.asarray(unit, dtype=np.float64)
        return with_density(unit, number_density, self.setup.density_range)

    def predict(self, unit, number_density=None):
        """Emulated mean (..., k) and its variance (..., k) at unit-cube parameters (and
        the data's n_g, tracers per (Mpc/h)^3, where it is an input)."""
        x = self.inputs(unit, number_density)
        flat = np.reshape(x, (-1, x.shape[-1]))
        parts = [gp.predict(flat) for gp in self.emulators]
        shape = (*np.shape(unit)[:-1], len(parts))
        return (
            np.column_stack([p[0] for p in parts]).reshape(shape),
            np.column_stack([p[1] for p in parts]).reshape(shape),
        )

    def noise_covariance(self, unit, number_density=None):
        """(..., k, k) noise covariance of one draw of one box at unit-cube parameters
        (..., D) and the data's n_g (tracers per (Mpc/h)^3), the components' units^2."""
        if self.noise_model is None:  # format v1: constant over the parameters
            n_g = self.training.number_density.mean() if number_density is None else number_density
            n_g = np.asarray(n_g, dtype=np.float64)
            stat = self.noise.box + self.noise.draw(n_g)  # n_g.shape + (k, k)
            stat = stat.reshape(n_g.shape + (1,) * (np.ndim(unit) - 1 - n_g.ndim) + stat.shape[-2:])
            return np.broadcast_to(stat, (*np.shape(unit)[:-1], *stat.shape[-2:]))
        return self.noise_model.covariance(self.inputs(unit, number_density))

    def statistical_covariance(self, unit, number_density, volume_factor):
        """(N, W, k, k) noise covariance of N data sets at (N, W, D) unit-cube parameters,
        over each set's volume factor, Hartlap-inflated."""
        k = len(self.emulators)
        h = hartlap_factor(self.noise.n_boxes, k)
        stat = self.noise_covariance(unit, number_density)
        factor = np.asarray(volume_factor, dtype=np.float64)
        factor = factor.reshape(factor.shape + (1,) * (stat.ndim - factor.ndim))
        return stat / (h * factor)

    def log_likelihood(self, unit, data, number_density, volume_factor):
        """Gaussian log likelihood of N data sets at (N, W, D) unit-cube parameters.

        Parameters
        ----------
        unit : array, (N, W, D)
        data : array, (N, k)
            Compressed summaries of each data set.
        number_density : array, (N,)
            Tracers per (Mpc/h)^3 of each data set.
        volume_factor : array, (N,)
            Each data set's volume over one design box's (dimensionless).

        Returns
        -------
        ndarray, (N, W)
        """
        unit = np.asarray(unit, dtype=np.float64)
        n_sets, walkers = unit.shape[:2]
        each = np.repeat(np.arange(n_sets), walkers)
        value = self._log_likelihood_of(
            unit.reshape(n_sets * walkers, -1), each, data, number_density, volume_factor
        )
        return value.reshape(n_sets, walkers)

    def _log_likelihood_of(self, unit, each, data, number_density, volume_factor):
        """The log likelihood at P points (P, D), point p of data set ``each[p]`` (the
        rest as :meth:`log_likelihood` takes them, one per data set)."""
        n_sets = len(data)
        density = np.broadcast_to(np.asarray(number_density, dtype=np.float64), n_sets)
        volume = np.broadcast_to(np.asarray(volume_factor, dtype=np.float64), n_sets)
        mean, variance = self.predict(unit, density[each])
        cov = self.statistical_covariance(unit, density[each], volume[each])
        diagonal = np.einsum("pii->pi", cov)
        diagonal += variance  # the emulator's own error, beside the data's noise
        lower = np.linalg.cholesky(cov)
        r = np.asarray(data, dtype=np.float64)[each] - mean
        white = np.linalg.solve(lower, r[..., None])[..., 0]
        log_det = np.sum(np.log(np.diagonal(lower, axis1=-2, axis2=-1)), axis=-1)
        return -0.5 * np.sum(white**2, axis=-1) - log_det

    def log_posterior(self, unit, data, number_density, volume_factor):
        """Log posterior under the flat priors (-inf outside the unit cube), of N data sets
        at (N, W, D) unit-cube parameters (the arguments of :meth:`log_likelihood`).

        The likelihood is evaluated at the points inside the cube only (a sampler's
        Gaussian proposal puts a fifth to half of its draws outside near a prior edge)."""
        unit = np.asarray(unit, dtype=np.float64)
        inside = np.all((unit >= 0.0) & (unit <= 1.0), axis=-1)
        out = np.full(inside.shape, -np.inf)
        if np.any(inside):
            each = np.nonzero(inside)[0]  # the data set of each point inside
            out[inside] = self._log_likelihood_of(
                unit[inside], each, data, number_density, volume_factor
            )
        return out

    def effective_bias(self, unit, number_density=None):
        """Emulated b_eff = P_tm / P_mm (dimensionless) at unit-cube parameters (and n_g)."""
        x = self.inputs(unit, number_density)
        flat = np.reshape(x, (-1, x.shape[-1]))
        return self.bias_emulator.predict(flat)[0].reshape(np.shape(unit)[:-1])

    def draw_data(self, theta, number_density, volume_factor, seed):
        """Compressed data drawn from the calibration's own model at (N, D) parameters.

        Data set i uses the random stream ``(seed, i)``: its draw does not depend on the
        others. The emulator's error is drawn too (it is part of the model's covariance).
        """
        unit = self.to_unit(np.atleast_2d(theta))
        mean, variance = self.predict(unit, number_density)
        cov = self.statistical_covariance(unit, number_density, volume_factor)
        cov = cov + variance[..., None] * np.eye(variance.shape[-1])
        out = np.empty_like(mean)
        for i in range(len(mean)):
            rng = np.random.default_rng([seed, i])
            out[i] = rng.multivariate_normal(mean[i], cov[i], method="cholesky")
        return out


def with_density(unit, number_density, density_range):
    """Unit-cube inputs (..., D) with the unit-scaled log10 n_g appended, (..., D + 1).

    ``number_density`` (tracers per (Mpc/h)^3) has the shape ``unit.shape[:-1]`` or a
    prefix of it (one n_g per data set, shared by its walkers); ``density_range`` maps
    to [0, 1] in log10 n_g.
    """
    unit = np.asarray(unit, dtype=np.float64)
    if number_density is None:
        raise BullseyeError("calibration: this emulator needs the data's n_g")
    lo, hi = np.log10(density_range)
    n = np.asarray(number_density, dtype=np.float64)
    n = n.reshape(n.shape + (1,) * (unit.ndim - 1 - n.ndim))
    u = np.broadcast_to((np.log10(n) - lo) / (hi - lo), unit.shape[:-1])
    return np.concatenate([unit, u[..., None]], axis=-1)


def _training_inputs(rows, names, prior, setup, observed_density):
    """The emulators' inputs of the training rows: unit-cube parameters (and n_g)."""
    b = np.array([prior[n] for n in names])
    unit = (rows.parameters(names[2:]) - b[:, 0]) / (b[:, 1] - b[:, 0])
    if not observed_density:
        return unit
    return with_density(unit, rows.number_density, setup.density_range)


def shot_weights(number_density):
    """The rows' shot weights q = (1 / n_g) / mean(1 / n_g) (dimensionless; n_g in tracers
    per (Mpc/h)^3): the GP's draw noise is noise + shot_noise * q."""
    s = 1.0 / np.asarray(number_density, dtype=np.float64)
    return s / np.mean(s)


def build_calibration(training, setup, family, seed, max_components=10, compression=None):
    """Fit the calibration of ``setup.family`` on a training set.

    Parameters
    ----------
    training : TrainingSet
    setup : CalibrationSetup
    family : TracerFamily
        The family's sampled parameters, their flat priors, and whether n_g is an
        observed input (:class:`~.training.TracerFamily`).
    seed : int
        Seeds the GP optimiser (every other step is deterministic).
    max_components : int
        At most this many compressed components.
    compression : Compression, optional
        A compression fitted already (e.g. block by block); default the PCA of the rows.

    Returns
    -------
    Calibration
    """
    rows = training.rows(np.asarray(training.family) == setup.family)
    if len(rows.box) == 0:
        raise BullseyeError(f"calibration: the training set has no {setup.family!r} rows")
    if family.name != setup.family:
        raise BullseyeError(f"calibration: family {family.name!r} with a {setup.family!r} setup")
    names = ("omega_m", "sigma8", *family.parameters)
    prior = {**COSMOLOGY_PRIOR, **family.prior}
    unit = _training_inputs(rows, names, prior, setup, family.observed_density)
    if compression is None:
        compression = fit_pca(rows.values, max_components=max_components)
    y = compression.apply(rows.values)
    groups, shot = rows.box, shot_weights(rows.number_density)
    emulators = tuple(
        fit_gaussian_process(unit, y[:, j], seed, groups=groups, shot=shot)
        for j in range(y.shape[1])
    )
    with threadpool_limits(1):
        out = [leave_groups_out(gp, rows.box) for gp in emulators]
    residual = y - np.column_stack([o[0] for o in out])
    variance = np.column_stack([o[1] for o in out])
    single = len(np.unique(rows.box)) == len(rows.box)
    fit = fit_total_noise if single else fit_box_noise
    noise = fit(residual, rows.box, rows.number_density, variance)
    noise_model = fit_varying_noise(residual, unit, variance, rows.box)
    return Calibration(
        setup=setup,
        training=rows,
        compression=compression,
        emulators=emulators,
        bias_emulator=fit_gaussian_process(unit, rows.b_eff, seed, groups=groups, shot=shot),
        noise=noise,
        parameter_names=names,
        prior=prior,
        leave_box_out={"residual": residual, "variance": variance},
        observed_density=family.observed_density,
        noise_model=noise_model,
    )


def leave_box_out_z(calibration):
    """(n, k) leave-box-out residuals over their predicted sigma (one design box).

    The predicted variance of a left-out draw is the leave-box-out GP's own variance plus
    the box effect and the draw noise at the draw's n_g: unit variance if the error the
    likelihood uses is honest.
    """
    lbo = calibration.leave_box_out
    rows = calibration.training
    unit = calibration.to_unit(rows.parameters(calibration.parameter_names[2:]))
    total = calibration.noise_covariance(unit, rows.number_density)
    sigma2 = lbo["variance"] + np.diagonal(total, axis1=-2, axis2=-1)
    return lbo["residual"] / np.sqrt(sigma2)


# ------------------------------------------------------------------------------ the file


#: A process's scalar hyperparameters in the file; format v1 has the first four only (a
#: white-noise kernel: group_variance and shot_noise 0).
PROCESS_ATTRIBUTES = ("center", "scale", "amplitude", "noise", "group_variance", "shot_noise")


def _write_process(group, gp):
    for key in PROCESS_ATTRIBUTES:
        group.attrs[key] = float(getattr(gp, key))
    group.attrs["units"] = (
        "center, scale: the component's units; amplitude, noise, group_variance (the box's "
        "random effect), shot_noise (times q = (1/n_g) / mean(1/n_g) of the training rows): "
        "scale^2"
    )
    group.create_dataset("lengths", data=gp.lengths).attrs["units"] = "unit-cube lengths"
    group.create_dataset("slope", data=gp.slope).attrs["units"] = "units per unit-cube length"


def _read_process(group, x, y, groups, shot):
    attrs = {k: float(group.attrs.get(k, 0.0)) for k in PROCESS_ATTRIBUTES}
    arrays = {k: group[k][()] for k in ("lengths", "slope")}
    grouped = attrs["group_variance"] > 0.0
    weighted = attrs["shot_noise"] > 0.0
    return GaussianProcess(
        x,
        y,
        **arrays,
        **attrs,
        groups=groups if grouped else None,
        shot=shot if weighted else None,
    )


def write_calibration_group(group, calibration):
    """Write ``calibration`` into an open HDF5 group (the module docstring's layout)."""
    c, f = calibration, group
    setup = f.create_group("setup")
    setup.attrs["json"] = json.dumps(c.setup.__dict__, sort_keys=True)
    setup.attrs["density_range_units"] = "tracers per (Mpc/h)^3"
    setup.attrs["box_volume_units"] = "(Mpc/h)^3"
    f.create_group("prior").attrs["json"] = json.dumps(c.prior, sort_keys=True)
    f["prior"].attrs["parameter_names"] = list(c.parameter_names)
    f["prior"].attrs["observed_density"] = bool(c.observed_density)
    training_module.write_columns(f.create_group("training"), c.training)
    group = f.create_group("compression")
    for key, value in c.compression.to_arrays().items():
        group.create_dataset(key, data=value, fletcher32=True)
    group.attrs["units"] = "center, scale: the summaries' units; the rest dimensionless"
    for j, gp in enumerate(c.emulators):
        _write_process(f.create_group(f"emulator/{j}"), gp)
    _write_process(f.create_group("bias_emulator"), c.bias_emulator)
    group = f.create_group("noise")
    for key, value in c.noise.to_arrays().items():
        group.create_dataset(key, data=value)
    group.attrs["units"] = "components^2; shot: components^2 tracers per (Mpc/h)^3"
    group = f.create_group("noise_model")
    for key, value in c.noise_model.to_arrays().items():
        group.create_dataset(key, data=value)
    group.attrs["units"] = (
        "coefficients: log(components^2) intercept and per unit-cube input; correlation: "
        "dimensionless"
    )
    group = f.create_group("leave_box_out")
    for key, value in c.leave_box_out.items():
        group.create_dataset(key, data=value, fletcher32=True)


def write_format_attributes(f):
    """The root attributes of a calibration file (format, versions, time)."""
    f.attrs["format"] = FORMAT
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["bullseye_version"] = __version__
    f.attrs["created_utc"] = datetime.now(UTC).isoformat(timespec="seconds")


def write_calibration(path, calibration):
    """Write ``calibration`` to ``path`` (HDF5, atomically; the module docstring's format)."""
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        write_format_attributes(f)
        write_calibration_group(f, calibration)
    return path


def refuse_other_formats(path, f):
    """Raise a one-line error unless ``f`` is a galaxy calibration of this format version."""
    kind = attribute_value(f.attrs.get("format", ""))
    version = attribute_value(f.attrs.get("format_version", 0))
    if kind == OLD_FORMAT:
        raise BullseyeError(
            f"{path}: a 0.8 calibration (common-seed grid of Lagrangian-tag nodes); 0.9 "
            f"estimates galaxies with a {FORMAT} v{FORMAT_VERSION} file (independent boxes, "
            "tracer draws, GP emulator, box-effect covariance): use the shipped one, "
            "recalibrate (bullseye design calibrate), or estimate with this file as 0.8 did "
            "(bullseye estimate --legacy)"
        )
    if kind != FORMAT:
        raise BullseyeError(f"{path}: not a bullseye galaxy calibration")
    if version not in READABLE_VERSIONS:
        raise BullseyeError(
            f"{path}: galaxy calibration format v{version}; this bullseye reads "
            + " and ".join(f"v{v}" for v in READABLE_VERSIONS)
        )


def read_calibration_group(f):
    """The :class:`Calibration` stored in an open HDF5 group."""
    setup = json.loads(attribute_value(f["setup"].attrs["json"]))
    setup = CalibrationSetup(**{**setup, "density_range": tuple(setup["density_range"])})
    if setup.family not in FAMILIES:
        raise BullseyeError(f"{f.file.filename}: unknown tracer family {setup.family!r}")
    prior = {k: tuple(v) for k, v in json.loads(attribute_value(f["prior"].attrs["json"])).items()}
    names = tuple(str(attribute_value(n)) for n in f["prior"].attrs["parameter_names"])
    observed = bool(f["prior"].attrs.get("observed_density", False))
    rows = training_module.read_columns(f["training"])
    compression = Compression(**{k: v[()] for k, v in f["compression"].items()})
    unit = _training_inputs(rows, names, prior, setup, observed)
    y = compression.apply(rows.values)
    groups, shot = rows.box, shot_weights(rows.number_density)
    emulators = tuple(
        _read_process(f[f"emulator/{j}"], unit, y[:, j], groups, shot) for j in range(y.shape[1])
    )
    arrays = {k: v[()] for k, v in f["noise"].items()}
    noise = BoxNoise(arrays["box"], arrays["floor"], arrays["shot"], int(arrays["n_boxes"]))
    noise_model = None
    if "noise_model" in f:
        a = {k: v[()] for k, v in f["noise_model"].items()}
        noise_model = VaryingNoise(a["coefficients"], a["correlation"], int(a["n_boxes"]))
    return Calibration(
        setup=setup,
        training=rows,
        compression=compression,
        emulators=emulators,
        bias_emulator=_read_process(f["bias_emulator"], unit, rows.b_eff, groups, shot),
        noise=noise,
        parameter_names=names,
        prior=prior,
        leave_box_out={k: v[()] for k, v in f["leave_box_out"].items()},
        observed_density=observed,
        noise_model=noise_model,
    )


def open_calibration_file(path):
    """An open h5py File of a galaxy calibration (one-line errors for other files)."""
    f = open_readable_hdf5(path)
    try:
        refuse_other_formats(path, f)
    except BullseyeError:
        f.close()
        raise
    return f


def read_calibration(path):
    """The :class:`Calibration` of a file of :func:`write_calibration`."""
    with open_calibration_file(path) as f:
        return read_calibration_group(f)
