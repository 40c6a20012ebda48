"""The paper's path statistics in a survey's own geometry: slabs, wedges, ratios radial over
transverse per slab, and the double ratio against a real-space null (docs/survey.md).

Choices set from the tracer density (documented in docs/survey.md):

- slab thickness: that of the one slicing rule (:func:`bullseye.fields.slicing_rule.slicing_rule`,
  docs/science.md sec. 3.5) at the sample's mean density over its volume: the paper's
  1.333 Mpc/h above 0.075 (h/Mpc)^3, thicker (continuously) below; the grid cell equals it;
- edge margin: paths and thresholds only farther than 4 smoothing lengths from the wedge's
  edge, where the smoothing no longer sees the edge;
- smoothing: the rule's shot-noise floor at the slab's thickness and the wedge's mean n,
  ``sqrt(galaxies / (4 pi n thickness))``, where 4 pi sigma^2 is the effective area of a 2-D
  Gaussian (1 / integral of its square) and ``galaxies`` (default 5) the galaxies it should
  hold. At the L* density 0.037 (h/Mpc)^3 a 1.333 Mpc/h slab has 0.049 galaxies per
  (Mpc/h)^2: the paper's lambda = r0 / 2 of about 2 Mpc/h would hold 2.5 galaxies; the rule
  takes a 1.69 Mpc/h slab and sigma = 2.53 Mpc/h.
"""

from dataclasses import replace

import numpy as np

from .._errors import BullseyeError
from ..fields.slicing_rule import slicing_rule, smoothing_floor
from .catalog import selection_function
from .slabs import PAPER_THICKNESS, survey_slabs, wedge_density, wedge_grid
from .wedge_paths import arc_radii, wedge_interior, wedge_path_ratios
from .wedge_percolation import wedge_percolation

#: The filling factors reported by default (the paper's phi = 0.1 and a few around it).
DEFAULT_FILLING_FACTORS = (0.05, 0.1, 0.15, 0.2, 0.3)

#: Edge margin of the paths, in smoothing lengths: the reach of the mask-respecting Gaussian
#: (scipy truncates it at 4 sigma), beyond which the smoothed field does not depend on the
#: survey's edge (docs/survey.md, "Plane-parallel validation").
EDGE_MARGIN = 4.0


def shot_noise_smoothing(number_density, thickness=PAPER_THICKNESS, galaxies=5.0):
    """Gaussian sigma (Mpc/h) whose effective area 4 pi sigma^2 holds ``galaxies`` galaxies of
    a slab of ``thickness`` (Mpc/h) at ``number_density`` ((h/Mpc)^3): the slicing rule's
    :func:`~bullseye.fields.slicing_rule.smoothing_floor`."""
    return smoothing_floor(number_density, thickness, galaxies)


def survey_density(selection, max_distance, min_distance=0.0):
    """The sample's mean density over its volume, (h/Mpc)^3: n(r) weighted by r^2 dr between
    ``min_distance`` and ``max_distance`` (Mpc/h), on 1024 shells (n(r) is smooth)."""
    edges = np.linspace(float(min_distance), float(max_distance), 1025)
    r = 0.5 * (edges[1:] + edges[:-1])
    return float(np.sum(r**2 * selection(r)) / np.sum(r**2))


def default_slabs(footprint, max_distance, selection, min_distance=0.0):
    """The survey's slabs (:func:`~bullseye.survey.slabs.survey_slabs`) at the thickness of
    the slicing rule at the sample's mean density (:func:`survey_density`)."""
    rule = slicing_rule(survey_density(selection, max_distance, min_distance))
    return survey_slabs(footprint, max_distance, thickness=rule.thickness)


def constant_selection(density):
    """n(r) = ``density`` (h/Mpc)^3 at every distance (a volume-limited sample)."""
    return lambda r: np.full(np.shape(r), float(density))


def tabulated_selection(radius, density):
    """n(r) interpolated linearly in a table (Mpc/h, (h/Mpc)^3), zero beyond it."""
    return lambda r: np.interp(r, radius, density, left=density[0], right=0.0)


def slab_smoothing(grid, selection, smoothing_length=None):
    """Gaussian sigma of a slab's wedge ``grid``, Mpc/h: ``smoothing_length`` when given, else
    the shot-noise floor at the wedge's mean n (``selection``: n(r) in (h/Mpc)^3)."""
    if smoothing_length is not None:
        return float(smoothing_length)
    mean_n = float(np.mean(selection(grid.distance[grid.mask])))
    return shot_noise_smoothing(mean_n, grid.slab.thickness)


