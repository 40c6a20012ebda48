"""The survey mock study (study/survey_mocks.py): keyed by the geometry, resumable, declared
before it is made, the target carried between backgrounds, saved mocks that remeasure."""

import json

import astropy.units as u
import numpy as np
import pytest
from astropy.cosmology import FlatLambdaCDM, z_at_value

from _survey_design import DENSITY, FAR, NEAR, SMOOTHING, data_catalogue, write_design
from bullseye._errors import BullseyeError
from bullseye.inference.design import HOD_PRIOR
from bullseye.study import survey_geometry as sg
from bullseye.study import survey_mocks as sm
from bullseye.survey.catalog import read_catalog
from bullseye.survey.footprint import Footprint

NORTH = Footprint.from_bounds(0.0, 360.0, 0.0, 90.0)


@pytest.fixture(scope="module")
def design(tmp_path_factory):
    return write_design(tmp_path_factory.mktemp("design"))


@pytest.fixture(scope="module")
def geometry(design, tmp_path_factory):
    path = data_catalogue(tmp_path_factory.mktemp("data") / "data.fits", design, NORTH)
    catalog = read_catalog(path, omega_m=0.3)
    return sg.geometry_from_catalog(catalog, NORTH, NEAR, FAR, DENSITY, SMOOTHING)


def test_a_rerun_does_nothing_and_a_changed_footprint_makes_new_mocks(design, geometry, tmp_path):
    tasks = sm.plan_tasks(design, HOD_PRIOR, 6, seed=3)
    made = []
    out = sm.study_dir(tmp_path, geometry, "design")
    rows = sm.run_mock_study(design, geometry, tasks, out, progress=made.append)
    assert len(rows) == 6 and len(made) == 6
    assert all(np.all(np.isfinite(r["values"])) for r in rows if "failed" not in r)
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "rows").iterdir()}
    again = []
    assert sm.run_mock_study(design, geometry, tasks, out, progress=again.append) == rows
    assert again == []  # nothing made
    assert stamps == {p.name: p.stat().st_mtime_ns for p in (out / "rows").iterdir()}
    # another footprint is another study: its own key, directory and mocks
    south = Footprint.from_bounds(0.0, 360.0, 0.0, 80.0)
    other = sg.SurveyGeometry(**{**geometry.__dict__, "footprint": south})
    assert other.key() != geometry.key()
    other_out = sm.study_dir(tmp_path, other, "design")
    assert other_out != out
    fresh = []
    sm.run_mock_study(design, other, tasks[:2], other_out, progress=fresh.append)
    assert len(fresh) == 2
    # a second catalogue of the same geometry (another draw of the data, the same constant
    # target and z_eff) finds the mocks made already
    second = data_catalogue(tmp_path / "second.fits", design, NORTH, seed=6)
    twin = sg.geometry_from_catalog(
        read_catalog(second, omega_m=0.3), NORTH, NEAR, FAR, DENSITY, SMOOTHING, geometry.z_eff
    )
    assert sm.study_dir(tmp_path, twin, "design") == out
    assert sm.run_mock_study(design, twin, tasks, out, progress=again.append) == rows
    assert again == []


def test_the_plan_is_declared_first_and_another_draw_is_refused(design, geometry, tmp_path):
    out = tmp_path / "study"
    tasks = sm.plan_tasks(design, HOD_PRIOR, 2, seed=3)
    sm.run_mock_study(design, geometry, tasks, out)
    plan = json.loads((out / "plan.json").read_text())
    assert [t["name"] for t in plan["tasks"]] == ["d000_m0", "d001_m0"]
    assert plan["geometry_key"] == geometry.key()
    with pytest.raises(BullseyeError, match="draws d000_m0 otherwise") as info:
        sm.run_mock_study(design, geometry, sm.plan_tasks(design, HOD_PRIOR, 2, seed=4), out)
    assert "\n" not in str(info.value)
    # more mocks of the same seeds extend the declared plan
    sm.run_mock_study(design, geometry, sm.plan_tasks(design, HOD_PRIOR, 3, seed=3), out)
    assert len(json.loads((out / "plan.json").read_text())["tasks"]) == 3


