import dataclasses
import json

import pytest

from bullseye import BullseyeError
from bullseye.inference.setup import RTOL, Setup, compare, setup_of, setup_of_slices
from bullseye.study import config as config_module


def test_paper_boxes_against_a_quick_calibration_name_the_box_side():
    quick = setup_of(config_module.preset("quick"), "high", [0.42])
    paper = setup_of(config_module.preset("paper"), "high", [0.42])
    lines = compare(quick, paper)
    assert "box side: data 341.333 Mpc/h, calibration 170.667 Mpc/h" in lines
    assert "particles per side: data 256, calibration 128" in lines
    assert all("\n" not in line for line in lines)
    # 341.333 / 256 and 170.667 / 128 differ by 2.9e-6 relative: above the tolerance
    assert any(line.startswith("cell size: data 1.333332") for line in lines)
    assert compare(quick, quick) == []


def test_boxes_at_another_epoch_are_refused_and_older_setups_read_as_today():
    # a run stopped at a survey's epoch ([simulation] a_end) is not the calibration's a = 1
    data = config_module.from_dict({"preset": "quick", "simulation": {"a_end": 0.9}})
    today = setup_of(config_module.preset("quick"), "high", [0.42])
    assert today.scale_factor == 1.0
    assert compare(today, setup_of(data, "high", [0.42])) == [
        "epoch a of the boxes: data 0.9, calibration 1"
    ]
    old = today.to_dict()
    del old["scale_factor"]  # a calibration written before the epoch was recorded
    assert Setup.from_dict(old) == today


def test_tolerance_edge():
    cal = Setup(tracer_density=(0.05, 0.5))
    inside = dataclasses.replace(cal, box_size=cal.box_size * (1 + 0.9 * RTOL))
    outside = dataclasses.replace(cal, box_size=cal.box_size * (1 + 1.1 * RTOL))
    assert compare(cal, inside) == []
    assert [line.split(":")[0] for line in compare(cal, outside)] == ["box side"]


def test_tracer_density_must_lie_in_the_calibration_range():
    cal = Setup(tracer_density=(0.05, 0.5))
    assert compare(cal, dataclasses.replace(cal, tracer_density=(0.42, 0.42))) == []
    assert compare(cal, dataclasses.replace(cal, tracer_density=(0.01, 0.01))) == [
        "tracer density: data 0.01 per (Mpc/h)^3, calibration 0.05 to 0.5 per (Mpc/h)^3"
    ]


def test_the_data_may_measure_more_than_the_calibration_uses():
    cal = Setup(tracer_density=(0.05, 0.5))
    more = dataclasses.replace(
        cal, spaces=("real", "redshift"), filling_factors=(0.05, 0.075, 0.1, 0.15, 0.2)
    )
    assert compare(cal, more) == []
    fewer = dataclasses.replace(cal, filling_factors=(0.1, 0.2), spaces=("real",))
    assert [line.split(":")[0] for line in compare(cal, fewer)] == ["spaces", "filling factors"]


def test_unknown_quantities_are_refused_unless_skipped():
    cal = Setup(tracer_density=(0.05, 0.5))
    slices = dataclasses.replace(cal, pm_steps=None, tracer_density=None)
    assert compare(cal, slices) == [
        "PM steps: data unknown, calibration 30",
        "tracer density: data unknown, calibration 0.05 to 0.5 per (Mpc/h)^3",
    ]
    assert compare(cal, slices, unknown="skip") == []


def test_dict_round_trip_through_json():
    setup = setup_of(config_module.preset("quick"), "high", [0.1, 0.42])
    assert setup.tracer_density == (0.1, 0.42)
    assert Setup.from_dict(json.loads(json.dumps(setup.to_dict()))) == setup
    with pytest.raises(BullseyeError, match="unknown key"):
        Setup.from_dict({**setup.to_dict(), "colour": "red"})


def test_slice_files_record_their_slicing(tiny_study):
    run_dir, config = tiny_study
    paths = [run_dir / f"slices/high_redshift_{a}_r0.h5" for a in "xyz"]
    from_files = setup_of_slices(paths, path_stride=2, filling_factors=(0.05, 0.1, 0.15, 0.2))
    study = setup_of(config, "high")
    assert compare(study, from_files, unknown="skip") == []
    assert compare(study, from_files)[0] == "particles per side: data unknown, calibration 48"


def test_a_calibration_on_lagrangian_tags_refuses_other_tracer_kinds_in_one_line():
    cal = Setup(tracer_density=(0.05, 0.5), tracer_kind="lagrangian")
    for kind in ("hod", "fof", "density"):
        data = dataclasses.replace(cal, tracer_kind=kind)
        assert compare(cal, data) == [f"tracer kind: data {kind}, calibration lagrangian"]
    # all particles are the nu -> -infinity limit of the tags: taken, density range aside
    assert compare(cal, dataclasses.replace(cal, tracer_kind="particles")) == []
    # the robustness study estimates other kinds on purpose
    assert compare(cal, dataclasses.replace(cal, tracer_kind="hod"), tracer_kind=False) == []


