"""``bullseye estimate``: f, f sigma8, Omega_m and b of a data set from a calibration.

The data are the boxes of a study's model (a run directory), snapshots (sliced and
measured here with the calibration's own settings) or slice files. Their summary
vector is the mean over boxes of each box's summaries
(:mod:`bullseye.inference.summaries`); analysed together, m boxes of the calibration's
size have ``volume_factor = m``. The posterior
(:func:`bullseye.inference.posterior.posterior_summary`) is given for each statistic
alone, the Bull's Eye statistics together, the Kaiser beta with b known (with b
marginalised over a flat prior the Kaiser beta = f/b alone constrains little), and all
jointly: one row each in ``estimate.csv``.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from threadpoolctl import threadpool_limits

from .._errors import BullseyeError
from .._io import temporary_is_stale
from ..sim.cosmology import growth_rates_today
from ..study import config as config_module
from ..study.table_formats import write_csv
from .calibration import (
    default_calibration_path,
    grid_and_anchor,
    model_of,
    node_arrays,
    read_calibration,
    study_data,
)
from .estimate_result import Estimate
from .marginals import posterior_edges, truth_edges
from .posterior import QUANTITIES, posterior_summary
from .setup import compare, setup_of, setup_of_slices
from .summaries import slice_summaries, study_summaries

#: (statistic set, b known) of the rows of an estimate, in order.
ESTIMATES = (
    ("paths", False),
    ("delta_phi", False),
    ("kaiser", False),
    ("kaiser", True),
    ("bullseye", False),
    ("joint", False),
)
#: Statistic set -> what it holds (docs/estimate.md).
SET_DESCRIPTIONS = {
    "paths": "median void and structure path ratios at the calibration's filling factors",
    "delta_phi": "median delta_phi = phi_L - phi_T",
    "kaiser": "Kaiser beta from P2/P0 of the same boxes",
    "bullseye": "paths and delta_phi",
    "joint": "paths, delta_phi and Kaiser beta",
}
STATISTICS = ("median", "lo68", "hi68", "lo95", "hi95")
#: Columns of estimate.csv (f, Omega_m, sigma8, b and f sigma8 are dimensionless): the
#: summaries, the truth of a simulated model (empty when unknown), and the prior-edge flags
#: (docs/outputs.md): ``posterior_at_prior_edge`` lists ``NAME low|high`` where the
#: posterior piles up at its flat prior's edge
#: (:func:`bullseye.inference.marginals.posterior_edges`), ``truth_at_prior_edge`` where
#: the truth sits on an edge or ``NAME outside`` it; both separated by "; ", empty if none.
COLUMNS = (
    "data",
    "statistics",
    "b_known",
    "n_boxes",
    "volume_factor",
    *(f"{q}_{s}" for q in QUANTITIES for s in STATISTICS),
    *(f"truth_{q}" for q in QUANTITIES),
    "posterior_at_prior_edge",
    "truth_at_prior_edge",
)


def set_components(names, statistic_set):
    """The component names of a statistic set among a calibration's ``names``."""
    paths = [n for n in names if n.startswith(("void_ratio", "structure_ratio"))]
    groups = {
        "paths": paths,
        "delta_phi": [n for n in names if n == "delta_phi"],
        "kaiser": [n for n in names if n == "kaiser_beta"],
    }
    groups["bullseye"] = groups["paths"] + groups["delta_phi"]
    groups["joint"] = groups["bullseye"] + groups["kaiser"]
    if statistic_set not in groups:
        raise BullseyeError(f"unknown statistic set {statistic_set!r} (known: {', '.join(groups)})")
    return groups[statistic_set]


