"""``bullseye validate``: coverage of the estimator on held-out boxes.

The held-out boxes are declared in the calibration config (``[held_out]``) before the
calibration is made, in a seed group of their own, so that none shares a seed with a
calibration box; the calibration file records the declaration, and the validation
refuses a config whose declaration differs. The boxes are simulated, tagged at each
target b, sliced and measured by the same pipeline; each box is estimated alone
(``volume_factor = 1``) with the frozen calibration, whose file hash the outputs record.
Nothing of the estimator is tuned on them.

Outputs (in the validation's run directory, ``validation/``):

- ``boxes.csv``: per held-out box, b and statistic set, the truth and the estimate of
  f, f sigma8, Omega_m (median, 68% and 95% limits) and the posterior CDF at the truth;
- ``coverage.csv``: per statistic set and quantity, boxes, 68% and 95% coverage counts,
  the mean and rms of (estimate - truth) / sigma, and the pass verdicts of issue 14
  (68%: 58-78 of 100 scaled to the number of boxes; 95%: at least 90%; |mean z| <= 0.2);
- ``coverage.png``/``.pdf``: covered fraction against nominal level;
- ``validation.json``: the calibration's hash, config hash, counts.

The primary sample takes one b per box (b alternating with the realization), so that
its boxes are independent; every (box, b) pair is reported too.
"""

import json
import math
import tomllib
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from ..study.pipeline import run
from ..study.table_formats import write_csv
from . import grid as grid_module
from .estimate import ESTIMATES, set_components
from .posterior import posterior_summary

#: Quantities whose coverage is tested.
TESTED = ("f", "f_sigma8", "omega_m")
BOX_COLUMNS = (
    "model",
    "realization",
    "sample",
    "statistics",
    "b_known",
    "omega_m_true",
    "sigma8_true",
    "b_true",
    "f_true",
    "f_sigma8_true",
    *(f"{q}_{s}" for q in TESTED for s in ("median", "lo68", "hi68", "lo95", "hi95", "cdf")),
)
COVERAGE_COLUMNS = (
    "sample",
    "statistics",
    "b_known",
    "quantity",
    "n_boxes",
    "covered68",
    "covered95",
    "mean_z",
    "rms_z",
    "pass68",
    "pass95",
    "pass_bias",
)


def _truths(model, realization, b, background):
    from .posterior import growth_rate

    parent = model.tag.of
    f = float(growth_rate(np.array([parent.omega_m]), background)[0])
    return {
        "omega_m": parent.omega_m,
        "sigma8": parent.sigma8,
        "b": float(b),
        "f": f,
        "f_sigma8": f * parent.sigma8,
    }


def _cdf(posterior, values, truth):
    weights = posterior.weights()
    return float(np.sum(weights[values < truth]) + 0.5 * np.sum(weights[values == truth]))


def box_rows(calibrated, model, summaries, background, samples):
    """The rows of :data:`BOX_COLUMNS` for every box of one tagged held-out model."""
    rows = []
    for i, r in enumerate(np.asarray(summaries.realizations).tolist()):
        values = np.asarray(summaries.values[i], dtype=np.float64)
        truth = _truths(model, r, summaries.b[i], background)
        for statistic_set, b_known in ESTIMATES:
            idx = calibrated.component_indices(set_components(calibrated.names, statistic_set))
            if not idx or not np.all(np.isfinite(values[idx])):
                continue
            fixed = {"b": truth["b"]} if b_known else None
            summary, posterior, grid_values = posterior_summary(
                calibrated, values, idx, fixed=fixed, full=True
            )
            row = {
                "model": model.name,
                "realization": r,
                "sample": samples(model, r),
                "statistics": statistic_set,
                "b_known": b_known,
                **{f"{q}_true": truth[q] for q in ("omega_m", "sigma8", "b", "f", "f_sigma8")},
            }
            for q in TESTED:
                for s in ("median", "lo68", "hi68", "lo95", "hi95"):
                    row[f"{q}_{s}"] = summary[q][s]
                row[f"{q}_cdf"] = _cdf(posterior, grid_values[q], truth[q])
            rows.append(row)
    return rows


def coverage_rows(rows):
    """Per (sample, statistic set, b known, quantity): coverage counts and z statistics."""
    out = []
    keys = sorted({(r["statistics"], r["b_known"]) for r in rows}, key=str)
    for sample in ("independent", "all"):
        chosen = [r for r in rows if sample == "all" or r["sample"] == "independent"]
        for statistic_set, b_known in keys:
            group = [
                r for r in chosen if (r["statistics"], r["b_known"]) == (statistic_set, b_known)
            ]
            for q in TESTED:
                if not group:
                    continue
                truth = np.array([r[f"{q}_true"] for r in group])
                med = np.array([r[f"{q}_median"] for r in group])
                lo68, hi68 = (np.array([r[f"{q}_{s}"] for r in group]) for s in ("lo68", "hi68"))
                lo95, hi95 = (np.array([r[f"{q}_{s}"] for r in group]) for s in ("lo95", "hi95"))
                n = len(group)
                c68 = int(np.sum((truth >= lo68) & (truth <= hi68)))
                c95 = int(np.sum((truth >= lo95) & (truth <= hi95)))
                sigma = np.maximum(0.5 * (hi68 - lo68), 1e-12)
                z = (med - truth) / sigma
                out.append(
                    {
                        "sample": sample,
                        "statistics": statistic_set,
                        "b_known": b_known,
                        "quantity": q,
                        "n_boxes": n,
                        "covered68": c68,
                        "covered95": c95,
                        "mean_z": float(z.mean()),
                        "rms_z": float(np.sqrt(np.mean(z**2))),
                        "pass68": 0.58 * n <= c68 <= 0.78 * n,
                        "pass95": c95 >= 0.90 * n,
                        "pass_bias": abs(float(z.mean())) <= 0.2,
                    }
                )
    return out


