"""The galaxy calibration as shipped: one :class:`~.galaxy_calibration.Calibration` per tracer
family and statistic set, fitted on the design's training rows (issue 26).

The design (:mod:`.design`) gives every box the matter itself and four tracer draws (HOD
galaxies, Lagrangian tags at galaxy densities, every tag); :func:`build_bundle` fits each
family (:func:`.design.design_families`) on the components of each statistic set of
:data:`STATISTIC_SETS`:

- ``paths``: the void and structure path ratios at the design's filling factors;
- ``delta_phi``: the spanning filling factors' difference;
- ``bullseye``: both (the Bull's Eye set);
- ``multipoles``: P0 and P2 in the design's k bands, the comparator; the tracers' bias is
  a parameter of the tracer model (the HOD, nu), so it is marginalised with it;
- ``joint``: the Bull's Eye set and the multipoles set, each compressed on its own
  (:func:`bullseye.stats.compression.fit_block_pca`: 6 and 4 components), so the joint
  set holds what each alone has.

The file (HDF5, atomic): the root attributes of :mod:`.galaxy_calibration` (its format and
version), ``design`` (the design spec, JSON), ``design_hash``, ``names`` (the summary
components), ``precision`` (JSON: the precision table and its answer, once made); one
group ``<family>/<set>`` per calibration, in that module's layout.
"""

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import h5py
import numpy as np
from threadpoolctl import threadpool_limits

from .._errors import BullseyeError
from .._io import atomic_path, attribute_value
from ..fields.slicing_rule import rule_name
from ..stats.compression import fit_block_pca
from .design import design_families, spectrum_label
from .galaxy_calibration import (
    CalibrationSetup,
    build_calibration,
    open_calibration_file,
    read_calibration_group,
    write_calibration_group,
    write_format_attributes,
)
from .statistic_sets import (  # noqa: F401  (re-exported: the names the bundle's users know)
    BLOCKS,
    SET_DESCRIPTIONS,
    STATISTIC_SETS,
    component_kind,
    set_columns,
)

#: Relative slack of a family's calibrated n_g range about its rows' extremes.
DENSITY_SLACK = 1e-6


def select_components(training, columns):
    """The training set with only the summary components ``columns``."""
    return replace(
        training,
        values=np.asarray(training.values)[:, columns],
        names=tuple(training.names[i] for i in columns),
        units=tuple(training.units[i] for i in columns),
    )


def block_compression(part, statistic_set):
    """The block-by-block compression of a set of :data:`BLOCKS` (None for the others)."""
    if statistic_set not in BLOCKS:
        return None
    blocks = [set_columns(part.names, name) for name, _ in BLOCKS[statistic_set]]
    return fit_block_pca(part.values, blocks, [m for _, m in BLOCKS[statistic_set]])


@dataclass(frozen=True)
class CalibrationBundle:
    """The calibrations of every (family, statistic set) of one design.

    Attributes
    ----------
    calibrations : dict of (str, str) to Calibration
    design : dict
        The design spec (:meth:`.design.DesignSpec.to_dict`).
    design_hash : str
    names : tuple of str
        The full summary vector's components, in order (each set's are a subset).
    precision : dict
        ``rows`` of :func:`.precision.precision_rows` and the ``answer`` in words, once
        tabulated (``bullseye design precision``); empty before.
    """

    calibrations: dict
    design: dict
    design_hash: str
    names: tuple
    precision: dict = field(default_factory=dict)

    def get(self, family, statistic_set):
        """The calibration of ``family`` and ``statistic_set`` (one-line error if absent)."""
        key = (family, statistic_set)
        if key not in self.calibrations:
            have = ", ".join(f"{f}/{s}" for f, s in sorted(self.calibrations))
            raise BullseyeError(f"calibration: no {family}/{statistic_set} (it has {have})")
        return self.calibrations[key]

    def values_of(self, statistic_set, values):
        """The components of ``statistic_set`` of full summary vectors (..., len(names))."""
        return np.asarray(values)[..., set_columns(self.names, statistic_set)]


