"""Ensembles of survey slabs: median ratios with realization-level errors, and the paired tests
of redshift space against the real-space null (docs/survey.md, "Errors"; docs/science.md
section 6).

The slabs of one catalogue are not independent: they all meet at the observer and share its
neighbourhood, and neighbouring slabs see the same structures. As in the box, the independent
unit is the mock realization (one catalogue from one simulation): each realization is reduced
to its median over slabs, and errors and tests come from those medians
(:mod:`bullseye.stats.realizations`: a bootstrap over whole realizations for m >= 5, Student t
on the m medians for 2 <= m < 5).

A single real catalogue has one realization. Its error is then a block jackknife over the
slabs grouped by sky region (:func:`sky_region_jackknife`): the slabs, ordered by tilt, are
cut into ``n_regions`` contiguous groups (bands of the sky across the footprint), each left
out in turn. This is an approximation: the regions still meet at the observer and share
structures across their borders (so the error is too small), the jackknife of a median is
rough (it is not consistent for single values; groups help), and with a few regions the error
is itself uncertain by tens of per cent. No verdict is given at the realization level then
(the sign-flip floor with m = 1 is 1/2); the slab-level signed-rank P beside it treats slabs
as independent and is optimistic.

:func:`survey_ensemble` takes the rows of :func:`bullseye.survey.statistics.slab_statistics`
of several mocks, each row with a ``realization`` label, and the rows of their real-space
nulls (the same realizations, slabs and filling factors), and returns one summary table.
"""

import math

import numpy as np

from .._errors import BullseyeError
from ..stats.ensemble import signed_rank
from ..stats.paths import KINDS
from ..stats.realizations import realization_error, realization_medians, sign_flip_test, verdict

#: Sky regions of the jackknife of a single catalogue, by default.
DEFAULT_REGIONS = 4

#: The columns of :func:`survey_ensemble`'s rows; the ``double_ratio_*``, ``null_*`` and
#: ``p_*`` columns and ``verdict`` only with a null.
COLUMNS = (
    "kind",
    "filling_factor",
    "n_realizations",
    "n_slabs",
    "error_method",
    "ratio_median",
    "ratio_error",
    "ratio_lo68",
    "ratio_hi68",
    "null_ratio_median",
    "double_ratio_median",
    "double_ratio_error",
    "double_ratio_lo68",
    "double_ratio_hi68",
    "p_redshift_vs_null",
    "p_floor",
    "p_t",
    "verdict",
    "p_signed_rank_slabs",
)


def sky_regions(tilts, n_regions=DEFAULT_REGIONS):
    """Sky-region labels 0 .. n_regions - 1 of slabs: contiguous groups by tilt (deg), as equal
    in size as the slab count allows."""
    tilts = np.asarray(tilts, dtype=np.float64)
    distinct = np.unique(tilts)
    n = min(int(n_regions), distinct.size)
    if n < 2:
        raise BullseyeError(
            f"a sky-region jackknife needs at least 2 slabs and 2 regions, got {distinct.size} "
            f"slabs and {n_regions} regions"
        )
    region_of_tilt = np.arange(distinct.size) * n // distinct.size
    return region_of_tilt[np.searchsorted(distinct, tilts)]


def sky_region_jackknife(values, regions):
    """Block jackknife error of the median of slab values, leaving out one sky region at a time.

    Parameters
    ----------
    values : (n,) array_like
        One value per slab (NaNs are left out).
    regions : (n,) array_like
        The sky region of each slab (:func:`sky_regions`).

    Returns
    -------
    dict
        ``median`` (of all values), ``error`` (one sigma: sqrt((G - 1) / G sum (m_i - m.)^2)
        over the G regions' leave-one-out medians m_i, units of ``values``), ``lo68``,
        ``hi68`` (median -+ error), ``m`` = 1 and ``method`` ``"jackknife_sky_regions"``.
    """
    values = np.asarray(values, dtype=np.float64).ravel()
    regions = np.asarray(regions).ravel()
    if regions.shape != values.shape:
        raise BullseyeError(f"{regions.size} sky regions for {values.size} slab values")
    keep = ~np.isnan(values)
    values, regions = values[keep], regions[keep]
    labels = np.unique(regions)
    if labels.size < 2:
        raise BullseyeError("a sky-region jackknife needs values in at least 2 regions")
    left_out = np.array([np.median(values[regions != label]) for label in labels])
    g = labels.size
    error = float(np.sqrt((g - 1) / g * np.sum((left_out - left_out.mean()) ** 2)))
    median = float(np.median(values))
    return {
        "method": "jackknife_sky_regions",
        "median": median,
        "error": error,
        "lo68": median - error,
        "hi68": median + error,
        "m": 1,
    }


def _column(rows, name):
    try:
        return np.array([row[name] for row in rows])
    except KeyError:
        raise BullseyeError(f"the slab rows have no {name!r} column") from None


def _error(values, realizations, tilts, n_regions, n_resamples, seed):
    """Median and error of slab values: over the realizations with a value, or the sky-region
    jackknife of the one there is; NaN (method ``"none"``) where neither can be had (no value,
    or one realization with values in fewer than 2 sky regions)."""
    finite = ~np.isnan(values)
    m = np.unique(realizations[finite]).size
    if m >= 2:
        return realization_error(values, realizations, n_resamples, seed)
    median = float(np.median(values[finite])) if m else math.nan
    none = {"method": "none", "median": median, "error": math.nan, "m": m}
    none.update(lo68=math.nan, hi68=math.nan)
    if m == 0 or np.unique(tilts[finite]).size < 2:
        return none
    regions = sky_regions(tilts[finite], n_regions)
    if np.unique(regions).size < 2:
        return none
    return sky_region_jackknife(values[finite], regions)


