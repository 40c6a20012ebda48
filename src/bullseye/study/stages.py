"""The bodies of the study's tasks: thin calls into the stages before the study.

A task function is called as ``fn(task, input_paths, out)`` in a worker, ``out``
being the temporary path of its output (or, for a task with several files, the dict
part -> path of them, each of which it writes atomically); it returns a small
JSON-able result for the task's record (:func:`bullseye.study.rundir.execute_task`).
"""

import json
import zipfile

import numpy as np


def savez(path, **arrays):
    """Write arrays as an uncompressed ``.npz`` whose bytes depend only on the arrays.

    ``np.savez`` stamps each member with the time of writing, so the same results
    written twice differ; here every member carries the zip epoch (1980-01-01).
    The file reads back with ``np.load``. ``path`` is used as given (no ``.npz``
    appended), so a temporary name from :func:`bullseye._io.atomic_path` works.
    """
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED) as archive:
        for name, value in arrays.items():
            member = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with archive.open(member, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)


def _load_snapshot(path, initial_conditions=False):
    """A snapshot file, or a tracer file as the snapshot of its tracers (a model of
    tracers' slices and points read its tracers where the others read their snapshot)."""
    from ..tracers.tracer_file import read_points

    return read_points(path, load_initial_conditions=initial_conditions)


def _tags(path):
    with np.load(path) as f:
        return f["tags"]


def simulate(task, inputs, tmp):
    """A PM run of the model's cosmology (:func:`bullseye.sim.pm.simulate`)."""
    from ..sim.cosmology import Cosmology
    from ..sim.pm import SimulationConfig
    from ..sim.pm import simulate as run_pm
    from ..snapshots.format import write_snapshot

    cosmology = Cosmology(**task.params["cosmology"])
    snapshot = run_pm(cosmology, SimulationConfig(**task.params["simulation"]))
    write_snapshot(tmp, snapshot)
    return {"n_particles": int(snapshot.n_particles)}


def bias(task, inputs, tmp):
    """Lagrangian tags at nu, or at the nu giving ``target_bias``, and their measured b.

    The tagging field is the task's ``kernel`` (and ``radius``, Mpc/h, for the gaussian
    one): :func:`bullseye.fields.bias.tagging_field`. The measured dict names them
    (``kernel``, and ``radius_mpc_h`` for the gaussian kernel).
    """
    from ..fields.bias import bias_k_max, find_nu_for_bias, measure_bias, tag_particles

    p = task.params
    kernel, radius = p["kernel"], p["radius"]
    snapshot = _load_snapshot(inputs[0], initial_conditions=True)
    nu = p["nu"]
    if p.get("target_bias"):
        nu = find_nu_for_bias(snapshot, p["target_bias"], kernel=kernel, smoothing_radius=radius)
    tags = tag_particles(snapshot, nu=nu, kernel=kernel, smoothing_radius=radius)
    tags = np.asarray(tags, dtype=bool)
    k_max = bias_k_max(snapshot.box_size)  # the search's default k_max too
    measured = measure_bias(snapshot, tags, nu=nu, k_max=k_max)
    measured = {k: float(v) for k, v in measured.items()}
    measured["k_max_h_mpc"] = k_max
    measured["kernel"] = kernel
    if radius is not None:
        measured["radius_mpc_h"] = float(radius)
    savez(tmp, tags=tags, id=snapshot.id, measured=np.array(json.dumps(measured)))
    return measured


def halos(task, inputs, tmp):
    """The FoF halos of one snapshot (:func:`bullseye.tracers.halos.find_halos`)."""
    from ..tracers.halos import find_halos, write_halos

    p = task.params
    catalog = find_halos(_load_snapshot(inputs[0]), p["linking_length"], p["min_members"])
    write_halos(tmp, catalog)
    return {"n_halos": len(catalog.mass)}


def tracers(task, inputs, tmp):
    """The tracers of a model of a registered kind (:func:`bullseye.fields.bias.draw_tracers`).

    Inputs: the snapshot, and the halos for a kind that needs them. Returns the count,
    the number density ((h/Mpc)^3), b_sigma8 and b_power against all particles
    (:func:`bullseye.fields.bias.measure_tracer_bias`, the tracers' Poisson noise off)
    and, for a Lagrangian target bias, the nu found.
    """
    from ..fields.bias import bias_k_max, draw_tracers, measure_tracer_bias
    from ..tracers.tracer_file import write_tracers

    p = task.params
    snapshot = _load_snapshot(inputs[0], initial_conditions=p["kind"] == "lagrangian")
    catalog = None
    if len(inputs) > 1:
        from ..tracers.halos import read_halos

        catalog = read_halos(inputs[1])
    params = dict(p["parameters"])
    if p["target_bias"]:
        del params["nu"]  # found for the target
    drawn = draw_tracers(
        snapshot, p["kind"], p["seed"], p["number_density"], catalog,
        target_bias=p["target_bias"], **params,
    )  # fmt: skip
    write_tracers(tmp, drawn)
    result = {"n_tracers": drawn.n_tracers, "number_density": drawn.number_density}
    if drawn.n_tracers:  # b as the bias task measures it (the estimator's b-known rows)
        measured = measure_tracer_bias(snapshot, drawn, k_max=bias_k_max(snapshot.box_size))
        result.update(b_sigma8=measured["b_sigma8"], b_power=measured["b_power"])
    for key in ("nu", "log_m_min_used"):
        if drawn.provenance.get(key) is not None:
            result[key] = float(drawn.provenance[key])
    return result


