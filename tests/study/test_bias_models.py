"""The study's models as the bias-sensitivity analysis reads them (study.bias_models)."""

from bullseye.study import bias_models
from bullseye.study import config as cfg


def _config(text, tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(text)
    return cfg.load(path)


STUDY = """
preset = "tiny"
[[models]]
name = "high"
omega_m = 1.0
seed_group = "s"
[[models]]
name = "mid"
omega_m = 0.5
seed_group = "s"
[[models]]
name = "low"
omega_m = 0.3
[[models]]
name = "tagged"
tag = {of = "high", nu = 1.0, kernel = "grid"}
[[models]]
name = "tagged_thick"
view_of = "tagged"
slicing = {thickness = 2}
[[models]]
name = "high_thick"
view_of = "high"
slicing = {thickness = 2}
[[models]]
name = "mid_thick"
view_of = "mid"
slicing = {thickness = 2}
"""


def test_tagged_models_get_the_untagged_parent_of_the_same_particles_and_slicing(tmp_path):
    config = _config(STUDY, tmp_path)
    by_name = {v.name: v for v in bias_models.variants(config)}
    assert by_name["tagged"].parent == "high" and by_name["tagged"].kernel == "grid"
    assert by_name["tagged_thick"].parent == "high_thick"  # the view of high at thickness 2
    assert by_name["tagged_thick"].slicing == (0.5, 2) and by_name["tagged"].slicing == (0.5, 1)
    assert by_name["high"].parent is None and by_name["mid_thick"].parent is None


def test_references_are_the_extreme_omegas_of_each_slicing_with_their_pairing(tmp_path):
    config = _config(STUDY, tmp_path)
    refs = {r.slicing: r for r in bias_models.references(config)}
    thin, thick = refs[(0.5, 1)], refs[(0.5, 2)]
    assert (thin.high, thin.low, thin.omega_high, thin.omega_low) == ("high", "low", 1.0, 0.3)
    assert not thin.paired  # low has its own seeds
    assert (thick.high, thick.low, thick.omega_low) == ("high_thick", "mid_thick", 0.5)
    assert thick.paired  # views of one seed group


def test_b_values_come_from_the_bias_records_and_views_share_them(tmp_path):
    from bullseye.study.tasks import plan

    config = _config(STUDY, tmp_path)
    tasks = plan(config)
    records = {
        name: {"result": {"b_sigma8": 1.5 + t.params["realization"], "nu": 1.0}}
        for name, t in tasks.items()
        if t.kind == "bias"
    }
    b = bias_models.b_values(config, tasks, records)
    assert b == {"tagged": {0: 1.5}, "tagged_thick": {0: 1.5}}
    inputs = bias_models.bias_study_inputs(config, tasks, records)
    assert inputs is not None and inputs[3] == (0.5, 1)


def test_no_bias_study_without_a_lever_arm(tmp_path):
    config = _config(
        'preset = "tiny"\n[[models]]\nname = "high"\nomega_m = 1.0\n'
        '[[models]]\nname = "t"\ntag = {of = "high"}\n',
        tmp_path,
    )
    assert bias_models.bias_study_inputs(config, {}, {}) is None
