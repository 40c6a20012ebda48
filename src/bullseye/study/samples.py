"""Samples of one per-slice statistic out of the run's per-slice table.

The per-slice table (``slice_results.csv``; :func:`bullseye.study.pipeline.slice_results`)
has one row per model, space, realization, axis, slice and filling factor. A
statistic of :mod:`bullseye.stats.registry` measured per filling factor is
sampled at one of them; one with a value per slice repeats it on every row of
the slice, so it is sampled on the rows of the first filling factor. Each value
keeps its box, (realization, axis), for the correlation-aware tests, and its
slice, (realization, axis, plane normal, plane), for pairing: two values pair only
when they are the same mesh plane of the same run. Real and redshift space cut
different planes along y and z (docs/science.md section 3.2), so a slice number
names different planes in the two; :func:`slice_pairable` says whether two samples
can be paired slice by slice at all.
"""

import numpy as np

from ..fields.geometry import PlaneParallel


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


def plane_normal(space, axis):
    """The axis (``"x"``, ``"y"`` or ``"z"``) normal to the slices of the set along ``axis``
    in ``space`` (the plane-parallel geometry's planes, docs/science.md section 3.2)."""
    return PlaneParallel(axis).slice_planes(space).plane_axis


def slice_keys(results, mask):
    """(realization, axis, plane normal, plane) of each selected row: the mesh plane it is.

    The plane is the table's ``plane_index`` (first mesh plane of the slice along its
    normal); a table without that column (written by hand, or before it was recorded)
    falls back to the slice number, which names the same plane only in sets of one stride.
    """
    space = results["space"][mask].tolist()
    axis = results["axis"][mask].tolist()
    normals = {(s, a): plane_normal(s, a) for s, a in set(zip(space, axis, strict=True))}
    plane = results["plane_index" if "plane_index" in results else "slice"][mask]
    return list(
        zip(
            results["realization"][mask].tolist(),
            axis,
            [normals[s, a] for s, a in zip(space, axis, strict=True)],
            np.asarray(plane).astype(np.int64).tolist(),
            strict=True,
        )
    )


def slice_pairable(results, a_spec, b_spec):
    """Whether two samples can be paired slice by slice at all.

    They can when they are in the same space, or when their sets cut the same planes: the
    same lines of sight, each on planes of the same normal in both spaces. Real against
    redshift space cannot (the planes differ along y and z, docs/science.md section 3.2):
    pair those per realization instead.

    Parameters
    ----------
    results : dict of arrays
        The per-slice table.
    a_spec, b_spec : tuple of str
        ``(model, space)`` of each sample.

    Returns
    -------
    bool
    """
    (model_a, space_a), (model_b, space_b) = a_spec, b_spec
    if space_a == space_b:
        return True

    def planes(model, space):
        axes = set(results["axis"][select(results, model=model, space=space)].tolist())
        return {(axis, plane_normal(space, axis)) for axis in axes}

    mine = planes(model_a, space_a)
    return bool(mine) and mine == planes(model_b, space_b)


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
        The (realization, axis, plane normal, plane) of each value (:func:`slice_keys`).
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
    """Values and boxes of two samples on the slices they share: the same mesh plane (same
    realization, axis, plane normal and plane).

    ``a`` and ``b`` are results of :func:`sample`; returns ``(values_a, values_b,
    boxes_a, boxes_b)``, pair ``i`` being one plane. Samples in different spaces share
    only the planes of the axes whose normal is the same in both (see
    :func:`slice_pairable`).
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
    keys = np.array([":".join(map(str, k)) for k in slice_keys(results, mask)], dtype=object)
    if not len(keys):
        return np.empty((0, len(filling_factors))), np.empty(0, dtype=object)
    labels, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    column = np.searchsorted(
        filling_factors, results["filling_factor"][mask].astype(np.float64) - 1e-12
    )
    matrix = np.full((len(labels), len(filling_factors)), np.nan)
    matrix[inverse, column] = results[statistic][mask].astype(np.float64)
    return matrix, boxes(results, mask)[first]