def points(task, inputs, tmp):
    """The Fig. 2 point map of one slice (:func:`bullseye.fields.points.point_map`)."""
    from ..fields.points import point_map

    p = task.params
    snapshot = _load_snapshot(inputs[0])
    tags = _tags(inputs[1]) if len(inputs) > 1 else None
    m = point_map(snapshot, tags, p["axis"], p["cell_size"], p["number_density"], p["seed"])
    savez(
        tmp,
        position=m.position,
        box_size=np.float64(m.box_size),
        cell_size=np.float64(m.cell_size),
        line_of_sight=np.array(m.line_of_sight),
    )
    return {"n_points": len(m.position), "wanted": m.wanted}


def slices(task, inputs, files):
    """Every space and line of sight of one snapshot (:func:`bullseye.slice_ensembles`)."""
    from ..fields.slices import slice_ensembles, write_slices

    p = task.params
    snapshot = _load_snapshot(inputs[0])
    tags = _tags(inputs[1]) if len(inputs) > 1 else None
    # The same sets, bit for bit, as slice_ensemble per space and axis.
    sets = slice_ensembles(
        snapshot,
        p["spaces"],
        p["axes"],
        tags=tags,
        stride=p["stride"],
        thickness=p["thickness"],
        cell_size=p["cell_size"],
        smoothing_fraction=p["smoothing_fraction"],
        extra_smoothing=p.get("extra_smoothing", 0.0),  # the slicing rule's, at sparse tracers
    )
    n_slices = {}
    for (space, axis), sliceset in sets.items():
        write_slices(files[f"{space}/{axis}"], sliceset)  # atomically
        n_slices[f"{space}/{axis}"] = len(sliceset.slices)
    return {"n_slices": n_slices}


def statistics(task, inputs, tmp):
    """Path lengths and percolation of each slice of one set (:func:`bullseye.measure_slices`)."""
    from .. import _fft
    from ..fields.slice_file import read_slices
    from ..stats.measure import measure_slices

    p = task.params
    sliceset = read_slices(inputs[0])
    # This process's share of the cores (the executor sets it for --workers N), so
    # N workers do not each start a thread per core; the result does not depend on it.
    lines = sliceset.line_families(p["path_stride"])
    columns = measure_slices(
        sliceset.slices,
        sliceset.line_of_sight_array_axis,
        p["filling_factors"],
        lines=lines,
        threads=_fft.workers(),
    )
    columns = {k: np.asarray(v) for k, v in columns.items()}
    index = columns["slice"].astype(np.int64)
    columns["plane_index"] = np.asarray(sliceset.plane_index)[index]
    columns["correlation_length_mpc_h"] = np.asarray(sliceset.correlation_length)[index]
    columns["smoothing_length_mpc_h"] = np.asarray(sliceset.smoothing_length)[index]
    savez(tmp, **columns)
    # The first row/column of the lines (cells; path_stride // 2 off the planes) in the record.
    return {"rows": len(index), "line_offset": getattr(lines["line_of_sight"], "offset", None)}


def multipoles(task, inputs, tmp):
    """P0, P2, P4 of one box's tracers in redshift space along each line of sight, and
    their b = P_tm / P_mm (:mod:`bullseye.fields.box_multipoles`)."""
    from ..fields.box_multipoles import (
        box_multipoles,
        box_multipoles_arrays,
        drawn_cross_bias,
        tracer_cross_bias,
    )
    from ..tracers.tracer_file import is_tracer_file

    p = task.params
    snapshot = _load_snapshot(inputs[0])
    drawn = is_tracer_file(inputs[0])  # then inputs[1] is the parent snapshot
    tags = _tags(inputs[1]).astype(bool) if len(inputs) > 1 and not drawn else None
    # a box under 2 pi / 0.2 = 31.4 Mpc/h keeps its first shell
    k_max = max(float(p["k_max"]), 2 * np.pi / float(snapshot.box_size))
    cell = p["cell_size"]
    if cell is None and p.get("cell_size_off_grid") is not None:
        grid = round(snapshot.n_particles ** (1 / 3))
        if "n_side" not in snapshot.attrs and grid**3 != snapshot.n_particles:
            cell = p["cell_size_off_grid"]
    if drawn:  # a sparse draw: its Poisson noise comes off, b against the parent's matter
        measured = box_multipoles(snapshot, None, p["axes"], k_max, cell, subtract_shot_noise=True)
        b_cross, b_cross_error = drawn_cross_bias(_load_snapshot(inputs[1]), snapshot, cell)
    else:
        measured = box_multipoles(snapshot, tags, p["axes"], k_max, cell)
        b_cross, b_cross_error = tracer_cross_bias(snapshot, tags, cell)
    extra = {"b_cross": b_cross, "b_cross_error": b_cross_error, "model": p["model"]}
    savez(tmp, **box_multipoles_arrays(measured, extra))
    return {
        "n_tracers": measured["n_tracers"],
        "number_density_h3_mpc3": measured["number_density"],
        "shot_noise_subtracted": measured["shot_noise_subtracted"],
        "b_cross": b_cross,
        "b_cross_error": b_cross_error,
    }


#: Task kind -> its function.
TASK_FUNCTIONS = {
    "simulate": simulate,
    "halos": halos,
    "bias": bias,
    "tracers": tracers,
    "points": points,
    "slices": slices,
    "statistics": statistics,
    "multipoles": multipoles,
}
