"""The mock challenge's bookkeeping (issue 26): coverage, SBC ranks, z, widths.

Every criterion is computed from arrays of held-out estimates and their truths, and
carries its own noise, so that a pass or a failure can be read against it:

- coverage of the 68% and 95% intervals, with the binomial 2 sigma band
  nominal +- 2 sqrt(p (1 - p) / N);
- simulation-based-calibration ranks (Talts et al. 2018, arXiv:1804.06788): the rank of
  the truth among L posterior samples, uniform on 0..L for a calibrated posterior; a
  chi-square test of their histogram in :data:`RANK_BINS` bins gives the p value;
- z = (posterior mean - truth) / posterior sd: its mean overall (noise 1 / sqrt(N)) and
  its rms (1 for a calibrated posterior, noise 1 / sqrt(2N));
- within each third of the prior range of Omega_m and sigma8, mean z compared with that
  of estimates of data drawn from the calibration's own model at the same truths (a flat
  prior's edges pull a correct posterior too), noise the two means' standard errors in
  quadrature, passing within :data:`THIRDS_SIGMAS` of it (six comparisons per output: at
  2 sigma one of them would fail by chance one time in four);
- the median 68% width of an output at most half the prior's 68% width (an estimator that
  ignores the data fails), noise of the median sqrt(pi / 2) sd / sqrt(N) (normal widths).
"""

import numpy as np

from .training import flat_growth_rate

#: Bins of the SBC rank histogram.
RANK_BINS = 10
#: A third's mean z passes within this many of its noise of the reference's.
THIRDS_SIGMAS = 3.0
#: The levels whose coverage is counted.
LEVELS = (0.68, 0.95)


def true_outputs(omega_m, sigma8):
    """The true f and f sigma8 (a = 1, flat background) of boxes, with omega_m, sigma8."""
    omega_m, sigma8 = np.asarray(omega_m, float), np.asarray(sigma8, float)
    f = flat_growth_rate(omega_m)
    return {"f": f, "f_sigma8": f * sigma8, "omega_m": omega_m, "sigma8": sigma8}


def interval_bounds(summaries, name, level):
    """(lo, hi) arrays of the ``level`` intervals of ``name`` in estimate summaries."""
    tag = {0.68: "68", 0.95: "95"}[level]
    lo = np.array([s[name][f"lo{tag}"] for s in summaries])
    hi = np.array([s[name][f"hi{tag}"] for s in summaries])
    return lo, hi


def coverage(truth, lo, hi, level):
    """Covered fraction, and the binomial 2 sigma band about ``level``, for N truths."""
    truth = np.asarray(truth, dtype=np.float64)
    covered = float(np.mean((lo <= truth) & (truth <= hi)))
    half = 2.0 * np.sqrt(level * (1.0 - level) / len(truth))
    return {"value": covered, "band": (level - half, level + half), "noise": half / 2.0}


def z_scores(mean, sd, truth):
    """z = (mean - truth) / sd of each estimate (dimensionless)."""
    return (np.asarray(mean, float) - np.asarray(truth, float)) / np.asarray(sd, float)


def sbc_ranks(samples, truth):
    """Rank of each truth among its L posterior samples (0..L), (N,) ints."""
    return np.sum(np.asarray(samples) < np.asarray(truth)[:, None], axis=1)


def rank_uniformity(ranks, n_samples, bins=RANK_BINS):
    """Chi-square p value of the rank histogram against uniform on 0..n_samples."""
    # lazy for start-up time: `bullseye estimate` imports this module for true_outputs
    # alone, and scipy.stats costs it 0.2-0.3 s
    from scipy import stats

    edges = np.linspace(-0.5, n_samples + 0.5, bins + 1)
    counts, _ = np.histogram(ranks, edges)
    expected = len(ranks) * np.diff(edges) / (n_samples + 1)
    chi2 = float(np.sum((counts - expected) ** 2 / expected))
    return {"counts": counts, "chi2": chi2, "p": float(stats.chi2.sf(chi2, bins - 1))}


def thirds(values, bounds):
    """Index 0, 1, 2 of the third of the prior range ``bounds`` that each value lies in."""
    lo, hi = bounds
    return np.clip(((np.asarray(values) - lo) / (hi - lo) * 3).astype(int), 0, 2)


def compare_thirds(z, z_reference, where, where_reference):
    """Mean z per third against the reference's, each difference with its noise."""
    rows = []
    for third in range(3):
        a, b = z[where == third], z_reference[where_reference == third]
        if len(a) < 2 or len(b) < 2:
            rows.append({"third": third, "n": len(a), "difference": np.nan, "noise": np.nan})
            continue
        noise = np.sqrt(np.var(a, ddof=1) / len(a) + np.var(b, ddof=1) / len(b))
        rows.append(
            {"third": third, "n": len(a), "difference": a.mean() - b.mean(), "noise": noise}
        )
    return rows


