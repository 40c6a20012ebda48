"""bullseye: the Bull's Eye redshift-space distortion, measured end to end.

Reproduces Thomas, Melott, Feldman & Shandarin, "Quantifying the Bull's Eye
Effect" (arXiv:astro-ph/0305475): particle-mesh simulations, redshift-space
slices, path-length and percolation statistics, and the tests between them.

Units throughout: comoving Mpc/h, h/Mpc, peculiar km/s, a = 1 today.

The public names below are imported on first use (PEP 562 module ``__getattr__``):
``import bullseye`` and ``bullseye --help`` then load neither numba, scipy, h5py
nor matplotlib, while ``bullseye.simulate`` and ``from bullseye import simulate``
work as if every stage were imported here.
"""

import importlib

from ._errors import BullseyeError
from ._version import __version__

#: Each lazily exported name and the module (relative to this package) that defines it,
#: in the order of the data flow.
_EXPORTS = {
    # 1 simulation
    "Cosmology": ".sim.cosmology",
    "PAPER_HIGH": ".sim.cosmology",
    "PAPER_LOW": ".sim.cosmology",
    "InitialConditions": ".sim.ic",
    "initial_conditions": ".sim.ic",
    "linear_field": ".sim.ic",
    "SimulationConfig": ".sim.pm",
    "simulate": ".sim.pm",
    "Snapshot": ".sim.snapshot",
    # 2 snapshots
    "read_snapshot": ".snapshots.format",
    "write_snapshot": ".snapshots.format",
    "import_snapshot": ".snapshots.importers",
    "read_foreign": ".snapshots.importers",
    # 3 tracers
    "TracerSet": ".tracers.tracer_set",
    "make_tracers": ".tracers.registry",
    "read_tracers": ".tracers.tracer_file",
    "write_tracers": ".tracers.tracer_file",
    # 4 redshift space, bias, meshes, slices, multipoles
    "find_nu_for_bias": ".fields.bias",
    "measure_bias": ".fields.bias",
    "read_tags": ".fields.bias",
    "tag_particles": ".fields.bias",
    "write_tags": ".fields.bias",
    "density_contrast": ".fields.mesh",
    "snapshot_mesh": ".fields.mesh",
    "Multipoles": ".fields.multipoles",
    "kaiser_beta": ".fields.multipoles",
    "power_multipoles": ".fields.multipoles",
    "snapshot_multipoles": ".fields.multipoles",
    "write_multipoles": ".fields.multipoles",
    "redshift_space": ".fields.rsd",
    "redshift_space_radial": ".fields.rsd",
    "SliceSet": ".fields.slices",
    "correlation_length": ".fields.slices",
    "read_slices": ".fields.slices",
    "slice_ensemble": ".fields.slices",
    "slice_ensembles": ".fields.slices",
    "smooth": ".fields.slices",
    "write_slices": ".fields.slices",
    # 5 statistics
    "filling_factor_threshold": ".stats.thresholds",
    "filling_factor_thresholds": ".stats.thresholds",
    "mean_path_length": ".stats.paths",
    "path_length_curve": ".stats.paths",
    "path_lengths": ".stats.paths",
    "clusters": ".stats.percolation",
    "spanning_filling_factor": ".stats.percolation",
    "measure_slices": ".stats.measure",
    "path_length_ratios": ".stats.measure",
    "spanning_difference": ".stats.measure",
    "block_median_error": ".stats.ensemble",
    "block_test": ".stats.ensemble",
    "ensemble_median": ".stats.ensemble",
    "ks_two_sample": ".stats.ensemble",
    "signed_rank": ".stats.ensemble",
    "wilcoxon_rank_sum": ".stats.ensemble",
    # 8 inference
    "calibrate": ".inference.calibrate",
    "estimate": ".inference.estimate",
    "validate": ".inference.validate",
}

#: The stage subpackages, importable as attributes (``bullseye.study``) as when every stage
#: was imported here.
_SUBPACKAGES = (
    "sim",
    "snapshots",
    "tracers",
    "fields",
    "stats",
    "survey",
    "study",
    "inference",
    "cli",
)

__all__ = ["BullseyeError", "__version__", *_EXPORTS]


def __getattr__(name):
    """Import a public name's module on first use (PEP 562) and keep the name here."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__) | set(_SUBPACKAGES))
