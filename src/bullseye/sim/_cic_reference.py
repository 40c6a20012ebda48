"""The cloud-in-cell (CIC) rule written for reading: its one weight function, and a
plain paint and readout at explicit positions (Hockney & Eastwood 1981, section 5-3).

Cell ``i`` of an ``n``-cell axis covers ``[i, i+1) * box/n``; its value is
located at the cell centre ``(i + 1/2) * box/n``. A particle at ``x`` has the
mesh coordinate ``u = x / cell - 1/2`` (cells from the first cell centre) and
shares its mass between the two cell centres around ``u``, linearly in each
axis: cell ``floor(u)`` gets ``1 - (u - floor(u))``, the next cell (periodic)
gets ``u - floor(u)``.

:func:`cic_weights` is that rule for one axis, and every CIC kernel of the
package, these and the fast ones of :mod:`bullseye._cic`, takes its cells and
weights from it. :func:`paint` and :func:`readout` here visit one particle and
one corner at a time, serially; the tests use them as the brute-force twins of
the fast kernels.
"""

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def cic_weights(u, n, inv_n, t, branch_free):
    """The CIC cells and weights of mesh coordinate ``u`` along one periodic axis.

    Parameters
    ----------
    u : float64
        Coordinate in cells from the first cell centre (``x / cell - 1/2``).
    n : int
        Cells on the axis.
    inv_n : float64
        ``1.0 / n``, passed in so that a loop forms it once.
    t : numba scalar type
        Type of the weights (the mesh dtype).
    branch_free : bool
        A constant of the calling loop: True in the loops that LLVM vectorizes,
        where every ``u`` is wrapped, by selects only; False in scalar loops,
        where a test skips the wrap when ``floor(u)`` already lies on the mesh.
        The cells and weights are the same either way.

    Returns
    -------
    lower, upper : int64
        Cell ``floor(u)`` wrapped into [0, n), and the cell after it (periodic).
    lower_weight, upper_weight : t
        ``1 - d`` and ``d`` with ``d = u - floor(u)``; ``1 - d`` is formed in ``t``.

    Notes
    -----
    The wrap ``f - n floor(f / n)`` of ``f = floor(u)`` forms the quotient from
    the rounded ``inv_n`` and corrects it by one cell either way (the product
    errs by far less than one for ``|u| < 2^40 n``), so the cell is
    ``floor(u) mod n`` exactly for every finite ``u``; a NaN or infinite ``u``
    gives cell 0, never an index outside the mesh. It has no branch and no
    modulo, either of which would stop the vectorizer; in a scalar loop it costs
    more than the test that skips it.

    numba's cache does not see edits of this function from the kernels of
    :mod:`bullseye._cic` that inline it (a documented limitation of numba's
    cache invalidation): after changing it, delete the ``_cic.*.nbi`` / ``.nbc``
    files under ``__pycache__``.
    """
    f = np.floor(u)
    r = f
    if branch_free or not (f >= 0.0 and f < n):
        r = f - np.floor(f * inv_n) * n
        r = r + n if r < 0.0 else r
        r = r - n if r >= n else r
        r = r if r >= 0.0 and r < n else 0.0  # NaN or inf
    lower = np.int64(r)
    upper = 0 if lower == n - 1 else lower + 1
    upper_weight = t(u - f)
    return lower, upper, t(1) - upper_weight, upper_weight


def as_positions(positions):
    """(N, 3) positions as a C-contiguous float32 or float64 array."""
    positions = np.asarray(positions)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {positions.shape}")
    if positions.dtype not in (np.float32, np.float64):
        positions = positions.astype(np.float64)
    return np.ascontiguousarray(positions)


