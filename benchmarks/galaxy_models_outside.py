"""Galaxy models outside the calibration (issue 26, validation part 3).

The ``hod`` calibration is trained on ``hod_scaled`` galaxies (Zheng et al. 2007, M_0 and M_1
tied to M_min, velocity biases inside :data:`bullseye.inference.design.HOD_PRIOR`). This study
asks how far its estimate moves for tracers it never saw, in boxes that are neither design nor
held-out points: ``N`` boxes (default 30) at cosmologies drawn uniformly from the design's flat
prior (Omega_m in [0.15, 1], sigma8 in [0.6, 1.1]) with a seed of their own (:data:`SEED`,
not the design's 26), the design's simulation settings (128^3 particles in 170.667 Mpc/h,
30 PM steps from a = 0.05, camb's Planck 2018 spectrum, flat), each box at one n_g drawn
log-uniform in [2e-4, 1e-3] (h/Mpc)^3. In each box, at that n_g:

- ``reference``: ``hod_scaled`` at the centre of the HOD prior;
- ``redraw``: the reference again with a seed of its own, the null test of the paired
  shift (a model equal to the reference must shift by 0 within its error);
- ``assembly_bias``: ``hod_decorated`` (:mod:`bullseye.tracers.hod_decorated`) with the same
  parameters and a_cen = a_sat = 0.5 (:data:`ASSEMBLY_BIAS`);
- ``velocity_bias``: ``hod_scaled`` with alpha_c = 0.8, alpha_s = 1.6, outside the prior's
  [0, 0.4] and [0.7, 1.3];
- ``density``: the densest :data:`DENSITY_FRACTION` of the particles (the ``density`` kind,
  final density smoothed at one cell), subsampled at random to n_g.

Every draw is sliced in redshift space by the slicing rule at its n_g, with the design's
filling factors and the multipoles stage, by :func:`bullseye.study.pipeline.run` (resumable).
Each draw of each box is then estimated alone with the bundle's ``hod`` calibration
(:func:`bullseye.inference.galaxy_estimate.estimate`) for the statistic sets ``bullseye``,
``multipoles`` and ``joint``. The paired shift of a model is, per box, (posterior mean of
the model - posterior mean of the reference) / (posterior sd of the reference), averaged over
the boxes, with its standard error (the boxes' scatter / sqrt(N)); it passes when its size is
at most :data:`PASS_SIGMA` (0.5 sigma of one box). The reference's own z = (posterior mean -
truth) / posterior sd is reported beside it. Outputs f (= dlnD/dlna at a = 1, flat),
f sigma8 and Omega_m, dimensionless.

Run::

    PYTHONPATH=src python benchmarks/galaxy_models_outside.py \\
        --bundle /work/runs/cal/galaxy_calibration.h5 --out /work/runs/outside --workers 2

``--simulate-only`` runs the study without estimating. Writes ``OUT/outside.json`` (the
shifts, the reference's z and every box's posterior means and sds) and prints a table.
``--export FILE.h5`` also writes every model's summary vectors (the rows a test estimates
again: tests/data/galaxy_outside_camb.h5, checked against the docs' table by
tests/inference/test_outside_models.py).
"""

import argparse
import json
import math
from pathlib import Path

import h5py
import numpy as np

from bullseye._errors import BullseyeError
from bullseye._io import atomic_path
from bullseye._version import __version__
from bullseye.fields.slicing_rule import rule_name
from bullseye.inference.design import HOD_PRIOR, DesignSpec, spec_from_dict
from bullseye.inference.design_run import study_of
from bullseye.inference.galaxy_bundle import read_bundle
from bullseye.inference.galaxy_data import check_settings, model_data
from bullseye.inference.galaxy_estimate import estimate
from bullseye.inference.training import flat_growth_rate
from bullseye.study.executor import make_executor
from bullseye.study.pipeline import run
from bullseye.study.tasks import plan

