"""The one FFT wrapper: real 3-D (and 2-D) transforms through scipy.fft.

scipy.fft (pocketfft) splits a multi-dimensional transform into independent
1-D transforms across threads, so its results are bit-identical for any
number of workers; it also brings no OpenMP runtime to fight numba's.
"""

import os

import scipy.fft

_WORKERS = None


def workers():
    """Number of threads given to the FFTs: ``BULLSEYE_THREADS`` or all cores."""
    global _WORKERS
    if _WORKERS is None:
        _WORKERS = int(os.environ.get("BULLSEYE_THREADS", os.cpu_count() or 1))
    return _WORKERS


def set_workers(n):
    """Set the FFT thread count (used by tests and ``--threads``)."""
    global _WORKERS
    _WORKERS = max(1, int(n))


def rfftn(field, axes=None):
    """Forward real FFT (unnormalised, numpy sign convention)."""
    return scipy.fft.rfftn(field, axes=axes, workers=workers())


def irfftn(field_k, shape, axes=None, overwrite=False):
    """Inverse real FFT normalised by 1/N, so ``irfftn(rfftn(x), x.shape) == x``.

    ``overwrite=True`` lets the transform destroy ``field_k``: the complex
    passes then run in place in its memory (``scipy.fft.ifftn`` with
    ``overwrite_x``) and only the last, complex-to-real pass allocates its
    output, where ``scipy.fft.irfftn`` first copies the whole half mesh
    (at 256^3 a 68 MB temporary and ~0.025 s of the ~0.12 s transform,
    docs/benchmarks.md). The result equals ``scipy.fft.irfftn``'s up to the
    rounding of the 1/N normalisation, which is applied per pass (bit-identical
    when the sizes are powers of two).
    """
    w = workers()
    if not overwrite:
        return scipy.fft.irfftn(field_k, s=shape, axes=axes, workers=w)
    axes = tuple(range(-len(shape), 0)) if axes is None else tuple(axes)
    if len(axes) != len(shape):
        raise ValueError("shape and axes must have the same length")
    if len(axes) > 1:
        field_k = scipy.fft.ifftn(
            field_k, s=shape[:-1], axes=axes[:-1], workers=w, overwrite_x=True
        )
    return scipy.fft.irfft(field_k, n=shape[-1], axis=axes[-1], workers=w, overwrite_x=True)


def wavenumbers(n, box_size, real=False):
    """Angular wavenumbers of an ``n``-point periodic axis of length ``box_size``.

    Parameters
    ----------
    n : int
        Points along the axis.
    box_size : float
        Length of the axis in Mpc/h.
    real : bool
        The half axis of a real transform (last axis of ``rfftn``).

    Returns
    -------
    numpy.ndarray
        k in h/Mpc.
    """
    import numpy as np

    d = box_size / n
    freq = scipy.fft.rfftfreq(n, d) if real else scipy.fft.fftfreq(n, d)
    return 2 * np.pi * freq