def test_a_setup_without_a_kind_is_lagrangian_and_hod_parameters_are_not_compared():
    legacy = Setup.from_dict({k: v for k, v in Setup().to_dict().items() if k != "tracer_kind"})
    assert legacy.tracer_kind is None
    hod = dataclasses.replace(legacy, tracer_kind="hod", tracer_density=(1e-3, 1e-3))
    hod_cal = dataclasses.replace(hod, tracer_density=(2e-4, 2e-3))
    assert compare(legacy, dataclasses.replace(legacy, tracer_kind="lagrangian")) == []
    assert compare(legacy, dataclasses.replace(hod, tracer_density=None)) == [
        "tracer kind: data hod, calibration lagrangian"
    ]
    # a calibration on HOD galaxies takes HOD data of any occupation parameters inside its
    # n_g range, and refuses an n_g outside it
    assert compare(hod_cal, hod) == []
    outside = dataclasses.replace(hod, tracer_density=(1e-2, 1e-2))
    assert [line.split(":")[0] for line in compare(hod_cal, outside)] == ["tracer density"]


def test_a_study_model_records_its_tracer_kind():
    quick = config_module.preset("quick")
    assert setup_of(quick, "high").tracer_kind == "particles"
    assert setup_of(quick, "high_biased").tracer_kind == "lagrangian"


def test_a_grid_of_tags_and_all_particles_records_lagrangian_and_refuses_a_mix():
    from bullseye.inference.setup import common_tracer_kind

    assert common_tracer_kind(["particles", "lagrangian", "particles"]) == "lagrangian"
    assert common_tracer_kind(["particles"]) == "particles"
    assert common_tracer_kind(["hod", "hod"]) == "hod"
    assert common_tracer_kind([None, "lagrangian"]) == "lagrangian"
    with pytest.raises(BullseyeError, match="tracer kinds differ: hod, lagrangian"):
        common_tracer_kind(["lagrangian", "hod"])


def test_the_shipped_calibration_predates_the_kind_and_is_read_as_lagrangian():
    from bullseye.inference.calibration import default_calibration_path, read_calibration

    shipped = read_calibration(default_calibration_path()).setup
    assert shipped.tracer_kind is None
    tags = dataclasses.replace(shipped, tracer_kind="lagrangian")
    assert compare(shipped, tags) == []
    assert compare(shipped, dataclasses.replace(shipped, tracer_kind="particles")) == []
    assert compare(shipped, dataclasses.replace(shipped, tracer_kind="hod")) == [
        "tracer kind: data hod, calibration lagrangian"
    ]


def test_estimate_refuses_a_run_directorys_model_of_another_kind_before_measuring(tmp_path):
    from types import SimpleNamespace

    from bullseye.inference.estimate import run_dir_datasets

    models = [
        {"name": "high", "omega_m": 1.0},
        {"name": "tags", "tag": {"of": "high", "nu": 1.0}},
        {"name": "dense", "tracers": {"of": "high", "kind": "density", "fraction": 0.2}},
    ]
    config = config_module.from_dict({"models": models}, base=config_module.preset("tiny"))
    (tmp_path / "config.toml").write_text(config_module.to_toml(config))
    assert setup_of(config, "dense").tracer_kind == "density"
    calibration = SimpleNamespace(setup=setup_of(config, "tags"))
    # refused from the config alone: no summary is measured (the run directory is empty)
    with pytest.raises(BullseyeError) as info:
        run_dir_datasets(tmp_path, calibration, models=["dense"])
    assert str(info.value) == (
        "dense: the calibration does not apply: tracer kind: data density, calibration lagrangian"
    )


@pytest.mark.parametrize("spectrum", ["camb_planck18", "bbks"])
def test_a_snapshot_reads_as_the_spectrum_it_was_simulated_with(tmp_path, spectrum):
    # bullseye's runs write gamma and n_s whatever the spectrum, and the spectrum only when
    # it is not BBKS's: a gamma beside spectrum = camb_planck18 is no BBKS shape
    import h5py

    base = config_module.preset("tiny")
    simulated = {"name": "sim", "omega_m": 0.3, "omega_lambda": 0.7, "spectrum": spectrum}
    config = config_module.from_dict({"models": [simulated]}, base=base)
    sim, own = config.simulation, config.model("sim").particles
    path = tmp_path / "snapshot.h5"
    with h5py.File(path, "w") as f:
        f.attrs.update(
            {"box_size": sim.box_size, "n_side": sim.n_side, "steps": sim.steps}
            | {"a_start": sim.a_start, "omega_m": 0.3, "omega_lambda": 0.7}
            | {"gamma": own.gamma, "n_s": own.n_s}
            | ({} if spectrum == "bbks" else {"spectrum": spectrum})
        )
    snapshot = {"name": "data", "snapshots": [str(path)]}
    config = config_module.from_dict({"models": [simulated, snapshot]}, base=base)
    read, made = setup_of(config, "data"), setup_of(config, "sim")
    assert read.spectrum == made.spectrum == spectrum
    assert read.gamma == made.gamma == (own.gamma if spectrum == "bbks" else None)
    assert compare(made, read, unknown="skip", tracer_kind=False) == []
