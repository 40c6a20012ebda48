"""The tables of the tracer-density and galaxy-bias studies (issue 25; docs/tracers.md).

Reads a run directory of ``examples/density_study.toml`` (or any study with models of
tracers of a registered kind, ``[models.tracers]``) and writes, beside its other tables:

- ``tables/density_study.{csv,md,tex}``: per tracer set (kind, n_g) of a high and a low
  Omega_m model, the void and structure ratios' realization medians, their scatter, the
  high-minus-low lever arm, its error and its size in one-box sigmas
  (:func:`bullseye.study.tracer_studies.density_rows`), with the slicing rule's
  thickness and smoothing and the measured n_g;
- ``tables/galaxy_bias_study.{csv,md,tex}``: each HOD variant's shift against its
  fiducial galaxies in units of Omega_m and the verdict of docs/bias.md
  (:func:`~bullseye.study.tracer_studies.galaxy_shift_rows`);
- ``tables/galaxy_kaiser_f.{csv,md,tex}``: the same for the linear Kaiser f = beta b_cross
  and for beta alone, from the multipoles stage
  (:func:`~bullseye.study.tracer_studies.kaiser_shift_rows`).

A model of tracers pairs with another of the same kind, parameters and n_g drawn from a
model of another Omega_m: that is a density pair (and, for ``hod``, the fiducial). A
``hod`` model of the same parent and n_g without such a partner is a variant of the
fiducial. The run's own ``high`` and ``low`` (all particles) are the dense limit; views of
them at another slicing (``view_of``, ``slicing``) pair likewise, per slicing.

``--pair HIGH:LOW`` (repeatable) adds a pair of two models the rule above does not pair,
e.g. a low-Omega_m HOD with its masses moved to the same halo memberships as the high one's;
when HIGH is a fiducial, its variants are also judged against that second lever arm (rows
with that ``low_model``).

Run: python benchmarks/density_study.py RUN_DIR [--pair HIGH:LOW ...]
"""

from pathlib import Path

import numpy as np

from bullseye.fields.box_multipoles import read_box_multipoles
from bullseye.study.bias_models import omega_m
from bullseye.study.collect import slice_results
from bullseye.study.config import load
from bullseye.study.rundir import is_done, read_record, record_path
from bullseye.study.table_formats import markdown, write_table
from bullseye.study.tasks import plan
from bullseye.study.tracer_studies import (
    DENSITY_COLUMNS,
    SHIFT_COLUMNS,
    DensityPair,
    Reference,
    Variant,
    density_rows,
    galaxy_shift_rows,
    kaiser_f,
    kaiser_shift_rows,
)

EXTRA_DENSITY_COLUMNS = (
    "kind",
    "n_g",
    "n_g_measured",
    "thickness_cells",
    "extra_smoothing_mpc_h",
    "smoothing_mpc_h",
)


def _key(model):
    """(kind, n_g, parameters) of a model of tracers: what a density pair shares."""
    spec = model.tracers
    return spec.kind, spec.number_density, spec.params


def study_models(config):
    """(density pairs with their kind and n_g, hod variants, fiducial -> Reference)."""
    simulated = [m for m in config.models if m.source == "simulate"]
    top, bottom = max(simulated, key=omega_m), min(simulated, key=omega_m)
    pairs = [("particles", None, DensityPair("all particles", top.name, bottom.name,
                                             omega_m(top), omega_m(bottom)))]  # fmt: skip
    views = {}
    for m in config.models:  # all the particles, sliced otherwise
        if m.source == "view" and m.root.source == "simulate":
            s = config.slices_of(m.name)
            views.setdefault((s.smoothing_fraction, s.thickness), []).append(m)
    for (fraction, thickness), group in views.items():
        hi, lo = max(group, key=omega_m), min(group, key=omega_m)
        label = f"all particles, lambda = {fraction:g} r0, {thickness} cells"
        if omega_m(hi) != omega_m(lo):
            pairs.append(
                ("particles", None, DensityPair(label, hi.name, lo.name, omega_m(hi), omega_m(lo)))
            )
    by_key = {}
    for m in config.models:
        if m.source == "tracers":
            by_key.setdefault(_key(m), {})[omega_m(m)] = m
    fiducial = {}
    for (kind, n_g, _), group in by_key.items():
        if len(group) < 2:
            continue
        high, low = group[max(group)], group[min(group)]
        label = f"{kind} n_g = {n_g:g}"
        pairs.append((kind, n_g, DensityPair(label, high.name, low.name, max(group), min(group))))
        fiducial[(kind, high.tracers.of.name, n_g)] = Reference(
            high.name, low.name, max(group), min(group)
        )
    variants, references = [], {}
    for (kind, n_g, _), group in by_key.items():
        if len(group) != 1 or kind != "hod":
            continue
        (model,) = group.values()
        ref = fiducial.get((kind, model.tracers.of.name, n_g))
        if ref is not None:
            variants.append(Variant(model.name, ref.high, "hod"))
            references[ref.high] = ref
    return pairs, variants, references


def _records(run_dir, tasks, kind):
    out = {}
    for name, task in tasks.items():
        if task.kind == kind:
            record = read_record(record_path(Path(run_dir) / task.output))
            if record is not None:
                out[name] = (task, record["result"])
    return out


