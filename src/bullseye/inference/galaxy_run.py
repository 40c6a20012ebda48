"""The galaxy calibration's estimate of a finished study: one row per model and statistic set.

Each estimable model (:mod:`.galaxy_data`) is estimated with the calibration of its family
and statistic set from the bundle whose spectrum its particles share (the shipped
``camb_planck18`` design, or its BBKS twin for the paper presets). A model of R
realizations is the mean of its R summary vectors, of R times one design box's volume. The
row says which calibration was used, the posterior of f, f sigma8, Omega_m, sigma8 and b_eff
(mean, sd, 68% and 95% intervals, a prior-edge flag), and, where the study knows the truth,
the truth and the posterior's CDF there. Models that no calibration takes get one line
saying why, never a guess.
"""

import csv
from importlib import resources
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from .._version import __version__
from ..fields.slicing_rule import rule_name
from ..study import config as study_config
from .challenge import true_outputs
from .design import spec_from_dict, spectrum_label
from .estimate_result import Estimate
from .galaxy_bundle import read_bundle, read_bundle_header
from .galaxy_data import check_settings, model_data
from .galaxy_estimate import estimate
from .training import flat_growth_rate

#: The shipped bundles, by the spectrum label of their boxes (data/).
SHIPPED = {
    "camb_planck18": "galaxy_calibration_camb.h5",
    "bbks gamma 0.225 n_s 1": "galaxy_calibration_bbks.h5",
}
#: The statistic sets of the run's estimate (every set of the bundle is available).
RUN_SETS = ("bullseye", "multipoles", "joint")
#: The outputs with a truth a study knows.
TRUTHS = ("f", "f_sigma8", "omega_m", "sigma8")


def shipped_bundles():
    """{spectrum label: path} of the shipped calibration bundles that exist."""
    data = resources.files("bullseye") / "data"
    return {k: Path(str(data / v)) for k, v in SHIPPED.items() if (data / v).is_file()}


def bundles_for(calibration=None):
    """{spectrum label: path}: the shipped bundles, or the one file given (read to learn
    its spectrum; a 0.8 calibration or another file is refused in one line)."""
    if calibration is None:
        bundles = shipped_bundles()
        if not bundles:
            raise BullseyeError("no galaxy calibration is installed (bullseye/data)")
        return bundles
    bundle = read_bundle_header(calibration)
    return {spectrum_label(bundle.design["spectrum"]): Path(calibration)}


def _bundle_for(data, bundles, cache, sets):
    """The bundle of the data's spectrum, read for its family and ``sets`` only (cached)."""
    spectrum = data.spectrum
    if spectrum not in bundles:
        have = ", ".join(sorted(bundles)) or "none"
        raise BullseyeError(f"no calibration of the spectrum {spectrum!r} (calibrated: {have})")
    path = bundles[spectrum]
    key = (path, data.family)
    if key not in cache:
        cache[key] = read_bundle(path, families=[data.family], sets=sets)
    return cache[key], path


def estimate_model(data, bundle, statistic_set, seed):
    """The :class:`~.galaxy_estimate.Estimate` of one model's data with one set."""
    cal = bundle.get(data.family, statistic_set)
    values = bundle.values_of(statistic_set, data.values.mean(axis=0))
    n_g = float(data.number_density.mean())
    cal.check(data.family, rule_name(), n_g, data.spectrum)
    volume = len(data.values) * cal.setup.box_volume
    return estimate(cal, values, n_g, volume, seed, data.family, rule_name())[0]


#: The outputs of the rows, as the report names them (b_eff is the report's ``b``).
ROW_OUTPUTS = {
    "f": "f",
    "f_sigma8": "f_sigma8",
    "omega_m": "omega_m",
    "sigma8": "sigma8",
    "b_eff": "b",
}
#: A prior edge as the rows name it.
_SIDE = {"lower": "low", "upper": "high"}


def _edge_flags(e):
    """``"omega_m high; f high"``: outputs whose posterior piles against a prior bound."""
    flags = []
    for output, name in ROW_OUTPUTS.items():
        side = e.marginals[output].edge()
        if side:
            flags.append(f"{name} {_SIDE[side]}")
    return "; ".join(flags)


