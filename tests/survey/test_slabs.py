"""Slabs through the observer, wedge grids and masks, CIC on the plane, mask-respecting
smoothing."""

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye.survey.footprint import Footprint
from bullseye.survey.sky import radec_from_cartesian
from bullseye.survey.slabs import (
    Slab,
    masked_smooth,
    paint_cic_2d,
    survey_slabs,
    wedge_density,
    wedge_grid,
)
from bullseye.survey.statistics import constant_selection


def test_masked_smoothing_of_a_constant_is_the_constant_up_to_the_edge():
    rng = np.random.default_rng(0)
    mask = rng.random((60, 70)) < 0.6
    mask[:, :10] = False  # a straight edge as well as ragged holes
    field = np.where(mask, 3.25, rng.normal(size=mask.shape) * 100)  # junk outside
    for sigma in (0.7, 2.0, 5.0):
        out = masked_smooth(field, mask, sigma)
        # numerator and denominator share the kernel: equal up to rounding
        np.testing.assert_allclose(out[mask], 3.25, rtol=1e-12)
        assert np.all(out[~mask] == 0)
    # weighted: S(f w) / S(w) of a constant is the constant too
    weight = rng.random(mask.shape) + 0.1
    np.testing.assert_allclose(masked_smooth(field, mask, 3.0, weight)[mask], 3.25, rtol=1e-12)


def test_slab_projection_and_membership():
    slab = Slab([0, 0, 2.0], [1.0, 1.0, 0.3], thickness=2.0)
    np.testing.assert_allclose(slab.normal, [0, 0, 1])
    np.testing.assert_allclose(slab.axis_u, np.array([1, 1, 0]) / np.sqrt(2))
    points = np.array([[3.0, 3.0, 0.9], [0, 0, 1.1], [-1.0, 1.0, -0.5]])
    assert slab.contains(points).tolist() == [True, False, True]
    uv = slab.project(points)
    np.testing.assert_allclose(uv[0], [3 * np.sqrt(2), 0], atol=1e-12)
    np.testing.assert_allclose(uv[2], [0, np.sqrt(2)], atol=1e-12)
    with pytest.raises(BullseyeError, match="along its normal"):
        Slab([0, 0, 1], [0, 0, 1])


def test_equatorial_strip_slabs_run_at_constant_dec():
    strip = Footprint.from_bounds(150, 225, -5, 5)
    slabs = survey_slabs(strip, 300.0)
    # step 4 x 1.333 / 300 rad = 1.02 deg: 9 slabs over 10 deg
    assert len(slabs) == 9
    middle = slabs[len(slabs) // 2]
    np.testing.assert_allclose(middle.normal, [0, 0, 1], atol=1e-12)
    for slab in slabs:
        grid = wedge_grid(slab, strip, 300.0)
        i, j = np.nonzero(grid.mask)
        u = grid.origin[0] + (i + 0.5) * grid.cell_size
        v = grid.origin[1] + (j + 0.5) * grid.cell_size
        _, dec, _ = radec_from_cartesian(slab.points(u, v))
        # a great circle through (RA_c, tilt) tangent to east: Dec within its tilt
        assert np.all(
            np.abs(dec - slab.tilt) <= abs(slab.tilt) * (1 - np.cos(np.radians(37.5))) + 1e-9
        )


def test_wedge_mask_area_is_the_sector():
    strip = Footprint.from_bounds(150, 225, -5, 5)
    grid = wedge_grid(survey_slabs(strip, 200.0, tilts=[0.0])[0], strip, 200.0, cell_size=1.0)
    area = np.count_nonzero(grid.mask) * grid.cell_size**2
    sector = np.radians(75) / 2 * 200.0**2
    # cells whose centres fall inside: the area to the perimeter over the sector (~1%)
    assert area == pytest.approx(sector, rel=0.01)
    with pytest.raises(BullseyeError, match="empty footprint"):
        wedge_grid(Slab([0, 0, 1], [1, 0, 0]), Footprint.from_bounds(0, 10, 40, 50), 100.0)


def test_cic_on_the_plane_keeps_the_mass_and_the_centre():
    strip = Footprint.from_bounds(150, 225, -5, 5)
    grid = wedge_grid(survey_slabs(strip, 100.0, tilts=[0.0])[0], strip, 100.0)
    rng = np.random.default_rng(1)
    uv = np.stack([rng.uniform(20, 80, 500), rng.uniform(-10, 10, 500)], axis=1)
    counts = paint_cic_2d(grid, uv, weight=np.full(500, 2.0))
    assert counts.sum() == pytest.approx(1000.0)
    i, j = np.indices(grid.shape)
    centre_u = grid.origin[0] + (i + 0.5) * grid.cell_size
    assert (counts * centre_u).sum() / counts.sum() == pytest.approx(uv[:, 0].mean())


def test_uniform_galaxies_give_zero_contrast_in_the_mean():
    strip = Footprint.from_bounds(150, 225, -5, 5)
    slab = survey_slabs(strip, 150.0, tilts=[0.0])[0]
    rng = np.random.default_rng(2)
    density = 0.5
    volume_points = strip.random_positions(
        rng.poisson(density * strip.bounds_solid_angle * 150.0**3 / 3), 150.0, rng
    )
    inside = slab.contains(volume_points)
    grid = wedge_grid(slab, strip, 150.0)
    image = wedge_density(
        grid, slab.project(volume_points[inside]), constant_selection(density), 4.0
    )
    # near the observer the 10 deg strip is thinner than the slab; away from it the contrast
    # averages to zero within the noise of ~1e4 galaxies
    far = grid.mask & (grid.distance > 50) & (grid.distance < 145)
    assert abs(image[far].mean()) < 0.03


def test_wedge_grid_crop_is_the_whole_disc_crop():
    # the coarse pass that finds the wedge's box must keep every cell of the full disc's mask
    from bullseye.survey.slabs import _wedge_cells

    for footprint, far, near in (
        (Footprint.from_bounds(150, 225, -5, 5), 300.0, 0.0),
        (Footprint.from_bounds(359, 1, -0.05, 0.05), 900.0, 800.0),  # thin and distant
    ):
        slab = survey_slabs(footprint, far, tilts=[0.0])[0]
        grid = wedge_grid(slab, footprint, far, 1.0, near)
        n = int(np.ceil(far))
        centres = np.arange(-n, n) + 0.5
        full, _ = _wedge_cells(slab, footprint, centres, centres, near, far)
        assert np.count_nonzero(grid.mask) == np.count_nonzero(full)


def test_cic_profile_is_one_plane_of_a_cic_mesh():
    slab = Slab([0, 0, 1.0], [1.0, 0, 0], thickness=2.0, profile="cic")
    points = np.array([[5.0, 0, 0], [5.0, 0, 1.0], [5.0, 0, -1.5], [5.0, 0, 2.0]])
    np.testing.assert_allclose(slab.weights(points), [1.0, 0.5, 0.25, 0.0])
    assert slab.contains(points).tolist() == [True, True, True, False]
    # the weights of uniform points integrate to the thickness, as the top-hat's do
    d = np.linspace(-3, 3, 600001)
    line = np.stack([np.zeros_like(d), np.zeros_like(d), d], axis=1)
    for profile in ("cic", "top-hat"):
        weight = Slab([0, 0, 1.0], [1.0, 0, 0], 2.0, profile=profile).weights(line)
        assert weight.sum() * (d[1] - d[0]) == pytest.approx(2.0, rel=1e-4)
    with pytest.raises(BullseyeError, match="profile"):
        Slab([0, 0, 1.0], [1.0, 0, 0], profile="gaussian")