def density_table(results, pairs, tasks, run_dir):
    """The density rows, with each pair's kind, n_g (stated, measured) and slicing."""
    slicing = {t.params["model"]: t.params for t in tasks.values() if t.kind == "slices"}
    measured = {}
    for name, (_, result) in _records(run_dir, tasks, "tracers").items():
        measured.setdefault(name.split("/")[1], []).append(result["number_density"])
    rows = []
    for kind, n_g, pair in pairs:
        mine = results["model"] == pair.high
        extra = {
            "kind": kind,
            "n_g": n_g,
            "n_g_measured": _mean(measured.get(pair.high, [])),
            "thickness_cells": slicing[pair.high]["thickness"],
            "extra_smoothing_mpc_h": slicing[pair.high].get("extra_smoothing", 0.0),
            "smoothing_mpc_h": float(np.median(results["smoothing_length_mpc_h"][mine])),
        }
        rows += [{**extra, **row} for row in density_rows(results, [pair])]
    return rows


def _mean(values):
    return sum(values) / len(values) if values else None


def kaiser_values(run_dir, tasks):
    """(model -> {r: f}, model -> {r: beta}) from the multipoles files."""
    f_values, beta_values = {}, {}
    for task in tasks.values():
        path = Path(run_dir) / task.output
        if task.kind != "multipoles" or not path.exists():
            continue
        poles, scalars = read_box_multipoles(path)
        beta, f = kaiser_f(poles, scalars["b_cross"])
        model, r = task.params["model"], task.params["realization"]
        f_values.setdefault(model, {})[r] = f
        beta_values.setdefault(model, {})[r] = beta
    return f_values, beta_values


def extra_pairs(config, specs):
    """Density pairs named on the command line, ``HIGH:LOW`` (models of the run)."""
    pairs = []
    for spec in specs:
        high, _, low = spec.partition(":")
        a, b = config.model(high), config.model(low)
        kind = a.tracers.kind if a.source == "tracers" else "particles"
        n_g = a.tracers.number_density if a.source == "tracers" else None
        pairs.append((kind, n_g, DensityPair(f"{high} - {low}", high, low, omega_m(a), omega_m(b))))
    return pairs


def main(run_dir, pair_specs=()):
    run_dir = Path(run_dir)
    config = load(run_dir / "config.toml")
    # the finished tasks only, so that a run still going (or cut short) reads as far as it got
    tasks = {name: t for name, t in plan(config).items() if is_done(run_dir, t)}
    results = slice_results(run_dir, tasks)
    pairs, variants, references = study_models(config)
    extra = extra_pairs(config, pair_specs)
    tables = run_dir / "tables"
    tables.mkdir(exist_ok=True)
    density = density_table(results, pairs + extra, tasks, run_dir)
    columns = EXTRA_DENSITY_COLUMNS + DENSITY_COLUMNS
    write_table(tables, "density_study", columns, density, "The statistic against n_g")
    # a --pair whose high model is a fiducial is a second lever arm for its variants
    lever_arms = [references]
    lever_arms += [
        {p.high: Reference(p.high, p.low, p.omega_high, p.omega_low)}
        for _, _, p in extra
        if p.high in references
    ]
    f_values, beta_values = kaiser_values(run_dir, tasks)
    shifts, kaiser = [], []
    for refs in lever_arms:
        mine = [v for v in variants if v.parent in refs]
        shifts += galaxy_shift_rows(results, mine, refs)
        kaiser += kaiser_shift_rows(f_values, mine, refs)
        kaiser += kaiser_shift_rows(beta_values, mine, refs, quantity="beta")
    caption = "HOD variants against their fiducial galaxies, in Omega_m"
    write_table(tables, "galaxy_bias_study", SHIFT_COLUMNS, shifts, caption)
    caption = "HOD variants' Kaiser f = beta b_cross and beta, in Omega_m"
    write_table(tables, "galaxy_kaiser_f", SHIFT_COLUMNS, kaiser, caption)
    _print_summary(density, shifts, kaiser, f_values, beta_values)


def _print_summary(density, shifts, kaiser, f_values, beta_values):
    keep = ("label", "statistic", "phi", "high_median", "low_median", "one_box_sigma",
            "lever_arm", "lever_arm_error", "lever_over_one_box", "omega_m_one_box",
            "thickness_cells", "smoothing_mpc_h", "n_g_measured", "m")  # fmt: skip
    print(markdown(keep, [r for r in density if r["phi"] in (0.1, 0.15)]))
    keep = ("variant", "low_model", "statistic", "phi", "shift", "shift_error", "slope",
            "delta_omega_m", "delta_omega_m_error", "two_sigma_factor", "m", "verdict")  # fmt: skip
    print(markdown(keep, [r for r in shifts if r["phi"] in (0.1, 0.15)]))
    print(markdown(keep, kaiser))
    for model in sorted(f_values):
        f = sorted(f_values[model].items())
        beta = sorted(beta_values[model].items())
        print(model, "f:", [round(v, 3) for _, v in f], "beta:", [round(v, 3) for _, v in beta])


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--pair", action="append", default=[], metavar="HIGH:LOW",
                        help="also a density pair of these two models")  # fmt: skip
    args = parser.parse_args()
    main(args.run_dir, args.pair)