def _truth_flags(truth, cal):
    """``"omega_m high; f high"``: truths on a prior bound, or ``outside`` it."""
    flags = []
    bounds = {"omega_m": cal.prior["omega_m"], "sigma8": cal.prior["sigma8"]}
    bounds["f"] = tuple(float(v) for v in flat_growth_rate(np.array(bounds["omega_m"])))
    for name, (lo, hi) in bounds.items():
        value, span = truth[name], hi - lo
        if value < lo - 1e-9 * span or value > hi + 1e-9 * span:
            flags.append(f"{name} outside")
        elif value <= lo + 1e-9 * span:
            flags.append(f"{name} low")
        elif value >= hi - 1e-9 * span:
            flags.append(f"{name} high")
    return "; ".join(flags)


def estimate_row(data, e, cal, statistic_set, path):
    """The table's row of one model's estimate with one set (the columns of :func:`csv_columns`)."""
    true = true_outputs(data.truth["omega_m"], data.truth["sigma8"])
    truth = {k: float(v) for k, v in true.items()}
    row = {
        "data": data.name,
        "family": data.family,
        "statistics": statistic_set,
        "b_known": False,
        "n_boxes": len(data.values),
        "volume_factor": float(len(data.values)),
        "number_density_h3_mpc3": float(data.number_density.mean()),
        "calibration": f"{path.name} ({data.spectrum})",
    }
    summary = e.summary()
    for output, name in ROW_OUTPUTS.items():
        m, s = e.marginals[output], summary[output]
        row[f"{name}_median"] = float(m.quantile([0.5])[0])
        for key in ("std", "lo68", "hi68", "lo95", "hi95"):
            row[f"{name}_{key}"] = s[key]
    for output in TRUTHS:
        row[f"truth_{output}"] = truth[output]
        row[f"cdf_{output}"] = e.cdf(output, truth[output])
    row["truth_b"] = float("nan")
    row["posterior_at_prior_edge"] = _edge_flags(e)
    row["truth_at_prior_edge"] = _truth_flags(truth, cal)
    return row


def estimate_study(run_dir, config, bundles=None, sets=RUN_SETS, seed=0, models=None):
    """Rows (dicts, :func:`estimate_row`) of every model's estimate, and the one-line
    refusals of the models no calibration takes.

    Parameters
    ----------
    run_dir : path
    config : RunConfig
    bundles : dict of str to path, optional
        Spectrum label -> bundle file (default :func:`shipped_bundles`).
    sets : sequence of str
    seed : int
    models : sequence of str, optional
        Default every model of the study.

    Returns
    -------
    (list of dict, list of str, dict)
        The rows, the refusals (``"model: why"``), and {(model, set): Estimate}.
    """
    bundles = shipped_bundles() if bundles is None else bundles
    rows, refused, estimates, cache = [], [], {}, {}
    for name in config.model_names if models is None else models:
        try:
            data = model_data(run_dir, config, name)
            bundle, path = _bundle_for(data, bundles, cache, sets)
            check_settings(data.settings, spec_from_dict(bundle.design))
            found = {s: estimate_model(data, bundle, s, seed) for s in sets}
        except BullseyeError as exc:
            refused.append(f"{name}: {exc}")
            continue
        for statistic_set, e in found.items():
            cal = bundle.get(data.family, statistic_set)
            rows.append(estimate_row(data, e, cal, statistic_set, path))
            estimates[(name, statistic_set)] = e
    return rows, refused, estimates


def csv_columns():
    """The estimate table's columns, in order."""
    head = ["data", "family", "statistics", "b_known", "n_boxes", "volume_factor"]
    head += ["number_density_h3_mpc3", "calibration"]
    keys = ("median", "std", "lo68", "hi68", "lo95", "hi95")
    stats = [f"{name}_{k}" for name in ROW_OUTPUTS.values() for k in keys]
    truth = [f"truth_{o}" for o in (*TRUTHS, "b")] + [f"cdf_{o}" for o in TRUTHS]
    return head + stats + truth + ["posterior_at_prior_edge", "truth_at_prior_edge"]


