"""The plane-parallel limit of the survey geometry (issue 15, validation): a mock seen by a
distant observer through a replicated box, in thin, distant wedges through the same planes
as the box's plane-parallel slices, paired slice by slice.

The observer sits at x = -D (D = 3750 cells, 5000 Mpc/h) on the plane of a box slice, its
wedge looks along +x (RA 0) over two box lengths in distance and two in width (RA +-1 deg),
so that rays are parallel to the box's x axis to 1 deg and arcs straight to half a cell. The
wedge grid is aligned with the box mesh, the slab is one plane of a CIC mesh (profile
``"cic"``), and the Gaussian is the box slice's own lambda = r0 / 2: the wedge then carries
the same field as the box slice, replicated, up to the radial (not parallel) distortion and the
smoothing at the wedge's edge.

The box's twin of each wedge is the box slice measured by the wedge's own path rule: its
periodic image tiled onto the wedge grid, read along the same rays and arcs (open lines, the
same stride, the censoring rule and the edge margin), thresholds from the same cells. The
paired test then checks what the survey geometry adds to the field (mock, replication,
radial distortion, slab, wedge grid, masked smoothing), not the choice of edge rule; how far
the box's own periodic rule (closed lines, the 2N rule) is from the open one on the same box
slices is measured apart (:func:`test_periodic_rule_alone_exceeds_the_criterion`).
"""

import numpy as np
import pytest

from bullseye.fields.slices import slice_ensemble
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.pm import SimulationConfig, simulate
from bullseye.stats.measure import measure_slices, path_length_ratios
from bullseye.survey.footprint import Footprint
from bullseye.survey.mock import mock_catalog
from bullseye.survey.slabs import survey_slabs, wedge_density, wedge_grid
from bullseye.survey.statistics import EDGE_MARGIN, constant_selection
from bullseye.survey.wedge_paths import wedge_path_ratios
from bullseye.survey.wedge_percolation import wedge_percolation

N = 64
BOX = N * 341.333 / 256  # the paper's 1.333 Mpc/h cell
CELL = BOX / N
DISTANCE = 3750 * CELL  # Mpc/h, a whole number of cells: the wedge grid sits on the mesh
REPLICAS = 2  # box lengths in distance and in width
FILLING_FACTORS = np.array([0.1, 0.2, 0.3])
PERCOLATION = [
    f"{kind}_percolation_{direction}"
    for kind in ("structure", "void")
    for direction in ("radial", "transverse")
]

pytestmark = pytest.mark.slow


def _wedge(snapshot, plane_index, smoothing_length):
    """The smoothed wedge through box plane ``plane_index`` (its grid, image, and the box
    slice tiled onto the grid's cells)."""
    far = DISTANCE + REPLICAS * BOX
    half_angle = np.degrees(0.5 * REPLICAS * BOX / (DISTANCE + 0.5 * REPLICAS * BOX))
    footprint = Footprint.from_bounds(360 - half_angle, half_angle, -0.05, 0.05)
    observer = np.array([-DISTANCE, 0.5 * BOX, (plane_index + 0.5) * CELL])
    density = snapshot.n_particles / BOX**3 * (1 - 1e-9)  # every particle a galaxy
    catalog = mock_catalog(
        snapshot,
        observer=observer,
        max_distance=far,
        min_distance=DISTANCE,
        number_density=density,
        footprint=footprint,
    )
    position = np.stack([catalog["X_MPCH"], catalog["Y_MPCH"], catalog["Z_MPCH"]], axis=1)
    slab = survey_slabs(footprint, far, thickness=CELL, tilts=[0.0], profile="cic")[0]
    grid = wedge_grid(slab, footprint, far, CELL, DISTANCE)
    inside = slab.contains(position)
    image = wedge_density(
        grid,
        slab.project(position[inside]),
        constant_selection(density),
        smoothing_length,
        slab.weights(position[inside]),
    )
    return grid, image


def _tiled(grid, box_slice):
    """The box slice (array axes x, y) at the wedge grid's cells (u = x + D, v = y - L/2)."""
    i, j = np.indices(grid.shape)
    x = grid.origin[0] + (i + 0.5) * CELL - DISTANCE
    y = grid.origin[1] + (j + 0.5) * CELL + 0.5 * BOX
    ix = np.rint(x / CELL - 0.5).astype(np.int64) % N
    iy = np.rint(y / CELL - 0.5).astype(np.int64) % N
    return np.asarray(box_slice, dtype=np.float64)[ix, iy]


def _void_ratio(image, grid, margin):
    return wedge_path_ratios(image, grid, FILLING_FACTORS, margin=margin)["void_ratio"]