def estimate_rows(
    model,
    values,
    label,
    b=None,
    priors=None,
    volume_factor=None,
    sets=None,
    posteriors=None,
    truth=None,
):
    """The rows of one data set: a posterior summary per statistic set.

    Parameters
    ----------
    model : bullseye.inference.posterior.CalibratedModel
    values : (m, d) array
        Per-box summary vectors of the data (``model.names`` order; NaN where missing).
    label : str
        The data's name in the ``data`` column.
    b : float or None
        The tracers' bias when known (its mean over boxes); rows with b known are left
        out without it.
    priors : dict or None
        Flat prior bounds, name -> (low, high).
    volume_factor : float or None
        Analysed volume over one calibration box (default: the number of boxes).
    sets : sequence of (set, b known) or None
        The rows (default :data:`ESTIMATES`).
    posteriors : dict or None
        When given, filled with row label (the set, `` (b known)`` added) -> (GridPosterior,
        quantity -> array on its grid), for the figures.
    truth : dict or None
        The data's true quantities when known (a simulated model: f, f_sigma8, omega_m,
        sigma8, b), for the ``truth_*`` columns and ``truth_at_prior_edge``.

    Returns
    -------
    list of dict
        Keyed by :data:`COLUMNS`.
    """
    values = np.atleast_2d(np.asarray(values, dtype=np.float64))
    data = _mean_over_boxes(values)
    m = values.shape[0]
    volume_factor = float(m if volume_factor is None else volume_factor)
    rows = []
    # One BLAS thread: the emulator's products on the grid are small (8192 points by tens
    # of terms), and a second thread doubled their CPU time and, on a loaded machine,
    # tripled their wall time (docs/benchmarks.md, issue 24).
    with threadpool_limits(1):
        for statistic_set, b_known in sets or ESTIMATES:
            names = set_components(model.names, statistic_set)
            idx = model.component_indices(names)
            if not names or not np.all(np.isfinite(data[idx])):
                continue  # e.g. slice files carry no Kaiser beta
            if b_known and (b is None or not math.isfinite(b)):
                continue
            fixed = {"b": float(b)} if b_known else None
            summary, posterior, grid = posterior_summary(
                model, data, idx, volume_factor=volume_factor, fixed=fixed, priors=priors, full=True
            )
            if posteriors is not None:
                posteriors[statistic_set + (" (b known)" if b_known else "")] = (posterior, grid)
            row = {
                "data": label,
                "statistics": statistic_set,
                "b_known": bool(b_known),
                "n_boxes": m,
                "volume_factor": volume_factor,
            }
            for q in QUANTITIES:
                for s in STATISTICS:
                    row[f"{q}_{s}"] = summary[q][s]
            for q in QUANTITIES:
                row[f"truth_{q}"] = (truth or {}).get(q)
            row["posterior_at_prior_edge"] = "; ".join(posterior_edges(posterior))
            row["truth_at_prior_edge"] = "; ".join(truth_edges(truth, posterior.axes))
            rows.append(row)
    return rows


def _mean_over_boxes(values):
    out = np.full(values.shape[1], math.nan)
    for j in range(values.shape[1]):
        column = values[:, j][np.isfinite(values[:, j])]
        if len(column) == values.shape[0]:
            out[j] = column.mean()
    return out


# --- data sets in, estimate.csv and figures out ---------------------------------------


@dataclass(frozen=True)
class DataSet:
    """One data set: its name, per-box summaries (m, d), bias if known, and setup.

    ``truth`` holds the parameters of a simulated model (omega_m, sigma8, b), for the
    figures; None for snapshots and slices of unknown origin. ``unknown`` is how the setup
    check treats what the data do not record (slice files carry no PM or spectrum
    record: ``"skip"``; everything else ``"refuse"``).
    """

    label: str
    values: np.ndarray
    b: float | None
    setup: object
    truth: dict | None = None
    unknown: str = "refuse"


def _is_run_dir(path):
    return path.is_dir() and (path / "config.toml").exists()


def run_dir_datasets(
    run_dir, calibration, models=None, executor=None, refused=None, tracer_kind=True
):
    """The data sets of a run directory: one per model (all of it unless ``models``).

    A model whose setup differs from the calibration's in what is known before its
    summaries are measured (box, slicing, spectrum, background, tracer kind) is refused
    before that cost: with ``models`` given, as an error; else its one line goes to
    ``refused`` (a list) and the others are measured. ``tracer_kind`` False leaves the
    kind out (:func:`.setup.compare`).
    """
    config = config_module.load(run_dir / "config.toml")
    known = [m.name for m in config.models]
    for name in models or ():
        if name not in known:
            raise BullseyeError(f"--models: {name!r} is not a model of {run_dir}")
    names = []
    for name in models or known:
        data = setup_of(config, name)
        differences = compare(calibration.setup, data, unknown="skip", tracer_kind=tracer_kind)
        if not differences:
            names.append(name)
            continue
        line = f"{name}: the calibration does not apply: {'; '.join(differences)}"
        if models or refused is None:
            raise BullseyeError(line)
        refused.append(line)
    if not names:
        more = f" (and {len(refused) - 1} more models)" if len(refused) > 1 else ""
        raise BullseyeError(refused[0] + more)
    summaries = study_summaries(run_dir, config, models=names, executor=executor)
    out = []
    for model in config.models:
        if model.name not in names:
            continue
        s = summaries[model.name]
        values = reordered(s.values, s.names, calibration.names)
        b = float(np.mean(s.b)) if s.b is not None and len(s.b) else None
        parent = model if model.tag is None else model.tag.of
        truth = None
        if getattr(parent, "source", None) == "simulate":
            truth = _truth(parent, b)
        setup = setup_of(config, model.name).with_tracer_density(s.tracer_density)
        out.append(DataSet(model.name, values, b, setup, truth))
    return out


