"""A study's models as galaxy-calibration data: which family each is, and one-line refusals."""

import pytest

from bullseye._errors import BullseyeError
from bullseye.inference import galaxy_data
from bullseye.inference.design import DesignSpec, spectrum_label
from bullseye.study import config as cfg


def _config(models, **simulation):
    data = {"preset": "quick", "models": models}
    if simulation:
        data["simulation"] = simulation
    return cfg.from_dict(data)


FLAT = {"name": "box", "omega_m": 0.3, "omega_lambda": 0.7}


def test_the_default_runs_models_are_matter_and_dense_tags():
    config = cfg.from_dict({"preset": "quick"})
    families = {m: galaxy_data.model_family(config.model(m)) for m in config.model_names}
    assert families == {
        "high": ("matter", {}),
        "high_biased": ("dense", {"nu": 1.0}),
        "low": ("matter", {}),
    }
    settings = galaxy_data.particles_of(config.model("high"), config)["settings"]
    galaxy_data.check_settings(settings, DesignSpec())  # the design's boxes are the quick ones


def test_tracer_kinds_map_to_their_family_or_are_refused_in_one_line():
    models = [
        FLAT,
        {"name": "hod", "tracers": {"of": "box", "kind": "hod_scaled", "number_density": 5e-4}},
        {"name": "lag", "tracers": {"of": "box", "kind": "lagrangian", "number_density": 5e-4}},
        {"name": "tags", "tracers": {"of": "box", "kind": "lagrangian", "nu": 1.5}},
        {"name": "dens", "tracers": {"of": "box", "kind": "density", "number_density": 5e-4}},
    ]
    config = _config(models)
    family = {m: galaxy_data.model_family(config.model(m))[0] for m in ("hod", "lag", "tags")}
    assert family == {"hod": "hod", "lag": "lagrangian", "tags": "dense"}
    assert galaxy_data.model_family(config.model("hod"))[1]["log_m1_offset"] == 1.0
    with pytest.raises(BullseyeError, match="kind 'density' have no calibration") as error:
        galaxy_data.model_family(config.model("dens"))
    assert "\n" not in str(error.value)


def test_open_models_and_other_boxes_are_refused(tmp_path):
    config = _config([{"name": "open", "omega_m": 0.3, "omega_lambda": 0.0}])
    with pytest.raises(BullseyeError, match="calibration is of flat models"):
        galaxy_data.model_data(tmp_path, config, "open")
    small = _config([FLAT], n_side=64)
    settings = galaxy_data.particles_of(small.model("box"), small)["settings"]
    with pytest.raises(BullseyeError, match="simulation.n_side = 64, the calibration's boxes"):
        galaxy_data.check_settings(settings, DesignSpec())
    # boxes stopped at a survey's epoch are not the calibration's a = 1 ones
    earlier = _config([FLAT], a_end=0.9)
    settings = galaxy_data.particles_of(earlier.model("box"), earlier)["settings"]
    with pytest.raises(BullseyeError, match="simulation.a_end = 0.9, the calibration's boxes"):
        galaxy_data.check_settings(settings, DesignSpec())


def test_spectrum_labels_tell_the_shapes_apart():
    assert spectrum_label("camb_planck18") == "camb_planck18"
    assert spectrum_label("bbks") == "bbks gamma 0.225 n_s 1"
    assert spectrum_label("bbks", gamma=0.25) != spectrum_label("bbks")