def coverage_curves(rows, statistics="joint"):
    """quantity -> (levels, covered fraction, n) from the posterior CDFs at the truth."""
    group = [r for r in rows if r["statistics"] == statistics and not r["b_known"]]
    group = [r for r in group if r["sample"] == "independent"] or group
    levels = np.linspace(0.05, 0.95, 19)
    curves = {}
    for q in TESTED:
        cdf = np.array([r[f"{q}_cdf"] for r in group])
        covered = [float(np.mean(np.abs(cdf - 0.5) <= level / 2)) for level in levels]
        curves[q] = (levels, np.array(covered), len(group))
    return curves


def validate(calibration_path=None, config_path=None, out_dir=None, executor=None, quiet=False):
    """Run (or resume) the held-out boxes and measure the estimator's coverage.

    Returns
    -------
    dict
        ``validation.json``'s content: calibration hash, counts and the joint verdicts.
    """
    from .calibration import default_calibration_path, file_hash, model_of, read_calibration
    from .figures import coverage_figure, write_figure
    from .summaries import study_summaries

    calibration_path = Path(calibration_path or default_calibration_path())
    calibration = read_calibration(calibration_path)
    spec = grid_module.load_spec(config_path)
    _check_declaration(spec, calibration, config_path)
    config = grid_module.held_out_config(spec)
    out_dir = Path(out_dir or f"bullseye-validation-{config.hash()[:12]}")
    run(config, out_dir, executor=executor, quiet=quiet, collect=False)
    tagged = [m for m in config.models if m.tag is not None]
    summaries = study_summaries(out_dir, config, models=[m.name for m in tagged], executor=executor)
    calibrated = model_of(calibration)
    levels = {m.name: [t.name for t in tagged if t.tag.of.name == m.tag.of.name] for m in tagged}

    def samples(model, r):
        siblings = levels[model.name]
        return "independent" if siblings.index(model.name) == r % len(siblings) else "extra"

    rows = []
    for model in tagged:
        rows += box_rows(calibrated, model, summaries[model.name], spec.grid.background, samples)
    coverage = coverage_rows(rows)
    directory = out_dir / "validation"
    directory.mkdir(parents=True, exist_ok=True)
    write_csv(directory / "boxes.csv", BOX_COLUMNS, rows)
    write_csv(
        directory / "coverage.csv",
        COVERAGE_COLUMNS,
        coverage,
    )
    write_figure(coverage_figure(coverage_curves(rows)), directory, "coverage")
    result = {
        "calibration": str(calibration_path),
        "calibration_sha256": file_hash(calibration_path),
        "held_out_config_hash": config.hash(),
        "boxes": len({(r["model"], r["realization"]) for r in rows}),
        "independent_boxes": len(
            {(r["model"], r["realization"]) for r in rows if r["sample"] == "independent"}
        ),
        "joint": [
            r for r in coverage if r["statistics"] == "joint" and r["sample"] == "independent"
        ],
    }
    with atomic_path(directory / "validation.json") as tmp:
        Path(tmp).write_text(json.dumps(result, indent=1, default=_jsonable))
    return result


def _jsonable(value):
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return None if math.isnan(value) else float(value)
    raise TypeError(type(value))


def _check_declaration(spec, calibration, config_path=None):
    """One line unless the config declares the held-out boxes the calibration was frozen with."""
    declared = calibration.provenance.get("held_out")
    if not declared:
        raise BullseyeError("calibration: it records no held-out declaration; cannot validate")
    if config_path is not None and "held_out" not in tomllib.loads(Path(config_path).read_text()):
        # load_spec fills an absent table with defaults, which then "differ": say what it is.
        raise BullseyeError(
            f"{config_path}: no [held_out] table; validate with the calibration's own config, "
            "which declares the held-out boxes it was frozen with"
        )
    if dict(declared) != {**_held_out_dict(spec.held_out), "grid_seed_group": spec.grid.seed_group}:
        raise BullseyeError(
            "held_out: the config's [held_out] differs from the one the calibration was frozen "
            "with; validate with the calibration's own config"
        )


def _held_out_dict(held_out):
    import dataclasses

    return {
        k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(held_out).items()
    }
