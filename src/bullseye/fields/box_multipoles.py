"""Redshift-space multipoles of one box's tracer set along each line of sight, as a summary.

The standard estimator's summary statistics (issue 25): per box and tracer set, the
tracers are painted by CIC in plane-parallel redshift space along each box axis in turn
and P0, P2, P4 measured in shells of width k_f = 2 pi / L up to :data:`K_MAX` = 0.2 h/Mpc
(:func:`bullseye.fields.multipoles.power_multipoles`, CIC window divided out, Gaussian
covariance). The Poisson noise is subtracted for subsets (tagged particles, galaxies) and
not for all the particles of a run: those started on a lattice, and their noise is far
below Poisson at low k (as for the measured b, :mod:`bullseye.fields.bias`). The noise
taken off is Jing's (2005) per-mode C(k) / (nbar W^2(k)), 1/nbar at low k (to 3e-6 up to
0.2 h/Mpc at 128^3 in 170.667 Mpc/h). It comes off P0; its P2 is zero by the mesh's cubic
symmetry (1e-16 of 1/nbar); its P4 is not: a shell of few modes samples L4(mu) unevenly, so
white noise has a P4 of up to 0.9/nbar in the lowest shells, which the per-mode subtraction
takes off with it, as the estimator's own P4 of that noise.

Beside them, the tracers' bias b = P_tm / P_mm below :func:`bullseye.fields.bias.bias_k_max`
in real space (:func:`bullseye.fields.bias.cross_bias`; 1 for all the particles).

The file (:func:`box_multipoles_arrays`, written by the study's multipoles stage) is an
``.npz`` of arrays named with their units:
``k_h_mpc``, ``p0_mpc_h3``, ``p2_mpc_h3``, ``p4_mpc_h3`` (lines of sight x shells),
``n_modes``, ``covariance_mpc_h6`` (lines of sight x shells x 3 x 3), and the scalars
(``box_size_mpc_h``, ``shot_noise_mpc_h3``, ...) and provenance of :func:`box_multipoles`.
"""

import numpy as np

from .._errors import BullseyeError
from .._version import __version__
from .multipoles import Multipoles, check_k_max, power_multipoles

#: Last shell centre of the kept multipoles, h/Mpc (issue 25: the fair comparator's range).
K_MAX = 0.2
#: Lines of sight, one per box axis.
AXES = ("x", "y", "z")
#: The per-line-of-sight arrays of the file, with their units in their names.
_POLE_ARRAYS = {
    "k_h_mpc": "k",
    "p0_mpc_h3": "p0",
    "p2_mpc_h3": "p2",
    "p4_mpc_h3": "p4",
    "n_modes": "n_modes",
    "covariance_mpc_h6": "covariance",
}


def box_multipoles(
    snapshot, tags=None, axes=AXES, k_max=K_MAX, cell_size=None, subtract_shot_noise=None
):
    """P0, P2, P4 of one box's tracers in redshift space along each line of sight.

    Parameters
    ----------
    snapshot : Snapshot
        The particles (positions Mpc/h, peculiar velocities km/s).
    tags : (N,) bool array, optional
        The tracer subset; None: all particles.
    axes : sequence of {"x", "y", "z"}
        Lines of sight.
    k_max : float
        Last shell, h/Mpc (shells centred up to k_max + k_f / 2 are measured, as
        :func:`~bullseye.fields.multipoles.power_multipoles` does).
    cell_size : float, optional
        Mesh cell, Mpc/h; default the particle grid.
    subtract_shot_noise : bool, optional
        Default: for subsets only (module docstring).

    Returns
    -------
    dict
        ``poles`` (axis -> :class:`~bullseye.fields.multipoles.Multipoles`), ``n_tracers``,
        ``number_density`` (tracers per (Mpc/h)^3), ``shot_noise_subtracted``, ``n_mesh``,
        ``box_size`` (Mpc/h), ``k_max`` (h/Mpc).
    """
    from .mesh import density_contrast, mesh_size, space_positions

    if not len(axes):
        raise BullseyeError("axes: at least one line of sight")
    box = float(snapshot.box_size)
    check_k_max([k_max], box, name="k_max")
    tags = None if tags is None else np.asarray(tags, dtype=bool)
    if tags is not None and not tags.any():
        raise BullseyeError("no particle is tagged: the tracer field is empty")
    subtract = tags is not None if subtract_shot_noise is None else bool(subtract_shot_noise)
    n_mesh = mesh_size(snapshot, cell_size)
    poles = {}
    for axis in axes:
        position = space_positions(snapshot, "redshift", axis)
        tracers = position if tags is None else position[tags]
        delta = density_contrast(tracers, box, n_mesh)
        poles[axis] = power_multipoles(
            delta, box, axis, n_particles=len(tracers), subtract_shot_noise=subtract, k_max=k_max
        )
    n_tracers = snapshot.n_particles if tags is None else int(np.count_nonzero(tags))
    return {
        "poles": poles,
        "n_tracers": n_tracers,
        "number_density": n_tracers / box**3,
        "shot_noise_subtracted": subtract,
        "n_mesh": int(n_mesh),
        "box_size": box,
        "k_max": float(k_max),
    }


