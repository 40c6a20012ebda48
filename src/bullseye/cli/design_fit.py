"""``bullseye design calibrate`` and ``bullseye design challenge``: the galaxy calibration
fitted on a finished design run, and its mock challenge on the held-out boxes (issue 26;
docs/estimate.md)."""

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path


def _sets(args):
    from ..inference.galaxy_bundle import STATISTIC_SETS

    if args.sets is None:
        return list(STATISTIC_SETS)
    sets = [s.strip() for s in args.sets.split(",") if s.strip()]
    unknown = [s for s in sets if s not in STATISTIC_SETS]
    if unknown or not sets:
        raise BullseyeError(
            f"--sets: one or more of {', '.join(STATISTIC_SETS)}, got {args.sets!r}"
        )
    return sets


def _training(out, role):
    from ..inference.training import read_training_set

    path = Path(out) / role / "training_set.h5"
    if not path.exists():
        raise BullseyeError(f"{path}: missing; run 'bullseye design run --role {role}' first")
    return read_training_set(path)


def jsonable(value):
    """Plain JSON types of a nest of dicts, lists, tuples, numpy arrays and scalars."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return None if not np.isfinite(value) else float(value)
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    return value


def _calibrate(args, spec, out, path):
    from ..inference.galaxy_bundle import build_bundle, write_bundle
    from ..inference.galaxy_calibration import leave_box_out_z

    start = time.perf_counter()
    bundle = build_bundle(_training(out, "design"), spec, seed=spec.seed, sets=_sets(args))
    write_bundle(path, bundle)
    for (family, name), cal in sorted(bundle.calibrations.items()):
        z = leave_box_out_z(cal)
        print(f"  {family}/{name}: {len(cal.training.box)} rows, {len(cal.emulators)} "
              f"components, leave-box-out z rms {np.sqrt(np.mean(z**2)):.2f}")  # fmt: skip
    print(f"calibration in {time.perf_counter() - start:.1f} s: {path}")
    return 0


def _line(row):
    """One output's criteria, as a table line."""
    return (
        f"68%: {row['coverage68']['value']:.2f}  95%: {row['coverage95']['value']:.2f}  "
        f"mean z {row['mean_z']['value']:+.2f}  rms z {row['rms_z']['value']:.2f}  "
        f"SBC p {row['ranks']['p']:.3f}  width {row['width']['value']:.3f}"
        f"/{row['width']['limit']:.3f}"
    )


def _challenge(args, spec, out, path):
    from ..inference.galaxy_bundle import read_bundle_header
    from ..inference.mock_challenge import challenge_from_files
    from ..study.executor import make_executor

    design_hash = read_bundle_header(path).design_hash
    if design_hash != spec.hash():
        raise BullseyeError(f"{path}: made from design {design_hash[:12]}, not {spec.hash()[:12]}")
    held = Path(out) / "held_out" / "training_set.h5"
    _training(out, "held_out")  # a missing role is one line, here
    units = [
        (str(path), str(held), name, spec.seed + 1, families)
        for name in _sets(args)
        for families in (("hod", "lagrangian", "dense"), ("matter",))
    ]
    results = [None] * len(units)
    start = time.perf_counter()
    with make_executor(args.workers, args.scheduler, args.dask_local) as executor:
        for i, result in executor.map_unordered(challenge_from_files, units):
            results[i] = result
    for (_, _, name, _, families), result in zip(units, results, strict=True):
        for output, row in result["scores"].items():
            verdict = "pass" if result["passed"][output] else "FAIL"
            print(f"  {name:10s} {'+'.join(families):22s} {output:9s} {_line(row)} {verdict}")
    target = Path(out) / "challenge.json"
    with atomic_path(target) as tmp:
        Path(tmp).write_text(json.dumps(jsonable({"design_hash": spec.hash(), "results": results})))
    print(f"challenge: {target} ({time.perf_counter() - start:.0f} s, {executor.description})")
    return 0


def _precision(args, spec, out, path):
    from ..inference.galaxy_bundle import read_bundle, write_bundle
    from ..inference.precision import answer_lines, precision_rows, report_rows

    bundle = read_bundle(path)
    rows = []
    for family in ("hod", "lagrangian"):
        rows += precision_rows(bundle, family, spec.seed + 2, sets=_sets(args))
    print("  family      set         n_g (h/Mpc)^3  volume                       "
          "sigma(f)  sigma(f sigma8)  sigma(Omega_m)")  # fmt: skip
    for r in rows:
        print(f"  {r['family']:10s}  {r['statistics']:10s}  {r['number_density']:.1e}        "
              f"{r['volume_label']:28s} {r['sigma_f']:.3f}     {r['sigma_f_sigma8']:.3f}"
              f"            {r['sigma_omega_m']:.3f}")  # fmt: skip
    answer = answer_lines(rows)
    for line in answer:
        print(line)
    target = Path(out) / "precision.json"
    with atomic_path(target) as tmp:
        Path(tmp).write_text(json.dumps(jsonable({"design_hash": spec.hash(), "rows": rows})))
    precision = {"rows": jsonable(report_rows(rows)), "answer": answer}
    write_bundle(path, replace(bundle, precision=precision))
    print(f"precision: {target}, and in {path}")
    return 0


def _covariance(args, spec, out, path):
    from ..inference.covariance_check import covariance_check
    from ..inference.galaxy_bundle import read_bundle

    bundle = read_bundle(path)
    training = _training(out, "covariance")
    results = {}
    for name in _sets(args):
        results[name] = covariance_check(bundle, training, name)
        for r in results[name]:
            ratios = ", ".join(f"{v:.2f}" for v in r["variance_ratio"])
            zs = ", ".join(f"{v:+.1f}" for v in r["mean_z"])
            point = f"({r['omega_m']:.2f}, {r['sigma8']:.2f}) n_g {r['number_density']:.1e}"
            print(f"  {name:10s} {point}: "
                  f"chi2/dof {r['chi2_per_dof']:.2f} +- {r['chi2_noise']:.2f}; variance ratios "
                  f"[{ratios}] +- {r['variance_ratio_noise']:.2f}; mean z [{zs}]")  # fmt: skip
    target = Path(out) / "covariance_check.json"
    with atomic_path(target) as tmp:
        Path(tmp).write_text(json.dumps(jsonable({"design_hash": spec.hash(), "sets": results})))
    print(f"covariance check: {target}")
    return 0


def handle_fit(args, spec, out):
    """The ``calibrate``, ``challenge`` and ``precision`` actions of ``bullseye design``."""
    path = Path(args.calibration) if args.calibration else Path(out) / "galaxy_calibration.h5"
    if args.action == "calibrate":
        return _calibrate(args, spec, out, path)
    if args.action == "precision":
        return _precision(args, spec, out, path)
    if args.action == "covariance":
        return _covariance(args, spec, out, path)
    return _challenge(args, spec, out, path)