@numba.njit(cache=True)
def _paint(positions, inv_cell, mass, out):
    n = out.shape[0]
    inv_n = 1.0 / n
    t = out.dtype.type
    for p in range(positions.shape[0]):
        i0, i1, wx0, wx1 = cic_weights(positions[p, 0] * inv_cell - 0.5, n, inv_n, t, False)
        j0, j1, wy0, wy1 = cic_weights(positions[p, 1] * inv_cell - 0.5, n, inv_n, t, False)
        k0, k1, wz0, wz1 = cic_weights(positions[p, 2] * inv_cell - 0.5, n, inv_n, t, False)
        m = t(mass[p])
        out[i0, j0, k0] += m * wx0 * (wy0 * wz0)
        out[i0, j0, k1] += m * wx0 * (wy0 * wz1)
        out[i0, j1, k0] += m * wx0 * (wy1 * wz0)
        out[i0, j1, k1] += m * wx0 * (wy1 * wz1)
        out[i1, j0, k0] += m * wx1 * (wy0 * wz0)
        out[i1, j0, k1] += m * wx1 * (wy0 * wz1)
        out[i1, j1, k0] += m * wx1 * (wy1 * wz0)
        out[i1, j1, k1] += m * wx1 * (wy1 * wz1)


def paint(positions, n_mesh, box_size, weights=None, dtype=np.float64):
    """CIC mass assignment of particles onto an ``n_mesh``^3 periodic mesh, serially.

    Parameters
    ----------
    positions : (N, 3) array
        Comoving positions in Mpc/h; wrapped periodically into [0, box_size).
    n_mesh : int
        Cells per side.
    box_size : float
        Box side in Mpc/h.
    weights : (N,) array, optional
        Mass per particle (default 1).
    dtype : numpy dtype
        Dtype of the returned mesh (the weights and sums are formed in it).

    Returns
    -------
    (n_mesh, n_mesh, n_mesh) array
        Summed particle weight per cell (a count for unit weights), added in
        particle order.
    """
    positions = as_positions(positions)
    mass = np.ones(len(positions)) if weights is None else np.asarray(weights, np.float64)
    if mass.shape != (len(positions),):
        raise ValueError(f"weights must have length {len(positions)}, got {mass.shape}")
    n_mesh = int(n_mesh)
    out = np.zeros((n_mesh, n_mesh, n_mesh), dtype=dtype)
    _paint(positions, n_mesh / float(box_size), mass, out)
    return out


@numba.njit(cache=True)
def _readout(mesh, positions, inv_cell, out):
    n = mesh.shape[0]
    inv_n = 1.0 / n
    t = mesh.dtype.type
    for p in range(positions.shape[0]):
        i0, i1, wx0, wx1 = cic_weights(positions[p, 0] * inv_cell - 0.5, n, inv_n, t, False)
        j0, j1, wy0, wy1 = cic_weights(positions[p, 1] * inv_cell - 0.5, n, inv_n, t, False)
        k0, k1, wz0, wz1 = cic_weights(positions[p, 2] * inv_cell - 0.5, n, inv_n, t, False)
        # The x weight times the bilinear interpolation in each of the two (y, z) planes.
        lower_plane = (
            mesh[i0, j0, k0] * (wy0 * wz0) + mesh[i0, j0, k1] * (wy0 * wz1)
            + mesh[i0, j1, k0] * (wy1 * wz0) + mesh[i0, j1, k1] * (wy1 * wz1)
        )  # fmt: skip
        upper_plane = (
            mesh[i1, j0, k0] * (wy0 * wz0) + mesh[i1, j0, k1] * (wy0 * wz1)
            + mesh[i1, j1, k0] * (wy1 * wz0) + mesh[i1, j1, k1] * (wy1 * wz1)
        )  # fmt: skip
        out[p] = wx0 * lower_plane + wx1 * upper_plane


def readout(mesh, positions, box_size):
    """CIC interpolation of a periodic mesh at particle positions (Mpc/h), serially.

    The adjoint of :func:`paint` (and of the fast paints), so a force read this
    way conserves momentum.

    Parameters
    ----------
    mesh : (n, n, n) array
        Values at the cell centres.
    positions : (N, 3) array
        Comoving positions in Mpc/h (wrapped periodically).
    box_size : float
        Box side in Mpc/h.

    Returns
    -------
    (N,) array of ``mesh.dtype``
        The interpolated values (weights and sums formed in ``mesh.dtype``).
    """
    positions = as_positions(positions)
    mesh = np.ascontiguousarray(mesh)
    out = np.empty(len(positions), dtype=mesh.dtype)
    _readout(mesh, positions, mesh.shape[0] / float(box_size), out)
    return out