def _medians(values, realizations):
    """(labels, medians) of the realizations with a value; empty when none has one."""
    if np.all(np.isnan(values)):
        return np.array([]), np.array([])
    return realization_medians(values, realizations)


def _paired_key(rows):
    """(realization, slab, filling factor) of each row, the key that pairs a null's rows."""
    columns = [_column(rows, name) for name in ("realization", "slab", "filling_factor")]
    return list(zip(*columns, strict=True))


def _null_columns(ratio, null, realizations, tilts, options):
    """The null's columns at one kind and filling factor: double ratio, its error, and the paired
    tests of redshift against the null (realization medians; slab by slab, optimistic)."""
    error = _error(ratio / null, realizations, tilts, *options)
    z_labels, z_medians = _medians(ratio, realizations)
    null_labels, null_medians = _medians(null, realizations)
    # realizations with a median in both (a realization without paths in one is left out)
    common, in_z, in_null = np.intersect1d(z_labels, null_labels, return_indices=True)
    test = {"p_value": math.nan, "p_floor": math.nan, "p_t": math.nan}
    if common.size:
        test = sign_flip_test(z_medians[in_z] - null_medians[in_null])
    difference = ratio - null
    p_slabs = math.nan  # without a non-zero complete pair the signed-rank test has no P
    if np.any(difference[~np.isnan(difference)] != 0):
        p_slabs = signed_rank(ratio, null)
    return {
        "null_ratio_median": float(np.median(null[~np.isnan(null)])) if common.size else math.nan,
        "double_ratio_median": error["median"],
        "double_ratio_error": error["error"],
        "double_ratio_lo68": error["lo68"],
        "double_ratio_hi68": error["hi68"],
        "p_redshift_vs_null": test["p_value"],
        "p_floor": test["p_floor"],
        "p_t": test["p_t"],
        "verdict": verdict(test["p_value"], test["p_floor"]) if common.size else "no values",
        "p_signed_rank_slabs": p_slabs,
    }


def survey_ensemble(
    rows, null_rows=None, n_regions=DEFAULT_REGIONS, n_resamples=2000, seed=0, kinds=KINDS
):
    """One summary table of several mocks' (or one catalogue's) slab statistics.

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`~bullseye.survey.statistics.slab_statistics` in redshift space, each
        with a ``realization`` label (any hashable: the mock it comes from).
    null_rows : list of dict, optional
        The real-space null's rows: the same realizations, slabs and filling factors.
    n_regions : int
        Sky regions of the jackknife when there is one realization.
    n_resamples, seed : int
        The bootstrap over realizations (m >= 5).
    kinds : sequence of {"void", "structure"}
        The path kinds summarised.

    Returns
    -------
    list of dict
        One row per kind and filling factor, the columns :data:`COLUMNS`: ``kind``,
        ``filling_factor``, ``n_realizations`` (m), ``n_slabs`` (with a ratio), ``error_method``
        (``bootstrap``, ``student_t`` or ``jackknife_sky_regions``); ``ratio_median`` (radial
        over transverse, median over all slabs), ``ratio_error`` (one sigma), ``ratio_lo68``,
        ``ratio_hi68`` (dimensionless); with a null ``null_ratio_median``, the double ratio's
        (redshift over null, slab by slab) ``double_ratio_median``, ``_error``, ``_lo68``,
        ``_hi68``; ``p_redshift_vs_null`` (exact sign-flip test over the realizations' paired
        median differences, P that redshift is not above the null), ``p_floor`` (2^-m),
        ``p_t`` (paired t-test), ``verdict`` at 0.05, and ``p_signed_rank_slabs`` (slab by
        slab, optimistic: slabs are not independent).
    """
    if not rows:
        raise BullseyeError("no slab rows to summarise")
    realizations = _column(rows, "realization")
    phi = _column(rows, "filling_factor").astype(np.float64)
    tilts = _column(rows, "tilt_deg").astype(np.float64)
    if null_rows is not None and _paired_key(null_rows) != _paired_key(rows):
        raise BullseyeError(
            "the null's rows are not the same realizations, slabs and filling factors"
        )
    options = (n_regions, n_resamples, seed)
    out = []
    for kind in kinds:
        ratio_all = _column(rows, f"{kind}_ratio").astype(np.float64)
        null_all = (
            None if null_rows is None else _column(null_rows, f"{kind}_ratio").astype(np.float64)
        )
        for value in np.unique(phi):
            at = phi == value
            ratio = ratio_all[at]
            error = _error(ratio, realizations[at], tilts[at], *options)
            row = {
                "kind": kind,
                "filling_factor": float(value),
                "n_realizations": int(np.unique(realizations[at][~np.isnan(ratio)]).size),
                "n_slabs": int(np.count_nonzero(~np.isnan(ratio))),
                "error_method": error["method"],
                "ratio_median": error["median"],
                "ratio_error": error["error"],
                "ratio_lo68": error["lo68"],
                "ratio_hi68": error["hi68"],
            }
            if null_all is not None:
                row.update(_null_columns(ratio, null_all[at], realizations[at], tilts[at], options))
            out.append(row)
    return out
