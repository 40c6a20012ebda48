"""The calibration grid and held-out boxes expand into studies with the promised seeds."""

import pytest

from bullseye import BullseyeError
from bullseye.inference import grid
from bullseye.study.tasks import plan


def _write(tmp_path, text):
    path = tmp_path / "calibration.toml"
    path.write_text(text)
    return path


def test_the_default_grid_is_the_issues_minimum():
    spec = grid.load_spec()
    g = spec.grid
    assert set(g.omega_m) >= {0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0}
    assert set(g.sigma8) >= {0.75, 0.93, 1.1}
    assert len(g.nu) >= 3 and g.realizations >= 10
    config = grid.calibration_config(spec)
    simulated = [m for m in config.models if m.tag is None]
    # every node, and the anchor (40 independent boxes at one central node)
    assert len(simulated) == len(g.omega_m) * len(g.sigma8) + 1
    assert len(config.models) == len(simulated) * (1 + len(g.nu))
    anchor = config.model(grid.node_name(spec.anchor.omega_m, spec.anchor.sigma8, prefix="an"))
    assert (anchor.omega_m, anchor.sigma8) in {(m.omega_m, m.sigma8) for m in simulated[:-1]}
    assert config.realizations_of(anchor.name) == spec.anchor.realizations >= 40
    # the paper's cell: 1.333 Mpc/h
    assert config.simulation.box_size / config.simulation.n_side == pytest.approx(4 / 3, 1e-3)
    for m in simulated:
        assert m.omega_lambda == pytest.approx(1 - m.omega_m)  # flat by default


def test_held_out_seeds_never_appear_in_the_calibration():
    spec = grid.load_spec()
    calibration, held_out = grid.calibration_config(spec), grid.held_out_config(spec)
    seeds = {
        calibration.seed_for(m.name, r)
        for m in calibration.models
        if m.tag is None
        for r in range(calibration.realizations_of(m.name))
    }
    held = {
        held_out.seed_for(m.name, r)
        for m in held_out.models
        if m.tag is None
        for r in range(held_out.realizations_of(m.name))
    }
    assert len(held) >= 100 and not seeds & held
    # common random numbers: every node of the grid starts from the same seeds
    per_node = {
        m.name: [calibration.seed_for(m.name, r) for r in range(spec.grid.realizations)]
        for m in calibration.models
        if m.tag is None and m.group == spec.grid.seed_group
    }
    assert len(per_node) == len(spec.grid.omega_m) * len(spec.grid.sigma8)
    assert len({tuple(v) for v in per_node.values()}) == 1
    # the anchor's boxes: each its own seed, none a grid's or a held-out box's
    anchor = [m for m in calibration.models if m.tag is None and m.group == spec.anchor.seed_group]
    anchor_seeds = {
        calibration.seed_for(anchor[0].name, r) for r in range(spec.anchor.realizations)
    }
    assert len(anchor) == 1 and len(anchor_seeds) == spec.anchor.realizations
    assert not anchor_seeds & set(per_node[next(iter(per_node))]) and not anchor_seeds & held
    # the anchor sets (retired held-out sets): independent of all of these and of each other
    taken = seeds | held
    for anchor_set in spec.anchor_sets:
        study = grid.anchor_set_config(spec, anchor_set)
        own = {
            study.seed_for(m.name, r)
            for m in study.models
            if m.tag is None
            for r in range(study.realizations_of(m.name))
        }
        assert len(own) == len(study.model_names) // (1 + len(anchor_set.nu)) * 17
        assert not own & taken
        taken |= own


def test_an_anchor_set_is_the_held_out_study_it_was():
    """A retired held-out set's run directory is its anchor set's: same config hash."""
    import dataclasses

    spec = grid.load_spec()
    assert [s.seed_group for s in spec.anchor_sets] == ["held_out", "held_out_2"]
    for anchor_set in spec.anchor_sets:
        as_held_out = dataclasses.replace(spec, held_out=anchor_set)
        assert (
            grid.anchor_set_config(spec, anchor_set).hash()
            == grid.held_out_config(as_held_out).hash()
        )
    assert grid.anchor_set_dir("cal", spec.anchor_sets[1]).as_posix() == (
        "cal/anchor_sets/held_out_2"
    )


def test_held_out_parameters_are_off_the_grid():
    spec = grid.load_spec()
    assert not set(spec.held_out.omega_m) & set(spec.grid.omega_m)
    assert not set(spec.held_out.sigma8) & set(spec.grid.sigma8)
    tagged = [m for m in grid.held_out_config(spec).models if m.tag is not None]
    # two levels per node: fixed nu (b about 1.3 and 2.0), or the b themselves
    levels = spec.held_out.nu or spec.held_out.b
    key = (lambda m: m.tag.nu) if spec.held_out.nu else (lambda m: m.tag.target_bias)
    assert {key(m) for m in tagged} == set(levels)


def test_an_open_grid_has_no_lambda(tmp_path):
    path = _write(tmp_path, '[grid]\nomega_m = [0.3, 1.0]\nsigma8 = [0.9]\nbackground = "open"\n')
    config = grid.calibration_config(grid.load_spec(path))
    assert all(m.omega_lambda == 0.0 for m in config.models if m.tag is None)
    assert len(plan(config)) > 0


@pytest.mark.parametrize(
    "text, message",
    [
        ("[grid]\nomega_m = [0.3, 1.5]\n", "grid.omega_m: 1.5 is outside"),
        ("[grid]\nbackground = 'closed'\n", "grid.background: expected flat or open"),
        ("[grid]\nrealizations = 1\n", "grid.realizations: at least 2"),
        ("[grid]\nsize = 3\n", "grid.size: unknown key"),
        ("[held_out]\nseed_group = 'calibration'\n", "held_out.seed_group: must differ"),
        ("[[models]]\nname = 'x'\n", "a calibration config sets [grid]"),
        ("[grid\n", "not valid TOML"),
        (
            "[anchor]\nomega_m = 0.35\nsigma8 = 0.93\n",
            "anchor: Omega_m 0.35, sigma8 0.93 is not a node",
        ),
        ("[anchor]\nsigma8 = 0.93\n", "anchor.omega_m: missing"),
        ("[anchor]\nomega_m = 0.4\nsigma8 = 0.93\nrealizations = 1\n", "at least 2"),
        (
            "[anchor]\nomega_m = 0.4\nsigma8 = 0.93\nseed_group = 'calibration'\n",
            "anchor.seed_group: must differ",
        ),
        ("[[anchor_sets]]\nomega_m = [0.35]\n", "anchor_sets[0].seed_group: missing"),
        (
            "[[anchor_sets]]\nseed_group = 'a'\n[[anchor_sets]]\nseed_group = 'a'\n",
            "anchor_sets[1].seed_group: 'a' is taken",
        ),
        ("[[anchor_sets]]\nseed_group = 'held_out'\n", "anchor_sets[0].seed_group: 'held_out'"),
        ("[[anchor_sets]]\nseed_group = 'x'\nsize = 2\n", "anchor_sets[0].size: unknown key"),
        ("anchor_sets = 3\n", "anchor_sets: expected"),
    ],
)
def test_bad_calibration_configs_are_one_line(tmp_path, text, message):
    with pytest.raises(BullseyeError, match=message.replace("[", r"\[")) as info:
        grid.load_spec(_write(tmp_path, text))
    assert "\n" not in str(info.value)