def slab_interior(
    slab,
    footprint,
    max_distance,
    selection,
    smoothing_length=None,
    cell_size=None,
    min_distance=0.0,
    edge_margin=EDGE_MARGIN,
):
    """A slab's wedge grid with its mask cut to the cells farther than the edge margin from
    its edge: the cells :func:`slab_statistics` takes its thresholds and paths from (it needs
    2, and arcs across them: :func:`~bullseye.survey.wedge_paths.arc_radii`).

    The wedge, smoothing and margin are :func:`slab_statistics`' own (distances in Mpc/h,
    ``selection`` n(r) in (h/Mpc)^3, ``edge_margin`` in smoothing lengths); a slab at a
    footprint's edge that cuts only a sliver of the survey has no cells left."""
    grid = wedge_grid(slab, footprint, max_distance, cell_size, min_distance)
    margin = edge_margin * slab_smoothing(grid, selection, smoothing_length) / grid.cell_size
    return replace(grid, mask=wedge_interior(grid, margin))


def _slab_image(slab, position, footprint, max_distance, selection, weight, options):
    """(grid, smoothed density contrast, sigma in Mpc/h, galaxies) of one slab's wedge."""
    inside = slab.contains(position)
    n = int(np.count_nonzero(inside))
    if n < options["min_galaxies"]:
        raise BullseyeError(
            f"too few galaxies for one slab: {n} in the slab at tilt {slab.tilt:.3g} deg "
            f"(need {options['min_galaxies']})"
        )
    grid = wedge_grid(slab, footprint, max_distance, options["cell_size"], options["min_distance"])
    sigma = slab_smoothing(grid, selection, options["smoothing_length"])
    w = slab.weights(position[inside])
    if weight is not None:
        w = w * np.asarray(weight, dtype=np.float64)[inside]
    image = wedge_density(grid, slab.project(position[inside]), selection, sigma, w)
    return grid, image, sigma, n


def slab_statistics(
    position,
    footprint,
    max_distance,
    selection,
    slabs=None,
    filling_factors=DEFAULT_FILLING_FACTORS,
    smoothing_length=None,
    weight=None,
    min_galaxies=10,
    stride=4.0,
    cell_size=None,
    min_distance=0.0,
    edge_margin=EDGE_MARGIN,
    percolation=True,
):
    """Path ratios radial over transverse in every slab of a survey.

    Parameters
    ----------
    position : (N, 3) array
        Observer-frame galaxy positions, Mpc/h.
    footprint : Footprint
        The sky covered.
    max_distance : float
        Depth, Mpc/h.
    selection : callable
        n(r) in (h/Mpc)^3 (:func:`constant_selection`, :func:`tabulated_selection`).
    slabs : list of Slab, optional
        Default :func:`default_slabs`: the slicing rule's thickness at the mean density.
    filling_factors : sequence of float
        Filling factors of the thresholds.
    smoothing_length : float, optional
        Gaussian sigma, Mpc/h; default the shot-noise floor at the mean n of the wedge.
    weight : (N,) array, optional
        Galaxy weights.
    min_galaxies : int
        A slab with fewer galaxies raises (too few galaxies for one slab).
    stride : float
        Spacing of rays and arcs, cells.
    cell_size : float, optional
        Grid cell, Mpc/h; default the slab thickness.
    min_distance : float
        Near edge of the survey, Mpc/h (cells nearer are outside the wedge).
    edge_margin : float
        In smoothing lengths: the cells nearer the wedge's edge are left out of thresholds
        and paths (:func:`~bullseye.survey.wedge_paths.wedge_interior`); default
        :data:`EDGE_MARGIN`, the reach of the Gaussian.
    percolation : bool
        Also the percolation across each wedge (about half the time of a slab); without it
        the rows hold the path ratios only (the survey mocks' summary,
        :mod:`bullseye.study.survey_mocks`).

    Returns
    -------
    list of dict
        One row per slab and filling factor: ``slab``, ``tilt_deg``, ``n_galaxies``,
        ``smoothing_mpch``, ``edge_margin_mpch``, ``filling_factor`` and the entries of
        :func:`~bullseye.survey.wedge_paths.wedge_path_ratios` and
        :func:`~bullseye.survey.wedge_percolation.wedge_percolation` at it.
    """
    position = np.asarray(position, dtype=np.float64)
    if slabs is None:
        slabs = default_slabs(footprint, max_distance, selection, min_distance)
    options = dict(
        min_galaxies=min_galaxies,
        cell_size=cell_size,
        min_distance=min_distance,
        smoothing_length=smoothing_length,
    )
    rows = []
    for index, slab in enumerate(slabs):
        wedge = _slab_image(slab, position, footprint, max_distance, selection, weight, options)
        rows += _slab_rows(index, slab, wedge, filling_factors, stride, edge_margin, percolation)
    return rows


