"""Thresholds of a field for given filling factors (docs/science.md section 3).

Thresholds are chosen per field for a filling factor phi, never as fixed
densities: the threshold for phi = k/N lies midway between the k-th and
(k+1)-th largest of the N values, and "above" is strict.
"""

import numpy as np

from .._errors import BullseyeError


def filling_factor_thresholds(field, filling_factors):
    """Thresholds that leave each filling factor of the cells strictly above them.

    For phi = k/N (k = round(phi * N), N cells) the threshold lies midway
    between the k-th and (k+1)-th largest values, so exactly k cells are
    strictly above it when the field has no ties (docs/science.md section 3).
    The field is sorted once for all filling factors.

    Parameters
    ----------
    field : array
        Any array of values (a smoothed density-contrast slice).
    filling_factors : float or array of float
        Fractions of cells above the threshold, in (0, 1).

    Returns
    -------
    float or numpy.ndarray
        Thresholds in the units of ``field``, shaped like ``filling_factors``.
    """
    phi = np.asarray(filling_factors, dtype=np.float64)
    if np.any(~(phi > 0) | ~(phi < 1)):
        raise BullseyeError(f"filling factors must lie in (0, 1), got {filling_factors}")
    values = np.sort(np.asarray(field, dtype=np.float64), axis=None)[::-1]
    n = values.size
    k = np.clip(np.rint(phi * n).astype(np.int64), 1, n - 1)
    thresholds = 0.5 * (values[k - 1] + values[k])
    return thresholds if thresholds.ndim else float(thresholds)


def filling_factor_threshold(field, filling_factor):
    """The threshold for one filling factor; see :func:`filling_factor_thresholds`."""
    return float(filling_factor_thresholds(field, float(filling_factor)))