#: Seed of the boxes' cosmologies, densities and simulations: not the design's (26).
SEED = 2603
N_BOXES = 30
#: The HOD prior's centre (offsets dex from M_min, velocity biases of sigma_vir).
CENTRE = {k: 0.5 * (lo + hi) for k, (lo, hi) in HOD_PRIOR.items()}
#: Decorated-HOD assembly bias of a typical, not extreme, size: fits of the decorated HOD
#: to SDSS clustering (Zentner et al. 2019, MNRAS 485, 1196) find |A| from 0 to 1, a few
#: tenths to one half for most samples, and Hearin et al. (2016) illustrate it at 0.5.
ASSEMBLY_BIAS = {"a_cen": 0.5, "a_sat": 0.5}
#: Velocity biases outside the prior (alpha_c in [0, 0.4], alpha_s in [0.7, 1.3]).
VELOCITY_BIAS = {"alpha_c": 0.8, "alpha_s": 1.6}
#: The densest share of the particles the density tracers are drawn from: the share the FoF
#: halos of 20 or more members hold in the design's boxes (22-34%; issue 14's density
#: tracers matched it too). b_power ~ 2.2-2.5 at two trial boxes, beside the reference
#: HOD's 1.3-1.9 there; the densest 10% have b ~ 3.8, beyond the HOD draws' range.
DENSITY_FRACTION = 0.3
#: The tracer models of each box: kind and parameters (n_g: the box's); a model's draw is
#: seeded by its name (:func:`bullseye.study.tasks.tracers_params`).
MODELS = {
    "reference": ("hod_scaled", CENTRE),
    "redraw": ("hod_scaled", CENTRE),
    "assembly_bias": ("hod_decorated", {**CENTRE, **ASSEMBLY_BIAS}),
    "velocity_bias": ("hod_scaled", {**CENTRE, **VELOCITY_BIAS}),
    "density": ("density", {"fraction": DENSITY_FRACTION}),
}
SETS = ("bullseye", "multipoles", "joint")
OUTPUTS = ("f", "f_sigma8", "omega_m")
#: The pass bound of a paired shift, in posterior sds of one box.
PASS_SIGMA = 0.5


#: The design's settings (mesh, box, steps, spectrum, the priors of Omega_m, sigma8, n_g).
SPEC = DesignSpec()


def boxes(n, spec=SPEC):
    """(label, omega_m, sigma8, n_g) of the study's boxes: box i from the stream (SEED, i),
    so the first boxes stay when n grows. n_g in (h/Mpc)^3, log-uniform."""
    out = []
    for i in range(n):
        rng = np.random.default_rng([SEED, i])
        omega_m = float(rng.uniform(*spec.omega_m_range))
        sigma8 = float(rng.uniform(*spec.sigma8_range))
        lo, hi = np.log(spec.density_range)
        out.append((f"o{i:02d}", omega_m, sigma8, float(np.exp(rng.uniform(lo, hi)))))
    return out


def study(n, spec=SPEC):
    """The study (:class:`~bullseye.study.config.RunConfig`): the design's settings, the
    boxes of :func:`boxes`, and each box's :data:`MODELS` at its n_g."""
    models = []
    for label, omega_m, sigma8, n_g in boxes(n, spec):
        models.append(
            {
                "name": label,
                "omega_m": omega_m,
                "sigma8": sigma8,
                "realizations": 1,
                "spectrum": spec.spectrum,
            }  # fmt: skip
        )
        for name, (kind, params) in MODELS.items():
            table = {"of": label, "kind": kind, **params, "number_density": n_g}
            models.append({"name": f"{label}_{name}", "tracers": table})
    return study_of(spec, models, SEED)


def _b_cross(run_dir, tasks, name):
    """The measured b_cross = P_tm / P_mm of a model's draw (its multipoles file)."""
    with np.load(Path(run_dir) / tasks[f"multipoles/{name}/r0"].output) as f:
        return float(f["b_cross"])


def model_rows(run_dir, config, bundle, n):
    """Per model: the boxes' labels, truths, n_g and full summary vectors (bundle.names)."""
    spec = spec_from_dict(bundle.design)
    out = {}
    for model in MODELS:
        rows = {"label": [], "omega_m": [], "sigma8": [], "number_density": [], "values": []}
        for label, omega_m, sigma8, _ in boxes(n):
            d = model_data(run_dir, config, f"{label}_{model}", family="hod")
            check_settings(d.settings, spec)
            for key, value in (("label", label), ("omega_m", omega_m), ("sigma8", sigma8),
                               ("number_density", d.number_density.mean()),
                               ("values", d.values.mean(0))):  # fmt: skip
                rows[key].append(value)
        out[model] = {k: np.asarray(v) for k, v in rows.items()}
    return out


