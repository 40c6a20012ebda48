"""Apply issue 26's five mutants to the galaxy estimator and check that the end-to-end test
(tests/inference/test_galaxy_challenge.py) fails for each, and passes unmutated.

    PYTHONPATH=src python benchmarks/mutants_galaxy_estimator.py

Each mutant is a monkeypatch of one function; the synthetic calibration is built once.
"""

import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "inference"))

import test_galaxy_challenge  # noqa: E402

from bullseye.inference import challenge  # noqa: E402
from bullseye.inference.galaxy_calibration import Calibration  # noqa: E402

#: The likelihood both :meth:`Calibration.log_likelihood` and the sampler's
#: :meth:`Calibration.log_posterior` call (a mutant of log_likelihood alone would miss it).
LIKELIHOOD = Calibration._log_likelihood_of
Z_SCORES = challenge.z_scores
BOUNDS = challenge.interval_bounds
TRUTH = challenge.true_outputs


def _volume_scaled(factor):
    def log_likelihood_of(self, unit, each, data, number_density, volume_factor):
        scaled = np.asarray(volume_factor, dtype=np.float64) * factor
        return LIKELIHOOD(self, unit, each, data, number_density, scaled)

    return log_likelihood_of


def _truth_f_for_f_sigma8(omega_m, sigma8):
    out = TRUTH(omega_m, sigma8)
    return out | {"f_sigma8": out["f"]}


MUTANTS = {
    "posterior = prior (volume factor / 1e6)": (
        Calibration,
        "_log_likelihood_of",
        _volume_scaled(1e-6),
    ),
    "volume factor halved": (Calibration, "_log_likelihood_of", _volume_scaled(0.5)),
    "z with twice the sigma": (
        challenge,
        "z_scores",
        lambda mean, sd, truth: Z_SCORES(mean, 2 * sd, truth),
    ),
    "68% coverage counted with the 95% bounds": (
        challenge,
        "interval_bounds",
        lambda s, name, level: BOUNDS(s, name, 0.95),
    ),
    "true f sigma8 replaced by f": (challenge, "true_outputs", _truth_f_for_f_sigma8),
}


def _outcome():
    try:
        test_galaxy_challenge.test_challenge_passes_on_the_synthetic_design()
    except AssertionError:
        return "fails"
    return "passes"


def main():
    start = time.perf_counter()
    results = {"unmutated": _outcome()}
    print(f"unmutated: the test {results['unmutated']}", flush=True)
    for name, (owner, attribute, replacement) in MUTANTS.items():
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(owner, attribute, replacement)
            results[name] = _outcome()
        print(f"{name}: the test {results[name]}", flush=True)
    ok = results["unmutated"] == "passes" and all(
        v == "fails" for k, v in results.items() if k != "unmutated"
    )
    print(
        f"{'every mutant fails the test' if ok else 'NOT every mutant fails'} "
        f"({time.perf_counter() - start:.0f} s)"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
