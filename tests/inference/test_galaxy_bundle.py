"""The calibration bundle on a tiny design run: fit, file round trip, and a study's estimate."""

from importlib import resources

import numpy as np
import pytest

from bullseye._errors import BullseyeError
from bullseye.fields.slicing_rule import rule_name
from bullseye.inference import design, design_run, galaxy_bundle, galaxy_run
from bullseye.inference.training import read_training_set

#: Six boxes of 48^3 in 96 Mpc/h, 6 PM steps: the bundle needs 3 boxes a family at least
#: and a Hartlap factor above 0 (6 boxes support 2 components).
TINY = design.DesignSpec(n_boxes=6, n_held_out=2, n_side=48, box_size=96.0, steps=6)
SETS = ("bullseye", "multipoles")


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    out = tmp_path_factory.mktemp("bundle")
    boxes = design.design_boxes(TINY)
    path, _ = design_run.run_design(TINY, out, boxes=boxes, quiet=True)
    training = read_training_set(path)
    bundle = galaxy_bundle.build_bundle(
        training, TINY, seed=0, families=("matter", "dense"), sets=SETS, max_components=2
    )
    file = galaxy_bundle.write_bundle(out / "bundle.h5", bundle)
    return out / "design", boxes, training, bundle, file


def test_one_calibration_per_family_and_set_with_the_design_setup(fitted):
    _, _, training, bundle, _ = fitted
    assert set(bundle.calibrations) == {(f, s) for f in ("matter", "dense") for s in SETS}
    for (family, name), cal in bundle.calibrations.items():
        rows = training.family == family
        assert len(cal.training.box) == rows.sum() == 6  # one row a box
        assert cal.setup.slicing_rule == rule_name()
        assert cal.setup.spectrum == "camb_planck18"
        assert cal.setup.box_volume == pytest.approx(96.0**3)
        lo, hi = cal.setup.density_range
        assert (
            lo <= training.number_density[rows].min() <= training.number_density[rows].max() <= hi
        )
        kinds = {galaxy_bundle.component_kind(n) for n in cal.training.names}
        assert kinds <= set(galaxy_bundle.STATISTIC_SETS[name])
    assert bundle.get("dense", "bullseye").parameter_names == ("omega_m", "sigma8", "nu")
    assert bundle.get("matter", "multipoles").parameter_names == ("omega_m", "sigma8")
    with pytest.raises(BullseyeError, match="no hod/joint"):
        bundle.get("hod", "joint")


def test_the_file_gives_back_the_same_predictions(fitted):
    _, _, _, bundle, file = fitted
    back = galaxy_bundle.read_bundle(file)
    assert back.design_hash == TINY.hash() and back.names == bundle.names
    for key, cal in bundle.calibrations.items():
        unit = np.random.default_rng(1).uniform(size=(5, len(cal.parameter_names)))
        for a, b in zip(cal.predict(unit), back.calibrations[key].predict(unit), strict=True):
            assert np.array_equal(a, b)


def test_the_header_is_the_bundles_own_without_a_calibration():
    shipped = resources.files("bullseye") / "data" / "galaxy_calibration_camb.h5"
    full = galaxy_bundle.read_bundle(shipped, families=["matter"], sets=["delta_phi"])
    header = galaxy_bundle.read_bundle_header(shipped)
    assert header.calibrations == {} and list(full.calibrations) == [("matter", "delta_phi")]
    assert header.design == full.design and header.design_hash == full.design_hash
    assert header.names == full.names and header.precision == full.precision
    assert header.precision["rows"]  # the shipped camb bundle carries its precision table
    old = resources.files("bullseye") / "data" / "calibration_default.h5"
    with pytest.raises(BullseyeError, match="a 0.8 calibration"):
        galaxy_bundle.read_bundle_header(old)


def test_other_files_are_refused_in_one_line(fitted, tmp_path):
    old = resources.files("bullseye") / "data" / "calibration_default.h5"
    with pytest.raises(BullseyeError, match="a 0.8 calibration") as error:
        galaxy_bundle.read_bundle(old)
    assert "\n" not in str(error.value)
    (tmp_path / "x.h5").write_text("not hdf5")
    with pytest.raises(BullseyeError, match="not a readable HDF5 file"):
        galaxy_bundle.read_bundle(tmp_path / "x.h5")


def test_a_studys_models_are_estimated_with_their_familys_calibration(fitted, tmp_path):
    run_dir, boxes, _, _, file = fitted
    config = design_run.design_study(TINY, "design", boxes)
    models = [boxes[0].label, boxes[0].draws[-1].label, boxes[0].draws[0].label]
    rows, refused, estimates = galaxy_run.estimate_study(
        run_dir, config, {"camb_planck18": file}, sets=("bullseye",), models=models
    )
    assert [r["family"] for r in rows] == ["matter", "dense"]
    assert len(refused) == 1 and "no hod/bullseye" in refused[0] and "\n" not in refused[0]
    for r in rows:
        assert r["f_lo95"] <= r["f_lo68"] <= r["f_median"] <= r["f_hi68"] <= r["f_hi95"]
        assert r["truth_omega_m"] == boxes[0].omega_m
        assert 0.0 <= r["cdf_omega_m"] <= 1.0
    path = galaxy_run.write_estimate_csv(tmp_path / "estimate.csv", rows)
    header = path.read_text().splitlines()[1].split(",")
    assert header == galaxy_run.csv_columns()


def test_a_runs_estimate_writes_its_figure_and_removes_an_earlier_estimates_pdf(fitted, tmp_path):
    run_dir, boxes, _, _, file = fitted
    output = tmp_path / "estimate" / "estimate.csv"
    args = {"models": [boxes[0].label], "output": output, "sets": ("bullseye",)}
    bundles = {"camb_planck18": file}
    result = galaxy_run.estimate_run(run_dir, bundles, pdf=True, **args)
    assert [p.name for p in result.figures] == ["posterior.png", "posterior.pdf"]
    assert (output.parent / "posterior.pdf").read_bytes().startswith(b"%PDF")
    result = galaxy_run.estimate_run(run_dir, bundles, **args)
    assert [p.name for p in result.figures] == ["posterior.png"]
    assert sorted(p.name for p in output.parent.iterdir()) == ["estimate.csv", "posterior.png"]
    assert [r["data"] for r in result.rows] == [boxes[0].label]


def test_every_component_has_one_kind_and_every_set_its_components():
    names = design_run.summary_names()
    kinds = [galaxy_bundle.component_kind(n) for n in names]
    assert (
        kinds
        == ["void_ratio"] * 4 + ["structure_ratio"] * 4 + ["delta_phi"] + ["p0", "p2", "p4"] * 2
    )
    sizes = {s: len(galaxy_bundle.set_columns(names, s)) for s in galaxy_bundle.STATISTIC_SETS}
    assert sizes == {"paths": 8, "delta_phi": 1, "bullseye": 9, "multipoles": 4, "joint": 13}