#: Units of the table's columns (docs/outputs.md).
CSV_UNITS = {
    "number_density_h3_mpc3": "tracers per (Mpc/h)^3",
    "f_*": "dimensionless, a = 1 (flat background)",
    "f_sigma8_*": "dimensionless, a = 1",
    "omega_m_*": "dimensionless, a = 1",
    "sigma8_*": "linear rms in 8 Mpc/h top-hat spheres, a = 1",
    "b_*": "dimensionless: b_eff = P_tm / P_mm of the posterior's tracers",
    "cdf_*": "the marginal posterior's CDF at the truth (dimensionless)",
    "*_at_prior_edge": "outputs piled against (or true on, or outside) a prior bound",
}


def write_estimate_csv(path, rows):
    """Write the rows atomically, after a comment line naming the version."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        f.write(f"# bullseye {__version__} galaxy-calibration estimate; units: docs/outputs.md\n")
        writer = csv.DictWriter(f, fieldnames=csv_columns())
        writer.writeheader()
        for row in rows:
            writer.writerow(row)
    return path


def truth_check(rows, statistic_set="joint"):
    """Per model: whether the truth's CDF of f, f sigma8 and Omega_m lies in
    [0.025, 0.975], one-sided where the truth sits on the prior edge (Omega_m = 1)."""
    out = {}
    for row in rows:
        if row["statistics"] != statistic_set:
            continue
        ok = {}
        for output in ("f", "f_sigma8", "omega_m"):
            cdf = row[f"cdf_{output}"]
            at_edge = output in ("f", "omega_m") and row["truth_omega_m"] >= 1.0 - 1e-9
            ok[output] = cdf >= 0.025 if at_edge else 0.025 <= cdf <= 0.975
        out[row["data"]] = ok
    return out


def estimate_run(
    run_dir, bundles=None, seed=0, figures=True, output=None, models=None, pdf=False, sets=RUN_SETS
):
    """The galaxy calibration's estimate of a finished run directory, as the report takes it.

    Writes ``estimate/estimate.csv`` (or ``output``) and, with ``figures``, the marginal
    posteriors (``posterior.png``, as the report embeds it; with ``pdf`` the print copy
    ``posterior.pdf`` too, else an earlier estimate's is removed) beside it, of the
    statistic sets ``sets``.

    Returns
    -------
    bullseye.inference.estimate_result.Estimate
        rows, the table's path, the figures, the refusals.
    """
    # matplotlib only when drawing (bullseye estimate --no-figures, the tests)
    from .figures import write_figure
    from .galaxy_figures import marginals_figure

    run_dir = Path(run_dir)
    if not (run_dir / "config.toml").exists():
        raise BullseyeError(f"{run_dir}: not a run directory (no config.toml)")
    config = study_config.load(run_dir / "config.toml")
    if models is not None:
        unknown = [m for m in models if m not in config.model_names]
        if unknown:
            raise BullseyeError(f"models: {unknown[0]!r} is not a model of the study")
    rows, refused, estimates = estimate_study(
        run_dir, config, bundles, sets=sets, seed=seed, models=models
    )
    if not rows:
        raise BullseyeError(refused[0] if refused else f"{run_dir}: no model to estimate")
    output = Path(output or run_dir / "estimate" / "estimate.csv")
    output.parent.mkdir(parents=True, exist_ok=True)
    write_estimate_csv(output, rows)
    paths = []
    if figures:
        truths = {}
        for row in rows:
            truths[row["data"]] = {o: row[f"truth_{o}"] for o in TRUTHS}
        formats = ("png", "pdf") if pdf else ("png",)
        for ext in {"png", "pdf"} - set(formats):  # an earlier estimate's: it would show that one
            (output.parent / f"posterior.{ext}").unlink(missing_ok=True)
        figure = marginals_figure(estimates, truths)
        paths = write_figure(figure, output.parent, "posterior", formats=formats)
    return Estimate(rows, output, paths, refused)
