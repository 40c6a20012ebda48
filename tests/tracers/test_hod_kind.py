"""The ``hod`` kind (runs once the halos branch is merged: bullseye.tracers.halos and
hod): the registry's draw is populate()'s, a solved log M_min gives the wanted mean
density over the catalogue, the same seed the same galaxies, and the example config of
HOD galaxies runs at a tiny size."""

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest

from bullseye.sim.cosmology import Cosmology
from bullseye.sim.pm import SimulationConfig, simulate
from bullseye.tracers import make_tracers

halos_module = pytest.importorskip("bullseye.tracers.halos")
hod = pytest.importorskip("bullseye.tracers.hod")
hod_kind = pytest.importorskip("bullseye.tracers.hod_kind")

EXAMPLES = Path(__file__).parents[2] / "examples"


@pytest.fixture(scope="module")
def box():
    # 48^3 particles in 64 Mpc/h: the quick preset's 1.333 Mpc/h spacing, so its halos
    # of 20 particles and more (about 1e-3 (h/Mpc)^3, a few hundred in the box)
    config = SimulationConfig(n_side=48, box_size=64.0, seed=11, steps=8, a_start=0.05)
    snapshot = simulate(Cosmology(omega_m=0.3, omega_lambda=0.7, sigma8=0.9), config)
    return snapshot, halos_module.find_halos(snapshot)


def _expected_count(halos, params):
    mean = hod.mean_occupation(halos.mass, params)
    mean = np.sum(mean, axis=0) if isinstance(mean, tuple) else np.asarray(mean)
    return float(np.sum(mean))


def test_the_registry_draws_what_populate_draws_with_the_same_seed(box):
    snapshot, halos = box
    got = make_tracers(snapshot, "hod", seed=4, halos=halos)
    want = hod.populate(halos, hod.HODParameters(**hod_kind.HOD_DEFAULTS), np.random.default_rng(4))
    np.testing.assert_array_equal(got.position, want.position)
    np.testing.assert_array_equal(got.velocity, want.velocity)
    again = make_tracers(snapshot, "hod", seed=4, halos=halos)
    np.testing.assert_array_equal(got.position, again.position)
    # without a catalogue the kind finds the halos itself, with the same finder
    found = make_tracers(snapshot, "hod", seed=4)
    np.testing.assert_array_equal(found.position, got.position)


def test_a_solved_log_m_min_gives_the_wanted_mean_density(box):
    snapshot, halos = box
    n_g = 5e-4  # (h/Mpc)^3: about 131 galaxies in the 64 Mpc/h box
    volume = 64.0**3
    counts = []
    for seed in range(20):
        t = make_tracers(snapshot, "hod", seed=seed, number_density=n_g, halos=halos)
        counts.append(t.n_tracers)
    solved = t.provenance["log_m_min_used"]
    params = dataclasses.replace(hod.HODParameters(**hod_kind.HOD_DEFAULTS), log_m_min=solved)
    # the analytic mean over the catalogue is the wanted density (solver tolerance 1%)
    assert _expected_count(halos, params) / volume == pytest.approx(n_g, rel=0.01)
    # 20 draws: their mean count within 5 Poisson sigma of sum <N(M)> (the centrals are
    # Bernoulli, narrower than Poisson, so this bound is loose on their side)
    expected = _expected_count(halos, params)
    assert abs(np.mean(counts) - expected) < 5 * np.sqrt(expected / len(counts))
    assert t.provenance["kind"] == "hod" and t.provenance["number_density_h3_mpc3"] == n_g


@pytest.mark.slow
def test_the_example_of_hod_galaxies_runs_at_a_tiny_size(tmp_path):
    from bullseye.study import config as cfg
    from bullseye.study import pipeline, tables
    from bullseye.tracers import read_tracers

    data = tomllib.loads((EXAMPLES / "hod_galaxies.toml").read_text())
    data["preset"] = "tiny"
    for model in data["models"]:  # the tiny box's few halos: satellites alone give ~6e-4
        if "tracers" in model:
            model["tracers"]["number_density"] = 1e-3
    config = cfg.from_dict(data, base_dir=EXAMPLES)
    manifest = pipeline.run(config, tmp_path / "run", quiet=True)
    # one FoF per snapshot, read by each galaxy model's draw
    assert manifest["stages"]["halos"]["ran"] == 2
    assert manifest["stages"]["tracers"]["ran"] == 2
    galaxies = read_tracers(tmp_path / "run" / "tracers/high_galaxies_r0.h5")
    assert galaxies.provenance["kind"] == "hod" and galaxies.n_tracers > 0
    rows = tables.read_csv(tmp_path / "run" / "slice_results.csv")
    assert {"high_galaxies", "low_galaxies"} <= {r["model"] for r in rows}


def test_the_cli_writes_the_same_hod_galaxies_as_python(box, tmp_path):
    from bullseye.cli import main
    from bullseye.snapshots.format import write_snapshot
    from bullseye.tracers import read_tracers

    snapshot, halos = box
    write_snapshot(tmp_path / "snap.h5", snapshot)
    argv = ["tracers", str(tmp_path / "snap.h5"), "--kind", "hod", "--number-density", "5e-4"]
    argv += ["--param", "alpha=1.1", "--seed", "3", "--out", str(tmp_path / "g.h5")]
    assert main(argv) == 0
    got = read_tracers(tmp_path / "g.h5")
    want = make_tracers(snapshot, "hod", seed=3, number_density=5e-4, halos=halos, alpha=1.1)
    np.testing.assert_array_equal(got.position, want.position)
    assert got.provenance["log_m_min_used"] == want.provenance["log_m_min_used"]


def test_an_assembly_biased_draw_solves_log_m_min_with_its_environment(box):
    # the decorated HOD's mean density depends on the environment split; the solve must
    # see it (it raised before: the environment was measured only after the solve)
    snapshot, halos = box
    n_g = 5e-4
    drawn = make_tracers(
        snapshot, "hod", seed=3, number_density=n_g, halos=halos, a_cen=0.5, a_sat=0.5
    )
    params = hod.HODParameters(
        **{**hod_kind.HOD_DEFAULTS, "a_cen": 0.5, "a_sat": 0.5},
    )
    params = dataclasses.replace(params, log_m_min=drawn.provenance["log_m_min_used"])
    environment = hod.halo_environment(snapshot, halos)
    # brentq's 1e-10 dex on log M_min: the density is met far below 1e-6
    assert hod.expected_number_density(halos, params, environment) == pytest.approx(n_g, rel=1e-6)
