"""The Bull's Eye rings around an observer inside a box (Praton, Melott & McKee 1997, ApJ
479, L15): real- and redshift-space whole-sky mocks of the same galaxies cut by slabs through
the observer (:func:`ring_views`), measured by :func:`bullseye.survey.figures.ring_table` and
drawn by :func:`bullseye.survey.figures.rings_figure`; with a magnitude limit, where the ring
measure peaks against the peak of the selection (:func:`ring_peaks`, docs/survey.md).
"""

import numpy as np

from .._errors import BullseyeError
from .figures import wedge_view

#: Slab normals of :func:`ring_views`: the three planes through the observer parallel to the
#: box's faces (observer frame), each with an in-plane u axis.
RING_PLANES = (
    ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)),
    ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
)

#: Default slab thickness of the rings, Mpc/h: thick enough that a slab at the L* density
#: shows its walls as points (0.6 galaxies per (Mpc/h)^2) and that a wall crosses it whole.
RING_THICKNESS = 16.0

#: Default Gaussian sigma of the rings, Mpc/h: above the fingers of God (a virial 500 km/s is
#: 5 Mpc/h), which stretch clusters radially and would hide the infall's rings.
RING_SMOOTHING = 5.0


def ring_views(
    snapshot,
    observer=None,
    max_distance=None,
    number_density=None,
    thickness=RING_THICKNESS,
    smoothing_length=RING_SMOOTHING,
    seed=0,
    cell_size=None,
    planes=RING_PLANES,
    schechter=None,
):
    """Full-circle wedges through an observer inside a box, in real and redshift space.

    One volume-limited mock of the whole sky per space
    (:func:`bullseye.survey.mock.mock_catalog`, the same seed, so the same galaxies), cut by
    slabs through the observer; the real-space slabs are the redshift-space ones' null.

    Parameters
    ----------
    snapshot : Snapshot
        The box (positions Mpc/h, peculiar velocities km/s).
    observer : (3,) array_like, optional
        Observer position in the box, Mpc/h; default the centre.
    max_distance : float, optional
        Radius of the circle, Mpc/h; default half the box (nothing repeats).
    number_density : float, optional
        Galaxies per (Mpc/h)^3; default the L* density 0.037.
    thickness : float
        Slab thickness, Mpc/h.
    smoothing_length : float
        Gaussian sigma, Mpc/h, raised to the shot-noise floor of the slab where that is larger.
    seed : int
        Seed of the galaxies' subsample.
    cell_size : float, optional
        Grid cell, Mpc/h; default half the smoothing length.
    planes : sequence of (normal, u axis)
        The slabs, observer frame.
    schechter : Schechter, optional
        A magnitude limit (:mod:`bullseye.survey.selection`): the mocks keep each galaxy with
        the fraction phi(r) and the density contrast is taken against n phi(r).

    Returns
    -------
    dict
        ``"real"`` and ``"redshift"`` -> list of :class:`WedgeView`, one per plane.
    """
    from ..fields.points import LSTAR_DENSITY
    from .footprint import Footprint
    from .statistics import shot_noise_smoothing

    density = LSTAR_DENSITY if number_density is None else float(number_density)
    if not thickness > 0:
        raise BullseyeError(f"ring slab thickness must be positive, got {thickness} Mpc/h")
    if not smoothing_length > 0:
        raise BullseyeError(f"ring smoothing must be positive, got {smoothing_length} Mpc/h")
    sigma = max(float(smoothing_length), shot_noise_smoothing(density, thickness))
    cell = 0.5 * sigma if cell_size is None else float(cell_size)
    survey = dict(
        observer=observer,
        max_distance=max_distance,
        number_density=density,
        footprint=Footprint(),
        seed=seed,
        schechter=schechter,
    )
    wedge = dict(thickness=thickness, sigma=sigma, cell=cell, planes=planes)
    return {space: _space_views(snapshot, space, survey, wedge) for space in ("real", "redshift")}


def _space_views(snapshot, space, survey, wedge):
    """The wedges of one space: a whole-sky mock (``survey``: the options of
    :func:`~bullseye.survey.mock.mock_catalog`) cut by the ``wedge`` slabs."""
    from .mock import mock_catalog
    from .selection import schechter_selection
    from .slabs import Slab
    from .statistics import constant_selection

    catalog = mock_catalog(snapshot, space=space, **survey)
    position = np.stack([catalog[c] for c in ("X_MPCH", "Y_MPCH", "Z_MPCH")], axis=1)
    density, schechter = survey["number_density"], survey["schechter"]
    selection = (
        constant_selection(density)
        if schechter is None
        else schechter_selection(density, schechter, snapshot.omega_m, snapshot.omega_lambda)
    )
    return [
        wedge_view(
            position,
            Slab(normal, axis_u, wedge["thickness"]),
            survey["footprint"],
            float(_catalog_depth(catalog)),
            selection,
            wedge["sigma"],
            cell_size=wedge["cell"],
        )
        for normal, axis_u in wedge["planes"]
    ]


def _catalog_depth(catalog):
    """The ``max_distance_mpch`` a mock catalogue records in its provenance, Mpc/h."""
    from .catalog import catalog_provenance

    return catalog_provenance(catalog)["max_distance_mpch"]


def ring_peaks(rows, views):
    """Where the ring measure peaks against where the selection does.

    Parameters
    ----------
    rows : list of dict
        :func:`bullseye.survey.figures.ring_table` of ``views``.
    views : dict
        Its wedges (:func:`ring_views`); the first real-space one gives the selection n(r).

    Returns
    -------
    list of dict
        Per filling factor: ``filling_factor``, ``selection_peak_mpch`` (the peak of r^2 n(r),
        NaN for a flat selection within the circle), ``ring_peak_mpch`` (the middle of the bin
        of largest double ratio, redshift over real), ``ring_peak_double_ratio`` and its
        ``_error``.
    """
    from .selection import selection_peak

    view = views["real"][0]
    far = float(view.grid.distance[view.grid.mask].max())
    peak = float("nan") if view.selection is None else selection_peak(view.selection, far)
    out = []
    for phi in sorted({r["filling_factor"] for r in rows}):
        sel = [r for r in rows if r["filling_factor"] == phi]
        best = max(sel, key=lambda r: r["double_ratio"])
        out.append(
            {
                "filling_factor": phi,
                "selection_peak_mpch": peak,
                "ring_peak_mpch": best["distance_mpch"],
                "ring_peak_double_ratio": best["double_ratio"],
                "ring_peak_double_ratio_error": best["double_ratio_error"],
            }
        )
    return out