def tracer_cross_bias(snapshot, tags=None, cell_size=None):
    """(b, its error) = P_tm / P_mm of the tracers in real space below
    :func:`~bullseye.fields.bias.bias_k_max` (:func:`~bullseye.fields.bias.cross_bias`);
    (1, 0) for all the particles, which are the matter."""
    from .bias import cross_bias
    from .mesh import snapshot_mesh

    if tags is None:
        return 1.0, 0.0
    matter, _ = snapshot_mesh(snapshot, "real", "z", cell_size=cell_size)
    tracer, _ = snapshot_mesh(snapshot, "real", "z", tags=tags, cell_size=cell_size)
    return cross_bias(matter, tracer, snapshot.box_size)


def drawn_cross_bias(parent, tracers, cell_size=None):
    """(b, its error) = P_tm / P_mm below :func:`~bullseye.fields.bias.bias_k_max` of drawn
    tracers (a snapshot of them, e.g. HOD galaxies, in the parent's box) against all the
    particles of their ``parent`` snapshot, both in real space on the parent's mesh."""
    from .bias import cross_bias
    from .mesh import mesh_size, snapshot_mesh

    cell = float(parent.box_size) / mesh_size(parent, cell_size)
    matter, _ = snapshot_mesh(parent, "real", "z", cell_size=cell)
    tracer, _ = snapshot_mesh(tracers, "real", "z", cell_size=cell)
    return cross_bias(matter, tracer, parent.box_size)


def box_multipoles_arrays(measured, extra=None):
    """The arrays of the multipoles file (module docstring) of :func:`box_multipoles`'s
    result, with ``extra`` scalars (their units in their names) added."""
    axes = list(measured["poles"])
    first = measured["poles"][axes[0]]
    arrays = {
        name: np.stack([getattr(measured["poles"][a], field) for a in axes])
        for name, field in _POLE_ARRAYS.items()
    }
    arrays.update(
        axes=np.array(axes),
        box_size_mpc_h=np.float64(measured["box_size"]),
        n_mesh=np.int64(measured["n_mesh"]),
        k_max_h_mpc=np.float64(measured["k_max"]),
        n_tracers=np.int64(measured["n_tracers"]),
        number_density_h3_mpc3=np.float64(measured["number_density"]),
        shot_noise_mpc_h3=np.float64(first.shot_noise),
        shot_noise_subtracted=np.bool_(measured["shot_noise_subtracted"]),
        bullseye_version=np.array(__version__),
    )
    for name, value in (extra or {}).items():
        arrays[name] = np.asarray(value)
    return arrays


def poles_from_arrays(arrays):
    """axis -> :class:`~bullseye.fields.multipoles.Multipoles` of a multipoles file's arrays
    (a dict or an open ``np.load``): the very numbers :func:`box_multipoles` measured."""
    try:
        axes = [str(a) for a in arrays["axes"]]
        values = {field: np.asarray(arrays[name]) for name, field in _POLE_ARRAYS.items()}
        common = dict(
            shot_noise=float(arrays["shot_noise_mpc_h3"]),
            shot_noise_subtracted=bool(arrays["shot_noise_subtracted"]),
            box_size=float(arrays["box_size_mpc_h"]),
            n_mesh=int(arrays["n_mesh"]),
        )
    except KeyError as exc:
        raise BullseyeError(f"not a multipoles file: no {exc}") from None
    return {
        axis: Multipoles(
            **{field: values[field][i] for field in _POLE_ARRAYS.values()},
            line_of_sight_axis="xyz".index(axis),
            **common,
        )
        for i, axis in enumerate(axes)
    }


def read_box_multipoles(path):
    """(axis -> Multipoles, the file's other arrays as Python scalars) of a multipoles file."""
    try:
        with np.load(path) as f:
            arrays = {name: f[name] for name in f.files}
    except FileNotFoundError:
        raise BullseyeError(f"{path}: no such file") from None
    except (OSError, ValueError) as exc:
        raise BullseyeError(f"{path}: not a multipoles file ({exc})") from None
    poles = poles_from_arrays(arrays)
    scalars = {
        name: value.item() if value.ndim == 0 else value.tolist()
        for name, value in arrays.items()
        if name not in _POLE_ARRAYS
    }
    return poles, scalars
