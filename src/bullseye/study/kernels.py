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
import time

from .executor import start_guarded_python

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


#: Study stage -> the groups of :data:`STAGE_KERNELS` its tasks call: what a stage waits for
#: while the compile-ahead process runs (``points`` calls none).
STAGE_NEEDS = {
    "bias": ("bias",),
    "points": (),
    "slices": ("slices",),
    "statistics": ("statistics",),
    "multipoles": ("slices", "estimate"),
}


def wait_for_kernels(process, stage, poll=0.05):
    """Wait until the compile-ahead ``process`` has cached the kernels ``stage`` calls
    (:data:`STAGE_NEEDS`), or has ended: a stage then runs while the process compiles the
    next stages' kernels, and no kernel compiles twice. A stage not listed, or a cache
    that cannot be inspected, waits for the process to end."""
    groups = STAGE_NEEDS.get(stage)
    names = [k for g in groups or () for k in STAGE_KERNELS[g]]
    if groups is None or any(_index_path(_dispatcher(n)) is None for n in names):
        process.wait()
        return
    while process.poll() is None and cold_kernels(groups):
        time.sleep(poll)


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


# --- compiling ahead, in a worker, while the first simulations run --------------------------


def compile_ahead(config_path):
    """Compile the kernels a study calls after its simulations, on a tiny synthetic box.

    Run in a process of its own (:func:`start_compile_ahead`) while the first simulation
    compiles and runs, on the core that the serial compile leaves idle: the PM kick, then
    the study's first bias, slices and statistics tasks (their parameters, so that the
    kernels get the argument types of the run) and the estimate's multipoles, on a 24^3 box
    of random clumps. The machine code lands in numba's cache, where the run's tasks find
    it. Only the cache is written; the tiny outputs go with a temporary directory, and a
    step that fails on the synthetic box only leaves its kernels to the run.

    Parameters
    ----------
    config_path : path
        The run's resolved ``config.toml``.

    Returns
    -------
    list of str
        The steps that ran through (``kick``, ``bias``, ``slices``, ``statistics``,
        ``multipoles``).
    """
    import tempfile
    from pathlib import Path

    from . import stages
    from .config import load
    from .tasks import plan

    tasks = plan(load(config_path))
    first = {}
    for t in tasks.values():
        first.setdefault(t.kind, t)
    done = []

    def step(name, function, *args):
        try:
            function(*args)
            done.append(name)
        except Exception:  # the run meets, and reports, any real error
            pass

    step("kick", _compile_kick)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        snapshot = tmp / "snapshot.h5"
        _write_tiny_snapshot(snapshot)
        if "bias" in first:
            step("bias", stages.bias, first["bias"], [str(snapshot)], str(tmp / "tags.npz"))
        if "slices" in first:
            task = first["slices"]
            files = {part: str(tmp / f"slices_{i}.h5") for i, part in enumerate(task.files)}
            step("slices", stages.slices, task, [str(snapshot)], files)
            statistics = first.get("statistics")
            part = statistics.inputs[0].partition(":")[2] if statistics else None
            if part in files and Path(files[part]).exists():
                source = [files[part]]
                step("statistics", stages.statistics, statistics, source, str(tmp / "s.npz"))
        step("multipoles", _compile_multipoles, snapshot)
    return done


def _compile_multipoles(snapshot_path):
    """The estimate's Kaiser multipoles of a snapshot's particles (float32 positions), as
    :func:`bullseye.inference.kaiser.snapshot_kaiser_betas` measures them."""
    from ..fields.mesh import density_contrast, mesh_size, space_positions
    from ..fields.multipoles import power_multipoles
    from ..snapshots.format import read_snapshot

    snapshot = read_snapshot(snapshot_path, load_initial_conditions=False)
    box = float(snapshot.box_size)
    position = space_positions(snapshot, "redshift", "z")
    delta = density_contrast(position, box, mesh_size(snapshot, None))
    power_multipoles(delta, box, "z", n_particles=len(position), k_max=0.5)


def _compile_kick():
    """The PM's fused kick and drift (float32 meshes and particles, as the engine's)."""
    import numpy as np

    from ..sim import _cic

    n = 2
    force = tuple(np.zeros((n, n, n), np.float32) for _ in range(3))
    particles = np.zeros((n**3, 3), np.float32)
    _cic.kick_drift_lattice(force, particles, n, 10.0, particles.copy(), 0.0, 0.0)


def _write_tiny_snapshot(path, n=24, seed=0):
    """A 24^3 particle box of the paper's cell (1.333 Mpc/h) of random clumps, velocities
    (km/s) and linear density: float32 as a PM run writes."""
    import numpy as np

    from ..sim.snapshot import Snapshot
    from ..snapshots.format import write_snapshot

    rng = np.random.default_rng(seed)
    box = n * 4 / 3
    # Clumps (100 centres, 1 Mpc/h wide): the smoothed slices need a density variance
    # above 1 for their correlation length, as evolved structure has.
    centres = rng.uniform(0, box, (100, 3))
    scatter = rng.normal(0, 1.0, (n**3, 3))
    position = np.mod(centres[rng.integers(0, 100, n**3)] + scatter, box).astype(np.float32)
    snapshot = Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=1.0,
        omega_lambda=0.0,
        h=0.5,
        position=position,
        velocity=rng.normal(0, 300, position.shape).astype(np.float32),
        id=np.arange(n**3, dtype=np.uint64),
        delta_linear=rng.normal(0, 1, (n, n, n)).astype(np.float32),
        attrs={"n_side": n},
    )
    write_snapshot(path, snapshot)


#: The stages whose kernels :func:`compile_ahead` compiles, and the PM kick of simulate: the
#: simulation reaches it after its initial conditions and first paint have compiled.
AHEAD = ("bias", "slices", "statistics", "estimate")
KICK = "sim._cic:_kick_drift_lattice"


def start_compile_ahead(config_path, stages):
    """Start :func:`compile_ahead` in a process of its own when it has work, or None.

    It has work when ``stages`` (those with tasks to run) include ``simulate`` (the
    simulations leave time to compile in) and a kernel of :data:`AHEAD`, or the PM kick,
    is not cached yet. Its output is discarded: it only fills numba's cache.
    """
    if "simulate" not in stages:
        return None
    ahead = set(cold_kernels(AHEAD)) | {KICK} & set(cold_kernels(["simulate"]))
    if not ahead:
        return None
    return start_guarded_python(
        f"from bullseye.study.kernels import compile_ahead; compile_ahead({str(config_path)!r})"
    )
