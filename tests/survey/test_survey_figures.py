"""Survey figures: the wedge's point map and contours, and the Bull's Eye rings with their
measure (crossings per unit length along rays over circles), checked against fields whose
crossing rates are known."""

import numpy as np
import pytest

from bullseye._errors import BullseyeError
from bullseye._outputs import save_figure
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.pm import SimulationConfig, simulate
from bullseye.survey.figures import (
    WedgeView,
    crossing_ratio,
    ring_crossings,
    ring_table,
    wedge_figure,
    wedge_view,
    write_rings,
)
from bullseye.survey.footprint import Footprint
from bullseye.survey.rings import ring_views
from bullseye.survey.slabs import Slab, survey_slabs, wedge_grid
from bullseye.survey.statistics import constant_selection

RADIUS = 60.0  # Mpc/h
CELL = 0.5


@pytest.fixture(scope="module")
def disc():
    """A full circle of radius 60 Mpc/h on 0.5 Mpc/h cells, and its cell centres (u, v)."""
    grid = wedge_grid(Slab([0, 0, 1], [1, 0, 0], 1.0), Footprint(), RADIUS, CELL)
    i, j = np.indices(grid.shape)
    return grid, grid.origin[0] + (i + 0.5) * CELL, grid.origin[1] + (j + 0.5) * CELL


def _view(grid, image):
    return WedgeView(grid, np.where(grid.mask, image, 0.0), np.zeros((0, 2)), 1.0)


def test_plane_wave_crossing_rates_are_analytic(disc):
    # cos(k x) is crossed at its median k |cos t| / pi times per unit length along a line at
    # angle t to x; over a full circle of directions that averages to 2 k / pi^2 for rays and
    # for circles alike, so the ratio is 1. Circles sample every direction within each bin
    # (1% from the bilinear sampling); a ray's count over its 50 Mpc/h is discrete, +-1 in
    # about 11 crossings at the longest, so over all rays within 3%.
    grid, u, v = disc
    k = 2 * np.pi / 7.3
    measure = ring_crossings(_view(grid, np.cos(k * u + 0.3)), np.linspace(5, 55, 6), [0.5])
    tangential = measure["tangential_crossings"][:, 0] / measure["tangential_length"]
    np.testing.assert_allclose(tangential, 2 * k / np.pi**2, rtol=0.01)
    radial = measure["radial_crossings"].sum() / measure["radial_length"].sum()
    assert radial == pytest.approx(2 * k / np.pi**2, rel=0.03)
    pooled = ring_crossings(_view(grid, np.cos(k * u + 0.3)), [5.0, 55.0], [0.3, 0.5])
    np.testing.assert_allclose(crossing_ratio(pooled), 1.0, atol=0.03)


def test_rings_are_crossed_radially_and_spokes_tangentially(disc):
    grid, u, v = disc
    edges = np.linspace(5, 55, 6)
    rings = ring_crossings(_view(grid, np.cos(2 * np.pi * np.hypot(u, v) / 7.3)), edges, [0.5])
    assert np.all(rings["tangential_crossings"] == 0)
    # concentric rings 7.3 Mpc/h apart: 2 crossings per wavelength along a ray
    rate = rings["radial_crossings"].sum() / rings["radial_length"].sum()
    assert rate == pytest.approx(2 / 7.3, rel=0.03)
    spokes = ring_crossings(_view(grid, np.cos(12 * np.arctan2(v, u))), edges, [0.5])
    # 24 crossings per circle of any radius; a ray runs along a spoke and crosses nowhere
    # but at the rare rays within a cell of a zero of cos(12 t)
    expected = 24 * len(np.arange(5.25, 55, 0.25)) / (2 * np.pi * np.arange(5.25, 55, 0.25)).sum()
    assert spokes["tangential_crossings"].sum() / spokes["tangential_length"].sum() == (
        pytest.approx(expected, rel=0.01)
    )
    assert np.nanmax(crossing_ratio(spokes)) < 0.02


def test_bad_ring_bins_raise(disc):
    grid, u, _ = disc
    with pytest.raises(BullseyeError, match="distance bins"):
        ring_crossings(_view(grid, np.cos(u)), [10.0, 5.0])


def test_wedge_figure_files_are_written(tmp_path):
    rng = np.random.default_rng(1)
    footprint = Footprint.from_bounds(150, 225, -5, 5)
    position = footprint.random_positions(20000, 100.0, rng)
    slab = survey_slabs(footprint, 100.0, thickness=4.0)[0]
    density = 20000 / (footprint.solid_angle() * 100.0**3 / 3)
    views = {
        space: wedge_view(position, slab, footprint, 100.0, constant_selection(density), 3.0)
        for space in ("redshift", "real")
    }
    assert len(views["real"].points) > 100
    png, pdf = save_figure(wedge_figure(views, 0.15, "slab 0"), tmp_path, "wedge")
    assert png.stat().st_size > 10000 and pdf.read_bytes().startswith(b"%PDF")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wedge.pdf", "wedge.png"]


@pytest.mark.slow
def test_rings_appear_in_redshift_space_only(tmp_path):
    # A 32^3 PM box (Omega_m = 1, 128 Mpc/h, cell 4 Mpc/h: coherent infall resolved, fingers
    # of God small) seen by 4 observers through the 3 planes each. Averaged over 12 wedges,
    # real space is isotropic (ratio 1 within 3 of its errors); the infall squashes walls
    # along every line of sight, so in redshift space contours are crossed more often
    # radially: the paired redshift-over-real ratio exceeds 1 by more than 2 of its errors.
    box = 128.0
    snapshot = simulate(Cosmology(omega_m=1.0), SimulationConfig(n_side=32, box_size=box, steps=10))
    density = 0.9 * snapshot.n_particles / box**3
    rng = np.random.default_rng(0)
    views = {"real": [], "redshift": []}
    for k in range(4):
        observer = np.full(3, box / 2) if k == 0 else rng.random(3) * box
        made = ring_views(snapshot, observer, number_density=density, smoothing_length=6.0)
        for space in views:
            views[space] += made[space]
    rows = ring_table(views, distance_edges=[12.0, 52.0])
    for row in rows:
        print(row)
        assert abs(row["ratio_real"] - 1) < 3 * row["ratio_real_error"]
        assert row["ratio_redshift"] > 1
        assert row["double_ratio"] > 1 + 2 * row["double_ratio_error"]
    one = {space: made[space] for space in made}
    png, pdf, table = write_rings(tmp_path, one, ring_table(one, bins=2))
    assert png.exists() and pdf.exists() and table.read_text().startswith("distance_lo_mpch")