@pytest.fixture(scope="module")
def models():
    """High (Omega_m = 1) and low (0.3, open) runs of one seed: box slices along x in redshift
    space (every 8th plane), their path ratios by the box's periodic rule, and the paired
    wedges' and their box twins' ratios (with the edge margin, and without: ``*_no_margin``)."""
    out = {}
    for omega_m in (1.0, 0.3):
        snapshot = simulate(
            Cosmology(omega_m=omega_m), SimulationConfig(n_side=N, box_size=BOX, seed=3, steps=20)
        )
        slices = slice_ensemble(snapshot, "redshift", "x", stride=8)
        assert slices.plane_axis == "z" and slices.line_of_sight_array_axis == 0
        box = measure_slices(slices.slices, 0, FILLING_FACTORS)
        ratios = {key: [] for key in ("wedge", "twin", "wedge_no_margin", "twin_no_margin")}
        images = []
        for k, plane in enumerate(slices.plane_index):
            grid, image = _wedge(snapshot, plane, slices.smoothing_length[k])
            tiled = _tiled(grid, slices.slices[k])
            margin = EDGE_MARGIN * slices.smoothing_length[k] / CELL
            for suffix, m in (("", margin), ("_no_margin", 0.0)):
                ratios["wedge" + suffix].append(_void_ratio(image, grid, m))
                ratios["twin" + suffix].append(_void_ratio(tiled, grid, m))
            percolation = [wedge_percolation(x, grid, [0.1], margin) for x in (image, tiled)]
            ratios.setdefault("percolation", []).append(
                [[p[name][0] for name in PERCOLATION] for p in percolation]
            )
            images.append((grid, image, tiled, slices.smoothing_length[k]))
        out[omega_m] = {key: np.array(value) for key, value in ratios.items()}
        out[omega_m]["box"] = path_length_ratios(box, "void")[1]
        out[omega_m]["images"] = images
    return out


def test_distant_wedge_carries_the_box_slice(models):
    # Away from the wedge's edge (4 lambda, where the masked Gaussian is cut) the wedge's
    # density is the box slice's: the only difference left is the radial distortion, which
    # is the parallel one turned by up to 1 deg (a transverse shift of v / aH * 0.017, under
    # a tenth of a cell for v < 1000 km/s).
    for model in models.values():
        for grid, image, tiled, smoothing in model["images"]:
            from scipy.ndimage import binary_erosion

            core = binary_erosion(grid.mask, iterations=int(np.ceil(4 * smoothing / CELL)))
            difference = image[core] - tiled[core]
            assert difference.std() < 0.05 * tiled[core].std()


def _paired_and_ensemble(models, wedge, box):
    """Per model the median over slices of |wedge - box| and the ensemble difference (median
    of the wedges minus median of the boxes) over the boxes' high-minus-low difference, per
    filling factor."""
    high, low = models[1.0], models[0.3]
    shift = np.nanmedian(high[box], axis=0) - np.nanmedian(low[box], axis=0)
    out = {}
    for omega_m, model in models.items():
        paired = np.nanmedian(np.abs(model[wedge] - model[box]), axis=0)
        ensemble = np.nanmedian(model[wedge], axis=0) - np.nanmedian(model[box], axis=0)
        out[omega_m] = (paired, ensemble / shift)
        print(
            f"Omega_m {omega_m}: {wedge} against {box}, median |difference| {paired}, "
            f"ensemble difference / (high - low) {ensemble / shift}"
        )
    return out


def test_paired_ratios_match_the_box_slices(models):
    # The criterion, paired slice by slice against the fair twin: median
    # |r_wedge - r_box| <= 0.02, and an ensemble difference below 0.1 of the high-minus-low
    # difference. Without the edge margin the half-kernel smoothing at the wedge's edge fails
    # it (printed, recorded in docs/survey.md).
    _paired_and_ensemble(models, "wedge_no_margin", "twin_no_margin")
    for paired, relative in _paired_and_ensemble(models, "wedge", "twin").values():
        assert np.all(paired <= 0.02)
        assert np.all(np.abs(relative) < 0.1)


def test_percolation_matches_the_box_slices(models):
    # The spanning filling factors of wedge and twin, paired slice by slice: within 0.01 (a
    # tenth of the slice-to-slice scatter of delta_phi = phi_radial - phi_transverse, 0.1 to
    # 0.2 here), so the survey geometry moves the percolation by a small part of its signal.
    for model in models.values():
        wedge, twin = model["percolation"][:, 0], model["percolation"][:, 1]
        paired = np.median(np.abs(wedge - twin), axis=0)
        print("median |phi_wedge - phi_twin|", dict(zip(PERCOLATION, paired, strict=True)))
        assert np.all(paired <= 0.01)


def test_periodic_rule_alone_exceeds_the_criterion(models):
    # The same box slices by the box's periodic rule (every 4th closed line, the 2N rule)
    # against the open rule of the wedge (the twin): the edge rule alone differs by more
    # than the criterion allows, which is why the paired test uses the twin.
    worst = max(paired.max() for paired, _ in _paired_and_ensemble(models, "twin", "box").values())
    assert worst > 0.02
