"""The shipped galaxy calibration, loaded and used on held-out boxes it never saw.

The rows are the first 12 HOD draws of the declared held-out set (tests/data: the training
rows `bullseye design run --role held_out` wrote), each estimated alone.
"""

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from bullseye.fields.slicing_rule import rule_name
from bullseye.inference import design
from bullseye.inference.challenge import true_outputs
from bullseye.inference.galaxy_bundle import read_bundle, select_components, set_columns
from bullseye.inference.galaxy_estimate import estimate
from bullseye.inference.mock_challenge import prior_widths
from bullseye.inference.training import read_training_set

HELD_OUT = Path(__file__).parent.parent / "data" / "galaxy_held_out_camb.h5"
BOXES = 12


@pytest.fixture(scope="module")
def shipped():
    bundle = read_bundle(resources.files("bullseye") / "data" / "galaxy_calibration_camb.h5")
    return bundle, read_training_set(HELD_OUT)


def _estimates(bundle, held, name):
    cal = bundle.get("hod", name)
    part = select_components(held, set_columns(held.names, name))
    hod = part.rows(part.family == "hod")
    rows = hod.rows(np.arange(len(hod.box)) < BOXES)
    volume = np.full(BOXES, cal.setup.box_volume)
    found = estimate(cal, rows.values, rows.number_density, volume, 3, "hod", rule_name())
    truth = true_outputs(rows.omega_m, rows.sigma8)["f"]
    cdf = np.array([e.cdf("f", t) for e, t in zip(found, truth, strict=True)])
    widths = np.array([e.summary()["f"]["hi68"] - e.summary()["f"]["lo68"] for e in found])
    prior = prior_widths(cal, float(np.median(rows.number_density)))["f"]
    return cdf, np.median(widths), prior


def test_the_shipped_bundle_is_the_declared_designs(shipped):
    bundle, held = shipped
    assert bundle.design_hash == design.check_declaration(None).hash()
    assert held.provenance["design_hash"] == bundle.design_hash
    assert {f for f, _ in bundle.calibrations} == {"hod", "lagrangian", "dense", "matter"}
    assert bundle.precision["rows"] and bundle.precision["answer"]


def test_the_multipoles_cover_the_held_out_truths_and_carry_information(shipped):
    cdf, width, prior = _estimates(*shipped, "multipoles")
    # at most 2 of 12 truths outside their 95% intervals (binomial: 2% chance of 3 or more
    # for a calibrated estimator; every truth inside its 98% interval, 0.9.0's test, fails
    # a calibrated one 21% of the time)
    outside = int(np.sum((cdf < 0.025) | (cdf > 0.975)))
    assert outside <= 2, cdf
    inside = int(np.sum(np.abs(cdf - 0.5) <= 0.34))
    assert 5 <= inside <= 11, inside  # 68% of 12: 8.2 +- 3.2 (binomial 2 sigma)
    assert width < 0.7 * prior  # informative: narrower than the prior's 68% width


def test_the_bullseye_alone_carries_almost_nothing_at_galaxy_densities(shipped):
    """docs/estimate.md: at n_g 2e-4 to 1e-3 (h/Mpc)^3 under the slicing rule, the path
    ratios do not follow Omega_m; the posterior of f is nearly the prior."""
    cdf, width, prior = _estimates(*shipped, "bullseye")
    assert int(np.sum((cdf < 0.025) | (cdf > 0.975))) <= 2, cdf  # as above
    assert width > 0.8 * prior


def test_an_estimate_is_the_same_to_the_last_bit_on_one_or_two_blas_threads(shipped):
    """Reproducible whatever the thread count (the estimate fixes its own BLAS threads):
    the summaries of 3 held-out draws, equal as floats, not within a tolerance."""
    from threadpoolctl import threadpool_limits

    bundle, held = shipped
    cal = bundle.get("hod", "joint")
    part = select_components(held, set_columns(held.names, "joint"))
    hod = part.rows(part.family == "hod")
    rows = hod.rows(np.arange(len(hod.box)) < 3)
    volume = np.full(3, cal.setup.box_volume)
    found = []
    for threads in (1, 2):
        with threadpool_limits(threads):
            estimates = estimate(
                cal, rows.values, rows.number_density, volume, 5, "hod", rule_name()
            )
        found.append([e.summary() for e in estimates])
    assert found[0] == found[1]


def test_a_challenge_is_the_same_to_the_last_bit_on_one_or_two_blas_threads(shipped):
    """The mock challenge of 2 declared held-out boxes (what ``design challenge`` runs in
    this process or in a worker of one thread) equal as floats on 1 and 2 BLAS threads:
    without its own one-thread limit the scores differ at 1e-14."""
    from threadpoolctl import threadpool_limits

    from bullseye.cli.design_fit import jsonable
    from bullseye.inference.mock_challenge import run_challenge

    bundle, held = shipped
    part = held.rows(np.isin(held.box, np.unique(held.box)[:2]))
    found = []
    for threads in (1, 2):
        with threadpool_limits(threads):
            found.append(jsonable(run_challenge(bundle, part, "multipoles", 27, ("lagrangian",))))
    assert found[0] == found[1]