def _slab_rows(index, slab, wedge, filling_factors, stride, edge_margin, percolation):
    """The rows of one slab (:func:`slab_statistics`): per filling factor its path ratios and,
    with ``percolation``, its percolation, beside the slab's numbers (Mpc/h, deg).

    ``wedge`` is :func:`_slab_image`'s (grid, smoothed density contrast, sigma in Mpc/h,
    galaxies); ``edge_margin`` is in smoothing lengths, ``stride`` in cells."""
    grid, image, sigma, n = wedge
    margin = edge_margin * sigma
    values = wedge_path_ratios(image, grid, filling_factors, stride, margin / grid.cell_size)
    if percolation:
        values.update(wedge_percolation(image, grid, filling_factors, margin / grid.cell_size))
    head = {"slab": index, "tilt_deg": slab.tilt, "n_galaxies": n, "smoothing_mpch": sigma}
    head["edge_margin_mpch"] = margin
    rows = []
    for k, phi in enumerate(filling_factors):
        row = dict(head, filling_factor=float(phi))
        row.update({name: column[k].item() for name, column in values.items()})
        rows.append(row)
    return rows


def catalog_selection(
    catalog, footprint, randoms=None, max_distance=None, min_distance=0.0, **options
):
    """n(r) of a catalogue: from randoms scaled to the galaxies' total weight, or without
    them from the catalogue's own smoothed n(z)
    (:func:`bullseye.survey.catalog.selection_function`), between ``min_distance`` and
    ``max_distance`` (Mpc/h)."""
    far = float(catalog.distance.max()) if max_distance is None else float(max_distance)
    solid_angle = footprint.solid_angle()
    edges = dict(max_distance=far, min_distance=float(min_distance))
    if randoms is None:
        radius, density = selection_function(
            catalog.distance, solid_angle, catalog.weight, **edges, **options
        )
    else:
        r = np.linalg.norm(np.asarray(randoms, dtype=np.float64), axis=1)
        r = r[(r >= edges["min_distance"]) & (r <= far)]
        radius, density = selection_function(r, solid_angle, **edges, **options)
        density = density * catalog.weight.sum() / len(r)
    return tabulated_selection(radius, density)


def double_ratio(redshift_rows, real_rows, kind="void"):
    """Per slab and filling factor: the ratio in redshift space over the ratio in the
    real-space null of the same slabs (rows of :func:`slab_statistics`, paired in order)."""
    if len(redshift_rows) != len(real_rows):
        raise BullseyeError("the redshift and real-space statistics have different slabs")
    out = []
    for z_row, r_row in zip(redshift_rows, real_rows, strict=True):
        if (z_row["slab"], z_row["filling_factor"]) != (r_row["slab"], r_row["filling_factor"]):
            raise BullseyeError("the redshift and real-space rows are not paired")
        out.append(z_row[f"{kind}_ratio"] / r_row[f"{kind}_ratio"])
    return np.array(out)


def survey_cut(catalog, footprint, max_distance=None, min_distance=0.0):
    """The galaxies a survey's statistics use: inside the footprint and between
    ``min_distance`` and ``max_distance`` (Mpc/h; default the farthest galaxy), and that
    depth.

    Returns
    -------
    (SurveyCatalog, float)
        The cut catalogue and its depth, Mpc/h.
    """
    inside = footprint.contains(catalog.ra, catalog.dec)
    if not inside.any():
        raise BullseyeError("empty footprint: no galaxy of the catalogue lies inside it")
    catalog = catalog.select(inside)
    far = float(catalog.distance.max()) if max_distance is None else float(max_distance)
    near = float(min_distance)
    if not far > near >= 0:
        raise BullseyeError(f"need 0 <= min_distance < max_distance, got {near} and {far} Mpc/h")
    catalog = catalog.select((catalog.distance <= far) & (catalog.distance >= near))
    if catalog.n_galaxies == 0:
        raise BullseyeError(f"no galaxy between {near:g} and {far:g} Mpc/h in the footprint")
    return catalog, far