def _truth(model, b):
    """The true quantities of a simulated model: f of its own background at a = 1."""
    f = float(growth_rates_today([model.omega_m], [model.omega_lambda])[0])
    return {
        "f": f,
        "f_sigma8": f * model.sigma8,
        "omega_m": model.omega_m,
        "sigma8": model.sigma8,
        "b": b,
    }


def reordered(values, names, wanted):
    """``values`` (m, len(names)) as columns of ``wanted`` (NaN where absent)."""
    values = np.atleast_2d(np.asarray(values, dtype=np.float64))
    out = np.full((values.shape[0], len(wanted)), math.nan)
    for j, name in enumerate(wanted):
        if name in names:
            out[:, j] = values[:, list(names).index(name)]
    return out


def snapshot_run(paths, calibration, work_dir=None, executor=None, quiet=True, tracer_kind=True):
    """Slice and measure snapshot files with the calibration's own settings; the run dir.

    ``tracer_kind`` False leaves the tracer kind out of the setup check (as
    :func:`check_setup`'s: the robustness study estimates other kinds on purpose).
    """
    data = study_data(calibration)
    data["models"] = [{"name": "data", "snapshots": [str(Path(p).resolve()) for p in paths]}]
    config = config_module.from_dict(data)
    # What the snapshots' attributes tell (box, particles, steps, background) is checked
    # before anything is written; the tracer density, once measured, by check_setup.
    differences = compare(
        calibration.setup, setup_of(config, "data"), unknown="skip", tracer_kind=tracer_kind
    )
    if differences:
        raise BullseyeError(f"data: the calibration does not apply: {'; '.join(differences)}")
    work_dir = Path(work_dir or f"bullseye-estimate-{config.hash()[:12]}")
    # the pipeline (numba, scipy.fft: 0.5 s) only for snapshot inputs, not for a run's
    from ..study.pipeline import run

    run(config, work_dir, executor=executor, quiet=quiet, collect=False)
    return work_dir


def load_datasets(inputs, calibration, models=None, executor=None, quiet=True, refused=None):
    """The data sets of the command line's inputs and the directory outputs go to
    (models of a run directory refused early are added to ``refused``)."""
    paths = [Path(p) for p in inputs]
    for p in paths:
        if not p.exists():
            raise BullseyeError(f"{p}: no such file or directory")
    if len(paths) == 1 and _is_run_dir(paths[0]):
        return run_dir_datasets(paths[0], calibration, models, executor, refused), paths[0]
    if any(p.is_dir() for p in paths):
        raise BullseyeError(f"{paths[0]}: not a run directory (it has no config.toml)")
    if _are_slice_files(paths):
        setup = calibration.setup
        phis, stride = setup.filling_factors, setup.path_stride
        s = slice_summaries([str(p) for p in paths], filling_factors=phis, path_stride=stride)
        values = reordered(s.values, s.names, calibration.names)
        slices_setup = setup_of_slices([str(p) for p in paths], stride, phis)
        return [DataSet("slices", values, None, slices_setup, unknown="skip")], paths[0].parent
    run_dir = snapshot_run(paths, calibration, executor=executor, quiet=quiet)
    return run_dir_datasets(run_dir, calibration, ["data"], executor), run_dir


def _are_slice_files(paths):
    """True when every file is a slice set of ``bullseye slices`` (else: snapshots)."""
    kinds = []
    for p in paths:
        try:
            with h5py.File(p, "r") as f:
                kinds.append("slices" in f and "smoothing_fraction" in f.attrs)
        except OSError:
            raise BullseyeError(f"{p}: not an HDF5 snapshot or slice file") from None
    if any(kinds) and not all(kinds):
        raise BullseyeError("inputs: give snapshot files or slice files, not both")
    return all(kinds)


def check_setup(calibration, dataset, tracer_kind=True):
    """Refuse, in one line, a data set whose setup differs from the calibration's.

    ``tracer_kind`` False leaves the tracer kind out (:func:`.setup.compare`).
    """
    differences = compare(
        calibration.setup, dataset.setup, unknown=dataset.unknown, tracer_kind=tracer_kind
    )
    if differences:
        raise BullseyeError(
            f"{dataset.label}: the calibration does not apply: {'; '.join(differences)}"
        )


