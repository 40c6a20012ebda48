"""bullseye: the Bull's Eye redshift-space distortion, measured end to end.

Reproduces Thomas, Melott, Feldman & Shandarin, "Quantifying the Bull's Eye
Effect" (arXiv:astro-ph/0305475): particle-mesh simulations, redshift-space
slices, path-length and percolation statistics, and the tests between them.

Units throughout: comoving Mpc/h, h/Mpc, peculiar km/s, a = 1 today.
"""

from ._errors import BullseyeError
from ._version import __version__
from .fields.bias import find_nu_for_bias, measure_bias, read_tags, tag_particles, write_tags
from .fields.mesh import density_contrast, snapshot_mesh
from .fields.multipoles import (
    Multipoles,
    kaiser_beta,
    power_multipoles,
    snapshot_multipoles,
    write_multipoles,
)
from .fields.rsd import redshift_space, redshift_space_radial
from .fields.slices import (
    SliceSet,
    correlation_length,
    read_slices,
    slice_ensemble,
    slice_ensembles,
    smooth,
    write_slices,
)
from .inference.calibrate import calibrate
from .inference.estimate import estimate
from .inference.validate import validate
from .sim.cosmology import PAPER_HIGH, PAPER_LOW, Cosmology
from .sim.ic import InitialConditions, initial_conditions, linear_field
from .sim.pm import SimulationConfig, simulate
from .sim.snapshot import Snapshot
from .snapshots.format import read_snapshot, write_snapshot
from .snapshots.importers import import_snapshot, read_foreign
from .stats.ensemble import (
    block_median_error,
    block_test,
    ensemble_median,
    ks_two_sample,
    signed_rank,
    wilcoxon_rank_sum,
)
from .stats.measure import measure_slices, path_length_ratios, spanning_difference
from .stats.paths import mean_path_length, path_length_curve, path_lengths
from .stats.percolation import clusters, spanning_filling_factor
from .stats.thresholds import filling_factor_threshold, filling_factor_thresholds
from .tracers.registry import make_tracers
from .tracers.tracer_file import read_tracers, write_tracers
from .tracers.tracer_set import TracerSet

__all__ = [
    "calibrate",
    "estimate",
    "validate",
    "BullseyeError",
    "Cosmology",
    "InitialConditions",
    "PAPER_HIGH",
    "PAPER_LOW",
    "Snapshot",
    "__version__",
    "block_median_error",
    "block_test",
    "clusters",
    "ensemble_median",
    "ks_two_sample",
    "mean_path_length",
    "measure_slices",
    "path_length_curve",
    "path_length_ratios",
    "path_lengths",
    "signed_rank",
    "spanning_difference",
    "spanning_filling_factor",
    "wilcoxon_rank_sum",
    "import_snapshot",
    "initial_conditions",
    "linear_field",
    "read_foreign",
    "read_snapshot",
    "write_snapshot",
    "SimulationConfig",
    "simulate",
    # redshift space, bias, meshes, slices, multipoles
    "Multipoles",
    "SliceSet",
    "correlation_length",
    "density_contrast",
    "filling_factor_threshold",
    "filling_factor_thresholds",
    "find_nu_for_bias",
    "kaiser_beta",
    "measure_bias",
    "power_multipoles",
    "read_slices",
    "read_tags",
    "redshift_space",
    "redshift_space_radial",
    "slice_ensemble",
    "slice_ensembles",
    "smooth",
    "snapshot_mesh",
    "snapshot_multipoles",
    "tag_particles",
    "write_multipoles",
    "write_slices",
    "write_tags",
    # tracers
    "TracerSet",
    "make_tracers",
    "read_tracers",
    "write_tracers",
]