def median_width(lo, hi, prior_width):
    """Median 68% width, its noise and the limit (half the prior's 68% width)."""
    widths = np.asarray(hi) - np.asarray(lo)
    noise = np.sqrt(np.pi / 2.0) * np.std(widths, ddof=1) / np.sqrt(len(widths))
    return {"value": float(np.median(widths)), "limit": 0.5 * prior_width, "noise": noise}


def prior_width(samples):
    """The prior's 68% width of an output, from samples of the prior."""
    lo, hi = np.quantile(samples, [0.16, 0.84])
    return float(hi - lo)


def score(estimates, truths, reference, reference_truths, prior, outputs):
    """Every criterion of the challenge for each output in ``outputs``.

    Parameters
    ----------
    estimates, reference : list of Estimate
        Held-out estimates, and those of data drawn from the calibration's own model.
    truths, reference_truths : dict of str to ndarray
        ``omega_m`` and ``sigma8`` of each (the other outputs follow, :func:`true_outputs`).
    prior : dict
        ``widths``: the prior's 68% width of each output; ``bounds``: (lo, hi) of
        omega_m and sigma8.
    outputs : tuple of str

    Returns
    -------
    dict of str to dict
        Per output: ``coverage68``, ``coverage95``, ``ranks``, ``mean_z``, ``rms_z``,
        ``thirds_omega_m``, ``thirds_sigma8``, ``width``.
    """
    truth = true_outputs(truths["omega_m"], truths["sigma8"])
    ref_truth = true_outputs(reference_truths["omega_m"], reference_truths["sigma8"])
    summaries = [e.summary() for e in estimates]
    ref_summaries = [e.summary() for e in reference]
    n = len(summaries)
    out = {}
    for name in outputs:
        mean = np.array([s[name]["mean"] for s in summaries])
        sd = np.array([s[name]["std"] for s in summaries])
        z = z_scores(mean, sd, truth[name])
        ref_mean = np.array([s[name]["mean"] for s in ref_summaries])
        ref_sd = np.array([s[name]["std"] for s in ref_summaries])
        z_ref = z_scores(ref_mean, ref_sd, ref_truth[name])
        samples = np.array([e.samples[name] for e in estimates])
        row = {
            f"coverage{int(100 * level)}": coverage(
                truth[name], *interval_bounds(summaries, name, level), level
            )
            for level in LEVELS
        }
        row["ranks"] = rank_uniformity(sbc_ranks(samples, truth[name]), samples.shape[1])
        row["mean_z"] = {"value": float(z.mean()), "limit": 0.2, "noise": 1 / np.sqrt(n)}
        rms = float(np.sqrt(np.mean(z**2)))
        row["rms_z"] = {"value": rms, "band": (1 - 2 / np.sqrt(2 * n), 1 + 2 / np.sqrt(2 * n))}
        for key in ("omega_m", "sigma8"):
            bounds = prior["bounds"][key]
            row[f"thirds_{key}"] = compare_thirds(
                z, z_ref, thirds(truths[key], bounds), thirds(reference_truths[key], bounds)
            )
        row["width"] = median_width(*interval_bounds(summaries, name, 0.68), prior["widths"][name])
        out[name] = row
    return out


def passed(row, conservative=False):
    """Whether an output's criteria pass (each against its stated band or limit).

    ``conservative`` accepts a posterior wider than calibrated: 68% coverage above its
    band, rms z below its band, and no rank test (a too-wide posterior piles the ranks in
    the middle); it still fails one too narrow, biased or uninformative.
    """
    lo, hi = row["coverage68"]["band"]
    c68 = row["coverage68"]["value"]
    ok = c68 >= lo if conservative else lo <= c68 <= hi
    ok &= row["coverage95"]["value"] >= 0.90
    ok &= True if conservative else row["ranks"]["p"] > 0.01
    ok &= abs(row["mean_z"]["value"]) <= row["mean_z"]["limit"]
    lo, hi = row["rms_z"]["band"]
    rms = row["rms_z"]["value"]
    ok &= rms <= hi if conservative else lo <= rms <= hi
    for key in ("thirds_omega_m", "thirds_sigma8"):
        ok &= all(
            not np.isfinite(t["difference"]) or abs(t["difference"]) <= THIRDS_SIGMAS * t["noise"]
            for t in row[key]
        )
    ok &= row["width"]["value"] <= row["width"]["limit"]
    return bool(ok)
