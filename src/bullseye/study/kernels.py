"""The numba kernels each stage of a run calls, and whether they are compiled yet.

Every kernel is ``numba.njit(cache=True)``: the first run on a machine (or after an
upgrade that changes a kernel's source) compiles each one it calls, which takes longer
than the quick preset's work itself, and writes the machine code to numba's cache
(``__pycache__`` beside the source, or ``NUMBA_CACHE_DIR``); every later process loads
it. :func:`compile_note` is the line a run prints before it compiles, so that a slow first
run says why, and that it happens once.
"""

import importlib
import os

#: Stage -> the kernels (``module:function`` of ``bullseye``) its tasks call from Python;
#: the kernels those call are compiled with them. The estimate's Kaiser multipoles last.
STAGE_KERNELS = {
    "simulate": (
        "sim.ic:_apply_amplitude",
        "sim.ic:_fourier_multiply",
        "sim.ic:_set_column",
        "sim.pm:_lpt_state",
        "sim.pm:_positions",
        "sim.pm:_force_components",
        "sim._cic:_paint_lattice",
        "sim._cic:_kick_drift_lattice",
    ),
    "bias": ("sim._cic:_slab_sort", "sim._cic:_paint_sorted"),
    "slices": ("sim._cic:_slab_sort", "sim._cic:_paint_sorted"),
    "statistics": (
        "stats.paths:_curve_sums",
        "stats.percolation:_packed_keys",
        "stats.percolation:_unpacked_order",
        "stats.percolation:_saddles",
        "stats.percolation:_sweep",
    ),
    "estimate": ("fields.multipoles:_shell_sums", "fields.multipoles:_covariance_sums"),
}


def _dispatcher(name):
    module, function = name.split(":")
    return getattr(importlib.import_module(f"bullseye.{module}"), function)


def _index_path(dispatcher):
    """The numba cache index of a kernel, or None where numba's layout is not the known one
    (numba has no public call for it)."""
    cache = getattr(dispatcher, "_cache", None)
    return getattr(getattr(cache, "_cache_file", None), "_index_path", None)


def cold_kernels(stages):
    """The kernels of ``stages`` that have no cached machine code yet, in stage order.

    Parameters
    ----------
    stages : iterable of str
        Keys of :data:`STAGE_KERNELS` (others are ignored: they call no kernel).

    Returns
    -------
    list of str
        ``module:function`` names; empty when all are cached, or when numba's cache
        cannot be inspected (then nothing is claimed).
    """
    names = list(dict.fromkeys(k for s in stages for k in STAGE_KERNELS.get(s, ())))
    paths = {name: _index_path(_dispatcher(name)) for name in names}
    if any(path is None for path in paths.values()):
        return []
    return [name for name, path in paths.items() if not os.path.exists(path)]


def cache_directory():
    """Where numba keeps the compiled kernels (``NUMBA_CACHE_DIR``, or the package's
    ``__pycache__`` folders)."""
    return os.environ.get("NUMBA_CACHE_DIR") or "__pycache__ beside bullseye's modules"


def compile_note(stages):
    """The line a run prints before its kernels compile, or None when they are cached.

    Parameters
    ----------
    stages : iterable of str
        The stages with tasks to run (``estimate`` for the estimate's kernels).
    """
    cold = cold_kernels(stages)
    if not cold:
        return None
    where = [s for s in STAGE_KERNELS if set(STAGE_KERNELS[s]) & set(cold)]
    return (
        f"numba: compiling {len(cold)} kernels ({', '.join(where)}) on first use; this "
        f"happens once: they are cached in {cache_directory()} for every later run"
    )