def test_the_draws_fill_the_prior_and_the_box_and_are_seeded(design):
    tasks = sm.plan_tasks(design, HOD_PRIOR, 12, seed=7)
    assert [t.name for t in tasks[:7]] == [f"d00{i}_m0" for i in range(6)] + ["d000_m1"]
    for t in tasks:
        assert all(HOD_PRIOR[k][0] <= v <= HOD_PRIOR[k][1] for k, v in t.hod.items())
        assert all(0 <= x < 50.0 for x in t.observer)
    assert sm.plan_tasks(design, HOD_PRIOR, 12, seed=7) == tasks
    assert sm.plan_tasks(design, HOD_PRIOR, 12, seed=8) != tasks


def test_the_target_keeps_each_shells_galaxies_in_the_boxs_background():
    # the shells' edges at the same redshift in both backgrounds (astropy, H0 = 100: Mpc/h)
    edges, density = np.array([30.0, 100.0, 200.0, 300.0]), np.array([1e-3, 2e-3, 5e-4])
    moved, scaled = sm.box_target((edges, density), 0.3, 0.8)
    fiducial, box = FlatLambdaCDM(100, 0.3, Tcmb0=0), FlatLambdaCDM(100, 0.8, Tcmb0=0)
    z = [z_at_value(fiducial.comoving_distance, r * u.Mpc).value for r in edges]
    assert moved == pytest.approx(box.comoving_distance(z).value, rel=1e-5)
    # the same galaxies in each shell: n V in one background is n V in the other
    assert scaled * np.diff(moved**3) == pytest.approx(density * np.diff(edges**3), rel=1e-12)


def test_a_saved_mock_remeasures_to_its_row(design, geometry, tmp_path):
    tasks = sm.plan_tasks(design, HOD_PRIOR, 1, seed=3)
    (row,) = sm.run_mock_study(design, geometry, tasks, tmp_path)
    values, _ = sm.survey_summary(sm.read_mock(tmp_path, row, geometry), geometry)
    assert values.tolist() == row["values"]
    assert row["replicas"] >= 1 and row["velocity_factor"] == pytest.approx(
        sm.mocks.velocity_scaling(0.3, 0.7, 1.0, 1 / (1 + geometry.z_eff))
    )


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda d: sm.plan_tasks(d, HOD_PRIOR, 0), "number of mocks must be >= 1"),
        (lambda d: sm.plan_tasks(d, HOD_PRIOR, 2, prefix="x"), "no simulated box"),
    ],
)
def test_bad_input_is_one_line(design, call, message):
    with pytest.raises(BullseyeError, match=message) as info:
        call(design)
    assert "\n" not in str(info.value)


def test_multipoles_are_added_to_saved_mocks_once(design, geometry, tmp_path):
    tasks = sm.plan_tasks(design, HOD_PRIOR, 2, seed=3)
    sm.run_mock_study(design, geometry, tasks, tmp_path)
    lines = []
    sm.add_multipoles(tmp_path, geometry, tasks, progress=lines.append)
    assert len(lines) == 2
    sm.add_multipoles(tmp_path, geometry, tasks, progress=lines.append)
    assert len(lines) == 2  # a rerun adds nothing
    rows = sm.read_rows(tmp_path, tasks, multipoles=True)
    names = sm.multipole_names()
    assert rows[0]["names"][-len(names) :] == list(names)
    again = sm.multipole_summary(
        sm.read_mock(tmp_path, rows[0], geometry), geometry, sm.geometry_randoms(geometry)
    )
    assert np.array_equal(again, rows[0]["values"][-len(names) :], equal_nan=True)
