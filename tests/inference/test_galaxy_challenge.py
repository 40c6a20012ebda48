"""The galaxy estimator end to end on a synthetic design with a known answer (issue 26).

The truth of every held-out box is known (:func:`bullseye.inference.training.synthetic_mean`
plus its box effect and draw noise); the challenge must pass for f and Omega_m, and for
f sigma8 it must pass as a conservative posterior (coverage not below its band, rms z not
above it, no rank test): on this small design the GP's variance is larger than its error
along f sigma8 (rms z 0.6-0.9 over runs, docs/estimate.md), which is no fault of the
bookkeeping and would make a two-sided test fail by that alone.
benchmarks/mutants_galaxy_estimator.py applies the issue's five mutants to this test and
checks that each one fails it.
"""

import pytest
from _galaxy import run_challenge

from bullseye.inference import challenge

#: Outputs checked as conservative (see the module docstring).
CONSERVATIVE = ("f_sigma8",)


@pytest.mark.slow
def test_challenge_passes_on_the_synthetic_design():
    scores = run_challenge()
    failed = [
        name
        for name, row in scores.items()
        if not challenge.passed(row, conservative=name in CONSERVATIVE)
    ]
    assert not failed, {name: scores[name] for name in failed}
