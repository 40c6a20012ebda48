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
from bullseye.survey.statistics import constant_selection
from bullseye.survey.wedge_paths import wedge_path_ratios

N = 64
BOX = N * 341.333 / 256  # the paper's 1.333 Mpc/h cell
CELL = BOX / N
DISTANCE = 3750 * CELL  # Mpc/h, a whole number of cells: the wedge grid sits on the mesh
REPLICAS = 2  # box lengths in distance and in width
FILLING_FACTORS = np.array([0.1, 0.2, 0.3])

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


@pytest.fixture(scope="module")
def models():
    """High (Omega_m = 1) and low (0.3, open) runs of one seed: box slices along x in redshift
    space (every 8th plane), their path ratios, and the paired wedges' ratios and images."""
    out = {}
    for omega_m in (1.0, 0.3):
        snapshot = simulate(
            Cosmology(omega_m=omega_m), SimulationConfig(n_side=N, box_size=BOX, seed=3, steps=20)
        )
        slices = slice_ensemble(snapshot, "redshift", "x", stride=8)
        assert slices.plane_axis == "z" and slices.line_of_sight_array_axis == 0
        box = measure_slices(slices.slices, 0, FILLING_FACTORS)
        wedges, images = [], []
        for k, plane in enumerate(slices.plane_index):
            grid, image = _wedge(snapshot, plane, slices.smoothing_length[k])
            wedges.append(wedge_path_ratios(image, grid, FILLING_FACTORS)["void_ratio"])
            images.append((grid, image, _tiled(grid, slices.slices[k]), slices.smoothing_length[k]))
        out[omega_m] = {
            "box": path_length_ratios(box, "void")[1],
            "wedge": np.array(wedges),
            "images": images,
        }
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


@pytest.mark.xfail(
    strict=True,
    reason=(
        "fails at 64^3 (median |r_wedge - r_box| 0.14 to 0.22): the wedge carries the box "
        "slice's field (test above), so the difference is the path rules, periodic 64-cell "
        "lines with the 2N rule for a line without crossings in the box against censored open "
        "lines in the wedge; docs/survey.md"
    ),
)
def test_paired_ratios_match_the_box_slices(models):
    # The criterion: median |r_wedge - r_box| <= 0.02, paired slice by slice, and an
    # ensemble difference below 0.1 of the high-minus-low difference.
    high, low = models[1.0], models[0.3]
    for model in (high, low):
        paired = np.abs(model["wedge"] - model["box"])
        print("median |r_wedge - r_box| per filling factor", np.nanmedian(paired, axis=0))
    shift = np.nanmedian(high["box"], axis=0) - np.nanmedian(low["box"], axis=0)
    for model in (high, low):
        ensemble = np.nanmedian(model["wedge"], axis=0) - np.nanmedian(model["box"], axis=0)
        print("ensemble difference / (high - low)", ensemble / shift)
    for model in (high, low):
        assert np.all(np.nanmedian(np.abs(model["wedge"] - model["box"]), axis=0) <= 0.02)
        ensemble = np.nanmedian(model["wedge"], axis=0) - np.nanmedian(model["box"], axis=0)
        assert np.all(np.abs(ensemble) < 0.1 * np.abs(shift))