def survey_statistics(
    catalog, footprint, randoms=None, max_distance=None, min_distance=0.0, **options
):
    """Per-slab path ratios of a catalogue in its footprint, from catalogue to statistics.

    Parameters
    ----------
    catalog : SurveyCatalog
        The galaxies (:func:`bullseye.survey.catalog.read_catalog`).
    footprint : Footprint
        The sky covered; galaxies outside it are left out.
    randoms : (M, 3) array, optional
        Observer-frame randoms (Mpc/h) for the selection; default the catalogue's own
        smoothed n(z).
    max_distance : float, optional
        Depth, Mpc/h; default the farthest galaxy.
    min_distance : float
        Near edge of the sample, Mpc/h: nearer galaxies are left out, the wedges and the
        selection start there.
    **options
        Passed to :func:`slab_statistics` (``slabs``, ``filling_factors``,
        ``smoothing_length``, ``min_galaxies``, ``stride``, ``cell_size``).

    Returns
    -------
    list of dict
        The rows of :func:`slab_statistics`.
    """
    catalog, far = survey_cut(catalog, footprint, max_distance, min_distance)
    selection = catalog_selection(catalog, footprint, randoms, far, min_distance)
    return slab_statistics(
        catalog.position,
        footprint,
        far,
        selection,
        weight=catalog.weight,
        min_distance=float(min_distance),
        **options,
    )


#: A slab with fewer galaxies is left out (and named): :func:`slab_statistics`' own minimum.
MIN_SLAB_GALAXIES = 10

#: Why :func:`place_slabs` leaves a slab out: reason -> what a summary says.
SLAB_LEFT_OUT_REASONS = {
    "too_few_galaxies": f"fewer than {MIN_SLAB_GALAXIES} galaxies",
    "no_interior": "no wedge cells beyond the edge margin (a sliver at the footprint's edge)",
    "too_shallow": "an interior too shallow in distance for one arc (a sliver at the edge)",
}


def _slab_reason(slab, position, selection, footprint, depth, options):
    """Why a slab is left out (a key of :data:`SLAB_LEFT_OUT_REASONS`), or None to keep it."""
    if int(np.count_nonzero(slab.contains(position))) < options["min_galaxies"]:
        return "too_few_galaxies"
    interior = slab_interior(
        slab,
        footprint,
        depth,
        selection,
        options["smoothing_length"],
        min_distance=options["min_distance"],
    )
    if np.count_nonzero(interior.mask) < 2:
        return "no_interior"
    return "too_shallow" if len(arc_radii(interior)) == 0 else None


def place_slabs(
    catalog,
    footprint,
    depth,
    min_distance=0.0,
    min_galaxies=MIN_SLAB_GALAXIES,
    *,
    smoothing_length=None,
    randoms=None,
    null=None,
):
    """The slabs of :func:`~bullseye.survey.slabs.survey_slabs` that the statistics can
    measure; the others are left out, each with its reason (:data:`SLAB_LEFT_OUT_REASONS`):

    - fewer than ``min_galaxies`` of the galaxies inside the footprint and distance range
      (Mpc/h): a patchy footprint's empty bands, where a slab would measure nothing;
    - fewer than 2 cells of its wedge farther than the edge margin from the edge, or an
      interior too shallow in distance for one arc of the transverse paths
      (:func:`~bullseye.survey.statistics.slab_interior`, at the smoothing
      :func:`~bullseye.survey.statistics.survey_statistics` will use: ``smoothing_length`` in
      Mpc/h, or the shot-noise floor of the n(r) of the catalogue, from ``randoms`` when
      given): a slab at the footprint's Dec edge that cuts a sliver of the survey. With a
      ``null`` catalogue, a slab is kept only when both have an interior (each its own n(r)
      and smoothing, as they are measured).

    Returns
    -------
    (list of Slab, list of dict)
        The slabs kept, and for each one left out ``tilt_deg`` (deg) and ``reason``.
    """
    options = dict(
        min_galaxies=min_galaxies, smoothing_length=smoothing_length, min_distance=min_distance
    )
    samples = []
    for sample in [catalog] + ([null] if null is not None else []):
        cut, _ = survey_cut(sample, footprint, depth, min_distance)
        selection = catalog_selection(cut, footprint, randoms, depth, min_distance)
        samples.append((cut.position, selection))
    kept, left_out = [], []
    for slab in survey_slabs(footprint, depth):
        reasons = [_slab_reason(slab, p, n, footprint, depth, options) for p, n in samples]
        reason = next((r for r in reasons if r is not None), None)
        if reason is None:
            kept.append(slab)
        else:
            left_out.append({"tilt_deg": float(slab.tilt), "reason": reason})
    if not kept:
        counts = {r: sum(o["reason"] == r for o in left_out) for r in SLAB_LEFT_OUT_REASONS}
        if counts["too_few_galaxies"] == len(left_out):
            raise BullseyeError(
                f"too few galaxies for one slab: no slab holds {min_galaxies} galaxies of the "
                "footprint and distance range"
            )
        raise BullseyeError(
            "no slab can be measured: "
            + ", ".join(f"{n} with {SLAB_LEFT_OUT_REASONS[r]}" for r, n in counts.items() if n)
        )
    return kept, left_out