def estimate(
    inputs,
    calibration=None,
    output=None,
    models=None,
    b=None,
    priors=None,
    figures=True,
    executor=None,
    quiet=True,
    pdf=False,
):
    """f, f sigma8, Omega_m, sigma8 and b of each data set of ``inputs``.

    Parameters
    ----------
    inputs : path or list of paths
        A run directory, snapshot files, or slice files.
    calibration : path or None
        Calibration file (default: the shipped ``bullseye/data/calibration_default.h5``).
    output : path or None
        The CSV (default ``<run dir>/estimate/estimate.csv``).
    models : list of str or None
        The run's models to estimate (default: all).
    b : float or None
        The tracers' bias, when known (default: the measured b of a tagged model, 1 for
        an untagged simulated one, unknown otherwise).
    priors : dict or None
        name -> (low, high) flat priors on omega_m, sigma8, b.
    figures : bool
        Write the posterior and calibration figures beside the CSV, as PNG (what the
        report embeds).
    executor : Executor or None
    quiet : bool
    pdf : bool
        Also write the figures as PDF (print copies; a third of the figures' time). Without
        it a PDF of an earlier estimate beside the new PNG is removed, as it would show
        another estimate.

    Returns
    -------
    Estimate
    """
    if isinstance(inputs, str | Path):
        inputs = [inputs]
    calibration = read_calibration(calibration or default_calibration_path())
    calibrated = model_of(calibration)
    refused = []
    datasets, base = load_datasets(inputs, calibration, models, executor, quiet, refused)
    if models is None and (len(datasets) > 1 or refused):
        datasets = _applicable(calibration, datasets, refused)
    for dataset in datasets:
        check_setup(calibration, dataset)
    rows, figure_paths, posteriors = [], [], []
    output = Path(output or base / "estimate" / "estimate.csv")
    for dataset in datasets:
        posteriors.append({} if figures else None)
        known = b if b is not None else dataset.b
        data = (calibrated, dataset.values, dataset.label, known, priors)
        rows += estimate_rows(*data, posteriors=posteriors[-1], truth=dataset.truth)
    output.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(output)
    # The table first: a kill while the figures are drawn leaves the table, never figures
    # without it (every file is written atomically).
    write_csv(output, COLUMNS, rows)
    if figures:
        formats = ("png", "pdf") if pdf else ("png",)
        with threadpool_limits(1):  # the emulator's curves: small products, as the rows'
            figure_paths = _figures(
                calibrated, calibration, datasets, posteriors, output.parent, formats
            )
    return Estimate(rows, output, figure_paths, refused, calibration.precision)


def _applicable(calibration, datasets, refused):
    """A whole run directory's data sets the calibration applies to; the others' one-line
    reasons go to ``refused`` (an open low-Omega model against a flat calibration, say)."""
    kept = []
    for dataset in datasets:
        try:
            check_setup(calibration, dataset)
            kept.append(dataset)
        except BullseyeError as exc:
            refused.append(str(exc))
    if not kept:
        more = f" (and {len(refused) - 1} more models)" if len(refused) > 1 else ""
        raise BullseyeError(refused[0] + more)
    return kept


def _remove_stale_temporaries(output):
    """Remove the temporaries that killed estimates left beside ``output`` (this host's).

    Only those of an estimate's own files (the table, the ``posterior*`` and
    ``calibration*`` figures), judged by :func:`bullseye._io.temporary_is_stale`; the
    directory may be the user's working directory, so nothing else is touched.
    """
    prefixes = (f".{output.name}.", ".posterior", ".calibration")
    for path in output.parent.glob(".*.tmp"):
        if path.name.startswith(prefixes) and temporary_is_stale(path):
            path.unlink(missing_ok=True)


#: The figures of an estimate, beside its table: one file of each for every data set.
FIGURES = ("posterior", "calibration_curves")


def _figures(calibrated, calibration, datasets, posteriors, directory, formats):
    """The posterior figure (the rows' own posteriors) and the calibration figure, each
    one file for every data set (:data:`FIGURES`) in each of ``formats``; a file of an
    earlier estimate in a format not asked for is removed (it would show that one)."""
    # matplotlib only when drawing: --no-figures, the validation's and robustness
    # studies' estimates and the tests never import it (start-up time, issue 24)
    from .figures import calibration_figure, posterior_figure, write_figure

    for name in FIGURES:
        for ext in {"png", "pdf"} - set(formats):
            (directory / f"{name}.{ext}").unlink(missing_ok=True)
    by_data = [(d.label, p, d.truth) for d, p in zip(datasets, posteriors, strict=True)]
    figure = posterior_figure(by_data, calibrated.background)
    paths = write_figure(figure, directory, "posterior", formats=formats)
    params, means, errors = node_arrays(grid_and_anchor(calibration.nodes)[0])
    bands = []
    for dataset in datasets:
        values = dataset.values
        error = (
            np.nanstd(values, axis=0, ddof=1) / np.sqrt(values.shape[0])
            if len(values) > 1
            else (np.sqrt(np.diag(calibrated.covariance)))
        )
        bands.append((dataset.label, _mean_over_boxes(values), error))
    sigma8 = (datasets[0].truth or {}).get("sigma8") or float(np.median(params[:, 1]))
    figure = calibration_figure(calibrated, params, means, errors, bands, sigma8)
    return paths + write_figure(figure, directory, "calibration_curves", formats=formats)
