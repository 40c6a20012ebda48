"""The survey calibration's challenge: held-out mocks of the survey (made from boxes the
calibration never saw) estimated and scored by the box challenge's criteria
(:mod:`.challenge`), with the truths f and f sigma8 at z_eff (issue 27; docs/survey.md,
"f sigma8 of a survey from mocks of its footprint")."""

import numpy as np
from threadpoolctl import threadpool_limits

from .._errors import BullseyeError
from . import challenge
from .galaxy_estimate import estimate_compressed
from .survey_calibration import growth_rate_at
from .survey_estimate import epoch_estimate

#: The challenge's outputs.
SCORED = ("f", "f_sigma8", "omega_m")


def true_epoch_outputs(omega_m, sigma8, z_eff):
    """The truths of mocks of boxes at (Omega_m, sigma8): f and f sigma8 at z_eff."""
    omega_m, sigma8 = np.asarray(omega_m, float), np.asarray(sigma8, float)
    f = growth_rate_at(omega_m, z_eff)
    return {"f": f, "f_sigma8": f * sigma8, "omega_m": omega_m, "sigma8": sigma8}


def _prior_widths(cal, z_eff, seed, draws=20_000):
    unit = np.random.default_rng(seed).uniform(size=(draws, len(cal.parameter_names)))
    theta = cal.from_unit(unit)
    truth = true_epoch_outputs(theta[:, 0], theta[:, 1], z_eff)
    return {k: challenge.prior_width(truth[k]) for k in SCORED}


def score(estimates, truth, reference, reference_truth, prior):
    """The box challenge's criteria (:func:`.challenge.score`'s, from its parts) with the
    truths at z_eff: per output of :data:`SCORED` the coverages, SBC ranks, mean and rms z,
    the thirds against the reference and the width."""
    summaries = [e.summary() for e in estimates]
    ref_summaries = [e.summary() for e in reference]
    n = len(summaries)
    out = {}
    for name in SCORED:
        mean = np.array([s[name]["mean"] for s in summaries])
        sd = np.array([s[name]["std"] for s in summaries])
        z = challenge.z_scores(mean, sd, truth[name])
        ref_mean = np.array([s[name]["mean"] for s in ref_summaries])
        ref_sd = np.array([s[name]["std"] for s in ref_summaries])
        z_ref = challenge.z_scores(ref_mean, ref_sd, reference_truth[name])
        samples = np.array([e.samples[name] for e in estimates])
        row = {
            f"coverage{int(100 * level)}": challenge.coverage(
                truth[name], *challenge.interval_bounds(summaries, name, level), level
            )
            for level in challenge.LEVELS
        }
        ranks = challenge.sbc_ranks(samples, truth[name])
        row["ranks"] = challenge.rank_uniformity(ranks, samples.shape[1])
        row["mean_z"] = {"value": float(z.mean()), "limit": 2 / np.sqrt(n), "noise": 1 / np.sqrt(n)}
        rms = float(np.sqrt(np.mean(z**2)))
        row["rms_z"] = {"value": rms, "band": (1 - 2 / np.sqrt(2 * n), 1 + 2 / np.sqrt(2 * n))}
        for key in ("omega_m", "sigma8"):
            bounds = prior["bounds"][key]
            row[f"thirds_{key}"] = challenge.compare_thirds(
                z,
                z_ref,
                challenge.thirds(truth[key], bounds),
                challenge.thirds(reference_truth[key], bounds),
            )
        widths = challenge.interval_bounds(summaries, name, 0.68)
        row["width"] = challenge.median_width(*widths, prior["widths"][name])
        out[name] = row
    return out


def run_challenge(survey, rows, statistic_set, seed):
    """Estimate held-out mocks (rows of :mod:`bullseye.study.survey_mocks`, made from boxes
    the calibration never saw) and score them (:func:`score`); beside them, data drawn from
    the calibration's own model at the same truths (the reference of the thirds).

    Returns
    -------
    dict
        ``scores``, ``passed`` (per output, :func:`.challenge.passed`), ``n``, per mock
        ``name``, ``truth``, ``summary`` and ``cdf`` (each output's posterior CDF at its
        truth), and the rows left out (failed, or NaN in the set's components).
    """
    cal = survey.get(statistic_set)
    n_g = float(survey.geometry["number_density_h3_mpc3"])
    names = tuple(cal.training.names)
    made = [r for r in rows if "failed" not in r]
    values = np.array(
        [
            [dict(zip(r["names"], r["values"], strict=True)).get(n, np.nan) for n in names]
            for r in made
        ],
        dtype=np.float64,
    )
    ok = np.all(np.isfinite(values), axis=1)
    used = [r for r, good in zip(made, ok, strict=True) if good]
    if len(used) < 2:
        raise BullseyeError(f"challenge: {len(used)} usable held-out mocks")
    values = values[ok]
    omega_m = np.array([r["task"]["omega_m"] for r in used])
    sigma8 = np.array([r["task"]["sigma8"] for r in used])
    z_eff = survey.z_eff
    with threadpool_limits(1):
        data = cal.compression.apply(values)
        found = estimate_compressed(cal, data, np.full(len(used), n_g), 1.0, seed)
        estimates = [epoch_estimate(e, cal, z_eff) for e in found]
        hod = np.array([[r["task"]["hod"][k] for k in cal.parameter_names[2:]] for r in used])
        theta = np.column_stack([omega_m, sigma8, hod])
        drawn = cal.draw_data(theta, np.full(len(used), n_g), np.ones(len(used)), seed + 1)
        reference = [
            epoch_estimate(e, cal, z_eff)
            for e in estimate_compressed(cal, drawn, np.full(len(used), n_g), 1.0, seed)
        ]
    truth = true_epoch_outputs(omega_m, sigma8, z_eff)
    prior = {
        "widths": _prior_widths(cal, z_eff, seed),
        "bounds": {k: cal.prior[k] for k in ("omega_m", "sigma8")},
    }
    scores = score(estimates, truth, reference, truth, prior)
    return {
        "statistic_set": statistic_set,
        "n": len(used),
        "boxes": len({r["task"]["box"] for r in used}),
        "left_out": [r["task"]["name"] for r in rows if r not in used],
        "scores": scores,
        "passed": {k: challenge.passed(v) for k, v in scores.items()},
        "name": [r["task"]["name"] for r in used],
        "truth": {k: v.tolist() for k, v in truth.items()},
        "summary": [e.summary() for e in estimates],
        "cdf": {k: [e.cdf(k, t) for e, t in zip(estimates, truth[k], strict=True)] for k in SCORED},
    }
