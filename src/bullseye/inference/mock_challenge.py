"""The mock challenge of the galaxy calibration on its held-out boxes (issue 26, part 1).

The held-out boxes (:mod:`.design`: truths drawn from the prior, seeds of their own, one
random tracer draw each, declared in ``data/galaxy_calibration.toml`` before any
calibration) are estimated one box at a time with the calibration of their draw's
family. Beside them, at the same truths, data drawn from each calibration's own model
(:meth:`~.galaxy_calibration.Calibration.draw_data`) are estimated the same way: the
reference a flat prior's edges are judged against (:mod:`.challenge`). The box's own
particles (the ``matter`` family) are a second, separate challenge on the same boxes.

Every criterion is :func:`.challenge.score`'s, with its own noise.
"""

import functools
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from .._errors import BullseyeError
from ..fields.slicing_rule import rule_name
from . import challenge
from .galaxy_bundle import select_components, set_columns
from .galaxy_estimate import estimate, estimate_compressed, outputs_of

#: The outputs the challenge scores.
OUTPUTS = ("f", "f_sigma8", "omega_m")
#: Prior draws that give each output's prior 68% width.
PRIOR_DRAWS = 20_000


def _family_estimates(cal, rows, seed):
    """(held-out estimates, reference estimates) of one family's held-out rows."""
    volume = np.full(len(rows.box), cal.setup.box_volume)
    family = str(rows.family[0])
    held = estimate(cal, rows.values, rows.number_density, volume, seed, family, rule_name())
    theta = rows.parameters(cal.parameter_names[2:])
    drawn = cal.draw_data(theta, rows.number_density, np.ones(len(rows.box)), seed + 1)
    reference = estimate_compressed(cal, drawn, rows.number_density, 1.0, seed)
    return held, reference


def prior_widths(cal, number_density, seed=0):
    """The prior's 68% width of each of :data:`OUTPUTS` (their units)."""
    unit = np.random.default_rng(seed).uniform(size=(PRIOR_DRAWS, len(cal.parameter_names)))
    draws = outputs_of(cal, unit, np.full(PRIOR_DRAWS, number_density))
    return {k: challenge.prior_width(draws[k]) for k in OUTPUTS}


def run_challenge(bundle, held_out, statistic_set, seed, families=("hod", "lagrangian", "dense")):
    """Score the held-out boxes' draws of ``families`` with one statistic set.

    Parameters
    ----------
    bundle : CalibrationBundle
    held_out : TrainingSet
        The held-out role's rows (:func:`.design_run.training_columns`, role ``held_out``).
    statistic_set : str
    seed : int
    families : tuple of str
        Whose rows are pooled into one challenge (``("matter",)`` for the particles').

    Returns
    -------
    dict
        ``scores`` (:func:`.challenge.score` of the pooled rows), ``passed`` (per output),
        ``n`` (rows), ``per_family`` (their count), and per row ``truth``, ``summary``
        (each estimate's :meth:`~.galaxy_estimate.Estimate.summary`), ``cdf`` (the
        posterior CDF at the truth of each output), ``family``, ``box``.
    """
    # one BLAS thread throughout: small-matrix work, and the same numbers to the last bit
    # whatever the process's thread count (inline, on --workers, on Dask)
    with threadpool_limits(1):
        return _run_challenge(bundle, held_out, statistic_set, seed, families)


def _run_challenge(bundle, held_out, statistic_set, seed, families):
    part = select_components(held_out, set_columns(held_out.names, statistic_set))
    estimates, references, index = [], [], []
    for family in families:
        mask = np.asarray(part.family) == family
        if not np.any(mask):
            continue
        cal = bundle.get(family, statistic_set)
        held, reference = _family_estimates(cal, part.rows(mask), seed)
        estimates += held
        references += reference
        index += list(np.flatnonzero(mask))
    if not estimates:
        raise BullseyeError(f"challenge: no held-out rows of {', '.join(families)}")
    index = np.array(index)
    truths = {"omega_m": part.omega_m[index], "sigma8": part.sigma8[index]}
    first = bundle.get(str(part.family[index[0]]), statistic_set)
    prior = {
        "widths": prior_widths(first, float(np.median(part.number_density[index]))),
        "bounds": {k: first.prior[k] for k in ("omega_m", "sigma8")},
    }
    scores = challenge.score(estimates, truths, references, truths, prior, OUTPUTS)
    true = challenge.true_outputs(**truths)
    return {
        "statistic_set": statistic_set,
        "families": list(families),
        "n": len(index),
        "per_family": {f: int(np.sum(part.family[index] == f)) for f in families},
        "scores": scores,
        "passed": {k: challenge.passed(v) for k, v in scores.items()},
        "truth": {k: v.tolist() for k, v in true.items()},
        "cdf": {k: [e.cdf(k, t) for e, t in zip(estimates, true[k], strict=True)] for k in OUTPUTS},
        "summary": [e.summary() for e in estimates],
        "family": [str(f) for f in part.family[index]],
        "box": part.box[index].tolist(),
    }


@functools.lru_cache(maxsize=4)
def _read_inputs(bundle_path, held_out_path, families, statistic_set, stamp):
    """The calibrations and held-out rows of a worker's unit, read once per process
    (``stamp``: the files' sizes and modification times, so a rewritten file is read
    again)."""
    from .galaxy_bundle import read_bundle
    from .training import read_training_set

    bundle = read_bundle(bundle_path, families=families, sets=(statistic_set,))
    return bundle, read_training_set(held_out_path)


def challenge_from_files(bundle_path, held_out_path, statistic_set, seed, families):
    """:func:`run_challenge` of one statistic set and family group, from the files: the unit
    that ``bullseye design challenge --workers N`` (or Dask) runs in a worker. The
    result depends only on its arguments, not on the worker or on the other units."""
    paths = (Path(bundle_path), Path(held_out_path))
    stamp = tuple((p.stat().st_size, p.stat().st_mtime_ns) for p in paths)
    families = tuple(families)
    bundle, held_out = _read_inputs(*map(str, paths), families, statistic_set, stamp)
    return run_challenge(bundle, held_out, statistic_set, seed, families)
