"""The galaxy estimator end to end on a synthetic design with a known answer (issue 26).

The truth of every held-out box is known (:func:`bullseye.inference.training.synthetic_mean`
plus its box effect and draw noise); the challenge must pass for f, f sigma8 and Omega_m.
benchmarks/mutants_galaxy_estimator.py applies the issue's five mutants to this test and
checks that each one fails it.
"""

import pytest
from _galaxy import run_challenge

from bullseye.inference import challenge


@pytest.mark.slow
def test_challenge_passes_on_the_synthetic_design():
    scores = run_challenge()
    failed = [name for name, row in scores.items() if not challenge.passed(row)]
    assert not failed, {name: scores[name] for name in failed}
