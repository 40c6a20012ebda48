"""The galaxy calibration's design: Sobol boxes, tracer draws, held-out set, declaration."""

import math

import numpy as np
import pytest
from scipy.stats import qmc

from bullseye._errors import BullseyeError
from bullseye.inference import design
from bullseye.inference.design_run import design_study

SPEC = design.DesignSpec()


@pytest.fixture(scope="module")
def boxes():
    return design.all_boxes(SPEC)


def _unit(points, spec=SPEC):
    ranges = [spec.omega_m_range, spec.sigma8_range]
    return np.array([[(p[i] - r[0]) / (r[1] - r[0]) for i, r in enumerate(ranges)] for p in points])


def test_design_meets_the_issues_sizes_and_priors(boxes):
    design_boxes, held_out = boxes["design"], boxes["held_out"]
    assert len(design_boxes) >= 200 and len(held_out) >= 120
    assert all(len(b.draws) >= 4 for b in design_boxes)
    assert (SPEC.n_side, SPEC.box_size, SPEC.spectrum) == (128, 170.667, "camb_planck18")
    for b in design_boxes + held_out:
        assert 0.15 <= b.omega_m <= 1.0 and 0.6 <= b.sigma8 <= 1.1
        for d in b.draws:
            prior = dict(SPEC.hod_prior if d.family == "hod" else SPEC.lagrangian_prior)
            assert all(prior[k][0] <= v <= prior[k][1] for k, v in d.params)
            if d.family == "dense":
                assert d.number_density is None  # every tag, as the default run's
            else:
                assert 2e-4 <= d.number_density <= 1e-3
    families = [d.family for b in design_boxes for d in b.draws]
    assert families.count("hod") == 400 and families.count("dense") == 200


def test_design_is_space_filling_beyond_random(boxes):
    # Scrambled Sobol: its centred L2 discrepancy is below every one of 20 uniform random
    # sets of the same size (a random set's is about twice a Sobol set's at n = 200).
    unit = _unit([(b.omega_m, b.sigma8) for b in boxes["design"]])
    sobol = qmc.discrepancy(unit)
    rng = np.random.default_rng(1)
    randoms = [qmc.discrepancy(rng.random(unit.shape)) for _ in range(20)]
    assert sobol < min(randoms)


def test_design_is_reproducible_from_its_seed():
    again = design.all_boxes(design.DesignSpec())
    assert again == design.all_boxes(SPEC)
    other = design.design_boxes(design.DesignSpec(seed=27))
    assert other[0].omega_m != design.design_boxes(SPEC)[0].omega_m
    assert design.DesignSpec(seed=27).hash() != SPEC.hash()


def test_every_box_has_its_own_seed(boxes):
    # No common random numbers: the simulation seeds of all roles are distinct.
    seeds = []
    for role, items in boxes.items():
        config = design_study(SPEC, role, items)
        seeds += [config.seed_for(b.label, r) for b in items for r in range(b.realizations)]
    assert len(seeds) == 200 + 120 + 60
    assert len(set(seeds)) == len(seeds)


def test_held_out_truths_are_not_design_or_earlier_points(boxes):
    taken = _unit(
        [(b.omega_m, b.sigma8) for b in boxes["design"]] + list(design.EARLIER_VALIDATION_POINTS)
    )
    for b in boxes["held_out"]:
        distance = np.max(np.abs(taken - _unit([(b.omega_m, b.sigma8)])), axis=1)
        assert distance.min() >= design.MIN_SEPARATION
        assert len(b.draws) == 1


def test_held_out_truths_follow_the_flat_prior(boxes):
    # SBC needs truths from the prior: each coordinate uniform by Kolmogorov-Smirnov (p > 0.01
    # fails 1% of seeds; this seed's p values are fixed by the declared design).
    from scipy.stats import kstest

    unit = _unit([(b.omega_m, b.sigma8) for b in boxes["held_out"]])
    assert kstest(unit[:, 0], "uniform").pvalue > 0.01
    assert kstest(unit[:, 1], "uniform").pvalue > 0.01


def test_shipped_declaration_is_the_regenerated_design():
    spec = design.check_declaration()
    assert spec == SPEC
    _, declared_hash, rows = design.read_declaration()
    assert declared_hash == SPEC.hash() and len(rows) == 120


def test_a_changed_declaration_is_refused(tmp_path):
    text = design.declaration_text(SPEC)
    changed = tmp_path / "seed.toml"
    changed.write_text(text.replace("seed = 26", "seed = 27"))
    with pytest.raises(BullseyeError, match="design changed after it was declared"):
        design.check_declaration(changed)
    first = design.held_out_boxes(SPEC)[0]
    moved = tmp_path / "moved.toml"
    moved.write_text(text.replace(repr(first.omega_m), repr(first.omega_m + 0.01), 1))
    with pytest.raises(BullseyeError, match="h000 differs from its regeneration"):
        design.check_declaration(moved)


@pytest.mark.parametrize(
    "data, words",
    [
        ({"n_boxes": 0}, "design.n_boxes: a positive integer"),
        ({"omega_m_range": [1.0, 0.15]}, "low < high"),
        ({"density_range": [0.0, 1e-3]}, "n_g must be positive"),
        ({"spectrum": "eh98"}, "camb_planck18 or bbks"),
        ({"boxes": 3}, "design.boxes: not a design key"),
        ({"hod_prior": {"alpha": [0.7, 1.3]}}, "design.hod_prior: a table of exactly"),
        ({"hod_draws": 0, "lagrangian_draws": 0, "dense_draws": 0}, "at least one tracer"),
    ],
)
def test_bad_design_is_one_line(data, words):
    with pytest.raises(BullseyeError, match=words):
        design.spec_from_dict(data)


def test_sobol_prefix_keeps_the_first_points():
    # n need not be a power of 2: the first n of the next power, the same points for any n.
    assert np.array_equal(design._sobol(2, 200, 5)[:100], design._sobol(2, 100, 5))
    assert math.isclose(design._sobol(1, 256, 5)[:, 0].mean(), 0.5, abs_tol=0.01)