def export_rows(path, rows, bundle):
    """Write :func:`model_rows` to HDF5 (atomically): a group per model."""
    with atomic_path(Path(path)) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["made_by"] = "benchmarks/galaxy_models_outside.py --export"
        f.attrs["bullseye_version"] = __version__
        f.attrs["design_hash"] = bundle.design_hash
        f.attrs["names"] = list(bundle.names)
        f.attrs["units"] = (
            "values: the bundle's summary columns (their units in the bundle); "
            "number_density: (h/Mpc)^3; omega_m, sigma8 dimensionless"
        )
        for model, table in rows.items():
            group = f.create_group(model)
            group.attrs["kind"] = MODELS[model][0]
            group.attrs["params"] = json.dumps(MODELS[model][1], sort_keys=True)
            for key, value in table.items():
                group.create_dataset(key, data=value.astype("S") if key == "label" else value)


def posteriors(run_dir, config, bundle, n, seed=0):
    """Per model and set: per box (label, n_g, b_cross, truth, {output: (mean, sd)}) or the
    refusal line. Box i of every model uses the sampler streams (seed, i): pairs share them."""
    calibrations = {s: bundle.get("hod", s) for s in SETS}
    spec = spec_from_dict(bundle.design)
    tasks = plan(config)
    out = {}
    for model in MODELS:
        data, kept = [], []
        for label, omega_m, sigma8, _ in boxes(n):
            d = model_data(run_dir, config, f"{label}_{model}", family="hod")
            check_settings(d.settings, spec)
            data.append(d)
            kept.append((label, omega_m, sigma8))
        n_g = np.array([d.number_density.mean() for d in data])
        lo, hi = calibrations["joint"].setup.density_range
        inside = (n_g >= lo) & (n_g <= hi)
        for statistic_set, cal in calibrations.items():
            index = np.flatnonzero(inside)
            values = np.stack([bundle.values_of(statistic_set, data[i].values.mean(0))
                               for i in index])  # fmt: skip
            volume = np.full(len(index), cal.setup.box_volume)  # one box each
            estimates = estimate(cal, values, n_g[index], volume, seed, "hod", rule_name())
            rows = []
            for j, e in zip(index, estimates, strict=True):
                label, omega_m, sigma8 = kept[j]
                f = float(flat_growth_rate(omega_m))
                s = e.summary()
                rows.append({
                    "box": label,
                    "number_density_h3_mpc3": float(n_g[j]),
                    "b_cross": _b_cross(run_dir, tasks, data[j].name),
                    "truth": {"f": f, "f_sigma8": f * sigma8, "omega_m": omega_m},
                    "mean": {o: s[o]["mean"] for o in (*OUTPUTS, "b_eff")},
                    "sd": {o: s[o]["std"] for o in (*OUTPUTS, "b_eff")},
                })  # fmt: skip
            for j in np.flatnonzero(~inside):
                rows.append({"box": kept[j][0], "refused": f"n_g = {n_g[j]:.3g} (h/Mpc)^3 "
                             f"outside the calibrated {lo:.3g}..{hi:.3g}"})  # fmt: skip
            out.setdefault(model, {})[statistic_set] = rows
    return out