def family_setup(rows, spec, family):
    """The :class:`~.galaxy_calibration.CalibrationSetup` of one family's rows."""
    n = np.asarray(rows.number_density, dtype=np.float64)
    lo, hi = float(n.min()) * (1 - DENSITY_SLACK), float(n.max()) * (1 + DENSITY_SLACK)
    spectrum = spectrum_label(spec.spectrum)
    return CalibrationSetup(family, rule_name(), (lo, hi), spec.box_size**3, spectrum)


def build_bundle(training, spec, seed, families=None, sets=None, max_components=10):
    """Fit every (family, statistic set) calibration of a design's training set.

    Parameters
    ----------
    training : TrainingSet
        Rows of :func:`.design_run.training_columns` (every family, every component).
    spec : DesignSpec
    seed : int
        Seeds the GP optimisers.
    families, sets : sequence of str, optional
        Default: every family with rows, every set of :data:`STATISTIC_SETS`.

    Returns
    -------
    CalibrationBundle
    """
    definitions = design_families(spec)
    present = [f for f in definitions if np.any(np.asarray(training.family) == f)]
    families = present if families is None else list(families)
    sets = list(STATISTIC_SETS) if sets is None else list(sets)
    calibrations = {}
    for family in families:
        rows = training.rows(np.asarray(training.family) == family)
        if len(rows.box) == 0:
            raise BullseyeError(f"calibration: the training set has no {family!r} rows")
        setup = family_setup(rows, spec, family)
        for name in sets:
            part = select_components(rows, set_columns(rows.names, name))
            k = min(max_components, len(part.names))
            calibrations[(family, name)] = build_calibration(
                part, setup, definitions[family], seed, k, block_compression(part, name)
            )
    return CalibrationBundle(calibrations, spec.to_dict(), spec.hash(), tuple(training.names))


def write_bundle(path, bundle):
    """Write ``bundle`` to ``path`` (HDF5, atomically; the module docstring's layout)."""
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        write_format_attributes(f)
        f.attrs["design"] = json.dumps(bundle.design, sort_keys=True)
        f.attrs["design_hash"] = bundle.design_hash
        f.attrs["names"] = list(bundle.names)
        f.attrs["precision"] = json.dumps(bundle.precision, sort_keys=True)
        for (family, name), cal in sorted(bundle.calibrations.items()):
            write_calibration_group(f.create_group(f"{family}/{name}"), cal)
    return path


def _open_bundle(path):
    """The open file of a bundle (one-line errors for anything else)."""
    f = open_calibration_file(path)
    if "design_hash" not in f.attrs:
        f.close()
        raise BullseyeError(f"{path}: a single calibration, not a bundle of the design")
    return f


def _bundle_of(f, calibrations):
    return CalibrationBundle(
        calibrations,
        json.loads(attribute_value(f.attrs["design"])),
        str(attribute_value(f.attrs["design_hash"])),
        tuple(str(attribute_value(n)) for n in f.attrs["names"]),
        json.loads(attribute_value(f.attrs.get("precision", "{}"))),
    )


def read_bundle(path, families=None, sets=None):
    """The :class:`CalibrationBundle` of a file of :func:`write_bundle`; with ``families``
    or ``sets``, only those calibrations (each one's GPs are rebuilt on reading)."""
    # one BLAS thread: each GP's rebuild is a Cholesky of a few hundred rows, which
    # OpenBLAS's threads on a shared machine slow tenfold (0.11 s against 2.6 s at load 3)
    with _open_bundle(path) as f, threadpool_limits(1):
        calibrations = {
            (family, name): read_calibration_group(f[family][name])
            for family in f
            for name in f[family]
            if (families is None or family in families) and (sets is None or name in sets)
        }
        return _bundle_of(f, calibrations)


def read_bundle_header(path):
    """The bundle's design, hash, component names and precision table, with no
    calibration (:attr:`CalibrationBundle.calibrations` empty): what the report and the
    spectrum lookup need, without rebuilding a GP."""
    with _open_bundle(path) as f:
        return _bundle_of(f, {})
