"""Samples of one per-slice statistic out of the run's per-slice table.

The per-slice table (``slice_results.csv``; :func:`bullseye.study.pipeline.slice_results`)
has one row per model, space, realization, axis, slice and filling factor. A
statistic of :mod:`bullseye.stats.registry` measured per filling factor is
sampled at one of them; one with a value per slice repeats it on every row of
the slice, so it is sampled on the rows of the first filling factor. Each value
keeps its box, (realization, axis), for the correlation-aware tests, and its
slice, (realization, axis, slice), for pairing.
"""

import numpy as np


def select(results, **where):
    """Boolean mask of the rows whose columns equal the given values (floats to 1e-9)."""
    mask = np.ones(len(results["model"]), dtype=bool)
    for key, value in where.items():
        column = results[key]
        if isinstance(value, float):
            mask &= np.abs(column.astype(np.float64) - value) < 1e-9
        else:
            mask &= column == value
    return mask


def one_per_slice(results, mask):
    """Restrict ``mask`` to the first filling factor (per-slice quantities repeat per row)."""
    first = np.min(results["filling_factor"].astype(np.float64))
    return mask & (np.abs(results["filling_factor"].astype(np.float64) - first) < 1e-12)


def boxes(results, mask):
    """Box label of each selected row: ``"realization:axis"``."""
    return np.array(
        [
            f"{r}:{a}"
            for r, a in zip(results["realization"][mask], results["axis"][mask], strict=True)
        ]
    )


def slice_keys(results, mask):
    """(realization, axis, slice) of each selected row."""
    return list(
        zip(
            results["realization"][mask].tolist(),
            results["axis"][mask].tolist(),
            results["slice"][mask].tolist(),
            strict=True,
        )
    )


def sample(results, statistic, model, space, filling_factor=None):
    """Finite values of column ``statistic`` for one model and space.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    statistic : str
        A column of it (a registered statistic's name).
    model, space : str
    filling_factor : float or None
        The filling factor to sample at (dimensionless); None for a statistic
        with one value per slice.

    Returns
    -------
    values : numpy.ndarray
        One per slice, NaNs left out.
    boxes : numpy.ndarray of str
        The box of each value.
    keys : list of tuple
        The (realization, axis, slice) of each value.
    """
    mask = select(results, model=model, space=space)
    if filling_factor is None:
        mask = one_per_slice(results, mask)
    else:
        mask &= select(results, filling_factor=filling_factor)
    values = results[statistic][mask].astype(np.float64)
    labels = boxes(results, mask)
    keys = slice_keys(results, mask)
    finite = np.isfinite(values)
    return values[finite], labels[finite], [k for k, f in zip(keys, finite, strict=True) if f]


def paired(a, b):
    """Values and boxes of two samples on the slices they share (same realization, axis, slice).

    ``a`` and ``b`` are results of :func:`sample`; returns ``(values_a, values_b,
    boxes_a, boxes_b)``, pair ``i`` being one slice.
    """
    index_b = {k: i for i, k in enumerate(b[2])}
    pairs = [(i, index_b[k]) for i, k in enumerate(a[2]) if k in index_b]
    ia = np.array([i for i, _ in pairs], dtype=np.int64)
    ib = np.array([j for _, j in pairs], dtype=np.int64)
    return a[0][ia], b[0][ib], a[1][ia], b[1][ib]


def per_slice_matrix(results, statistic, model, space, filling_factors):
    """(n_slices, n_phi) values of ``statistic`` (NaN where missing) and each slice's box.

    ``filling_factors`` is the sorted array of the table's filling factors.
    """
    mask = select(results, model=model, space=space)
    keys = np.array([f"{r}:{a}:{s}" for r, a, s in slice_keys(results, mask)], dtype=object)
    if not len(keys):
        return np.empty((0, len(filling_factors))), np.empty(0, dtype=object)
    labels, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    column = np.searchsorted(
        filling_factors, results["filling_factor"][mask].astype(np.float64) - 1e-12
    )
    matrix = np.full((len(labels), len(filling_factors)), np.nan)
    matrix[inverse, column] = results[statistic][mask].astype(np.float64)
    return matrix, boxes(results, mask)[first]