def _mean_se(x):
    """Mean and its standard error (the scatter / sqrt(n)) of a list."""
    x = np.asarray(x, dtype=np.float64)
    se = float(x.std(ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.nan
    return float(x.mean()), se


def _z(row, output):
    """(posterior mean - truth) / posterior sd of one box's estimate."""
    return (row["mean"][output] - row["truth"][output]) / row["sd"][output]


def _paired_shift(row, ref, output):
    """(posterior mean of the model - that of the reference) / the reference's sd, one box."""
    return (row["mean"][output] - ref["mean"][output]) / ref["sd"][output]


def shifts(per_model):
    """{model: {set: {output: ...}}}: every model's z against the truth (``mean_z``, its
    ``se`` and ``rms_z``) and, for the models other than the reference, the paired shift
    (``mean_shift``, ``shift_se``, ``pass``: |mean_shift| <= PASS_SIGMA), over the boxes
    both estimated; with the mean measured b_cross and posterior b_eff."""
    table = {}
    for model, sets in per_model.items():
        for statistic_set, rows in sets.items():
            reference = {r["box"]: r for r in per_model["reference"][statistic_set] if "mean" in r}
            done = [r for r in rows if "mean" in r and r["box"] in reference]
            entry = {"n": len(done), "refused": [r["box"] for r in rows if "mean" not in r]}
            for output in OUTPUTS:
                z = [_z(r, output) for r in done]
                mean_z, se_z = _mean_se(z)
                entry[output] = {"mean_z": mean_z, "se": se_z, "rms_z": float(np.sqrt(np.mean(
                    np.square(z))))}  # fmt: skip
                if model != "reference":
                    d = [_paired_shift(r, reference[r["box"]], output) for r in done]
                    mean, se = _mean_se(d)
                    entry[output].update(mean_shift=mean, shift_se=se,
                                         passed=bool(abs(mean) <= PASS_SIGMA))  # fmt: skip
            entry["b_cross_mean"] = float(np.mean([r["b_cross"] for r in done]))
            entry["b_eff_posterior_mean"] = float(np.mean([r["mean"]["b_eff"] for r in done]))
            table.setdefault(model, {})[statistic_set] = entry
    return table


def markdown_table(table):
    """The shifts as a markdown table (units: posterior sds of one box)."""
    lines = [
        "| model | set | b_cross | shift f | shift f sigma8 | shift Omega_m | pass |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for model, sets in table.items():
        for statistic_set, entry in sets.items():
            if model == "reference":  # its z against the truth
                cells = [f"z {entry[o]['mean_z']:+.2f} ± {entry[o]['se']:.2f}" for o in OUTPUTS]
                verdict = "(z vs truth)"
            else:
                cells = [f"{entry[o]['mean_shift']:+.2f} ± {entry[o]['shift_se']:.2f}"
                         for o in OUTPUTS]  # fmt: skip
                verdict = "yes" if all(entry[o]["passed"] for o in OUTPUTS) else "no"
            lines.append(f"| {model} | {statistic_set} | {entry['b_cross_mean']:.2f} | "
                         + " | ".join(cells) + f" | {verdict} |")  # fmt: skip
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="/work/runs/outside", help="run directory")
    parser.add_argument("--bundle", default="/work/runs/cal/galaxy_calibration.h5")
    parser.add_argument("--boxes", type=int, default=N_BOXES)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="the sampler's seed")
    parser.add_argument("--simulate-only", action="store_true")
    parser.add_argument("--export", type=Path, help="write the models' summary vectors")
    parser.add_argument(
        "--summary", type=Path, help="write the shifts alone (data/galaxy_outside_camb.json)"
    )
    args = parser.parse_args(argv)
    out = Path(args.out)
    config = study(args.boxes)
    run(config, out, executor=make_executor(args.workers), collect=False)
    if args.simulate_only:
        return
    bundle_path = Path(args.bundle)
    if not bundle_path.is_file():
        raise BullseyeError(f"{bundle_path}: no calibration bundle yet")
    bundle = read_bundle(bundle_path)
    if args.export:
        export_rows(args.export, model_rows(out, config, bundle, args.boxes), bundle)
    per_model = posteriors(out, config, bundle, args.boxes, args.seed)
    table = shifts(per_model)
    result = {
        "made_by": "benchmarks/galaxy_models_outside.py",
        "bullseye_version": __version__,
        "bundle": str(bundle_path),
        "seed_boxes": SEED,
        "n_boxes": args.boxes,
        "models": {k: {"kind": v[0], **v[1]} for k, v in MODELS.items()},
        "pass_sigma": PASS_SIGMA,
        "units": "shifts and z in posterior sds of one box; b_cross = P_tm / P_mm; "
        "n_g (h/Mpc)^3; f, f sigma8, Omega_m dimensionless at a = 1",
        "shifts": table,
        "boxes": per_model,
    }
    path = out / "outside.json"
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(result, indent=1))
    print(markdown_table(table))
    print(f"wrote {path}")
    if args.summary:
        write_summary(args.summary, result)


def write_summary(path, result):
    """The shifts of :func:`shifts` without the boxes: what the estimate's report states
    (:func:`bullseye.inference.report.outside_html`), shipped beside the bundle."""
    keep = {
        model: {
            name: {o: {k: entry[o][k] for k in ("mean_shift", "shift_se")} for o in OUTPUTS}
            for name, entry in sets.items()
        }
        for model, sets in result["shifts"].items()
        if model != "reference"
    }
    summary = {k: result[k] for k in ("made_by", "bullseye_version", "n_boxes", "pass_sigma")}
    summary.update(
        models={k: result["models"][k] for k in keep},
        units="shifts in posterior sds of one box (mean over the boxes, its standard error)",
        shifts=keep,
    )
    with atomic_path(Path(path)) as tmp:
        Path(tmp).write_text(json.dumps(summary, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
