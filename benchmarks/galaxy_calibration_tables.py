"""The galaxy calibration's tables for docs/estimate.md, from the files its commands wrote.

Usage::

    python benchmarks/galaxy_calibration_tables.py DIR [--figure docs/galaxy_coverage.png]
        [--calibration FILE.h5]

DIR is a design run directory after ``bullseye design calibrate``, ``challenge``,
``precision`` and ``covariance`` (their ``challenge.json``, ``precision.json``,
``covariance_check.json``). Prints markdown tables (the docs' numbers are these, not typed
by hand) and, with ``--figure``, draws the challenge's coverage at every level. With
``--calibration`` (default DIR/galaxy_calibration.h5, when present) it also tabulates each
family's and set's GP and noise model (:func:`calibration_table`).
"""

import argparse
import json
from pathlib import Path

import numpy as np


def challenge_table(results):
    """One line per (set, families, output): every criterion with its noise or band."""
    lines = [
        "| set | tracers | output | n | 68% cov. (band) | 95% cov. | mean z (noise) | rms z (band) "
        "| SBC p | median 68% width / limit | thirds outside 3 sigma | pass |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        for output, row in r["scores"].items():
            c68, c95 = row["coverage68"], row["coverage95"]
            lo, hi = c68["band"]
            rlo, rhi = row["rms_z"]["band"]
            thirds = sum(
                1
                for key in ("thirds_omega_m", "thirds_sigma8")
                for t in row[key]
                if t["difference"] is not None
                and t["noise"] is not None
                and abs(t["difference"]) > 3 * t["noise"]
            )
            lines.append(
                f"| {r['statistic_set']} | {'+'.join(r['families'])} | {output} | {r['n']} | "
                f"{c68['value']:.2f} ({lo:.2f}-{hi:.2f}) | {c95['value']:.2f} | "
                f"{row['mean_z']['value']:+.2f} ({row['mean_z']['noise']:.2f}) | "
                f"{row['rms_z']['value']:.2f} ({rlo:.2f}-{rhi:.2f}) | {row['ranks']['p']:.3f} | "
                f"{row['width']['value']:.3f} / {row['width']['limit']:.3f} | {thirds} of 6 | "
                f"{'yes' if r['passed'][output] else 'no'} |"
            )
    return "\n".join(lines)


def precision_table(rows):
    lines = [
        "| tracers | set | n_g (h/Mpc)^3 | volume | sigma(f) | sigma(f sigma8) | sigma(Omega_m) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['family']} | {r['statistics']} | {r['number_density']:.1e} | "
            f"{r['volume_label']} | {r['sigma_f']:.3f} | {r['sigma_f_sigma8']:.3f} | "
            f"{r['sigma_omega_m']:.3f} |"
        )
    return "\n".join(lines)


def covariance_table(sets):
    lines = [
        "| set | (Omega_m, sigma8) | n_g | seeds | chi2/dof (noise) | variance ratios (noise) "
        "| mean z of the components |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, results in sets.items():
        for r in results:
            ratios = ", ".join(f"{v:.2f}" for v in r["variance_ratio"])
            zs = ", ".join(f"{v:+.1f}" for v in r["mean_z"])
            lines.append(
                f"| {name} | ({r['omega_m']:.2f}, {r['sigma8']:.2f}) | "
                f"{r['number_density']:.1e} | {r['seeds']} | {r['chi2_per_dof']:.2f} "
                f"({r['chi2_noise']:.2f}) | {ratios} ({r['variance_ratio_noise']:.2f}) | {zs} |"
            )
    lines.append("")
    for name, results in sets.items():
        z = np.concatenate([r["mean_z"] for r in results])
        lines.append(
            f"- {name}: rms of the mean z (the emulator's error at 30 boxes' volume) "
            f"{np.sqrt(np.mean(z**2)):.2f} over {len(z)} components and points"
        )
    return "\n".join(lines)


def coverage_figure(results, path):
    from bullseye.inference.figures import coverage_figure as draw
    from bullseye.inference.figures import write_figure
    from bullseye.inference.galaxy_figures import challenge_coverage

    galaxies = [r for r in results if "matter" not in r["families"]]
    for r in galaxies:
        coverage = {k: challenge_coverage(np.array(v)) for k, v in r["cdf"].items()}
        fig = draw(coverage)
        fig.axes[0].set_title(f"held-out galaxies, {r['statistic_set']}", fontsize=9)
        name = f"{Path(path).stem}_{r['statistic_set']}"
        print(write_figure(fig, Path(path).parent, name)[0])


def calibration_table(path):
    """Per family and set: rows, components, and medians over the components of

    - the emulator's share of a one-box leave-box-out residual's variance, mean V over
      mean (V + noise) (0: the noise dominates; 1: the emulator's error does);
    - the box effect's share of the GP's noise, group_variance over group_variance + noise
      + shot_noise mean(q) (the draws of a box share that part);
    - the spread of the noise model's variance over the design rows, its 90th over its 10th
      percentile (1 for a noise constant over the prior).
    """
    from bullseye.inference.galaxy_bundle import read_bundle
    from bullseye.inference.galaxy_calibration import shot_weights

    bundle = read_bundle(path)
    lines = [
        "| family | set | rows | components | emulator share of a box's residual variance "
        "| box effect share of the GP noise | noise variance 90%/10% over the design |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for family, name in sorted(bundle.calibrations):
        cal = bundle.get(family, name)
        rows = cal.training
        unit = cal.to_unit(rows.parameters(cal.parameter_names[2:]))
        noise = np.diagonal(cal.noise_covariance(unit, rows.number_density), axis1=1, axis2=2)
        v = cal.leave_box_out["variance"]
        emulator = np.median(v.mean(axis=0) / (v + noise).mean(axis=0))
        q = shot_weights(rows.number_density).mean()
        box = np.median(
            [
                gp.group_variance / (gp.group_variance + gp.noise + gp.shot_noise * q)
                for gp in cal.emulators
            ]
        )
        spread = np.median(np.percentile(noise, 90, axis=0) / np.percentile(noise, 10, axis=0))
        lines.append(
            f"| {family} | {name} | {len(rows.box)} | {len(cal.emulators)} | {emulator:.2f} "
            f"| {box:.2f} | {spread:.1f} |"
        )
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dir", type=Path)
    parser.add_argument("--figure", type=Path)
    parser.add_argument("--calibration", type=Path)
    args = parser.parse_args()
    calibration = args.calibration or args.dir / "galaxy_calibration.h5"
    if calibration.exists():
        print(f"\n### {calibration.name}\n")
        print(calibration_table(calibration))
    for name, make in (
        ("challenge.json", lambda d: challenge_table(d["results"])),
        ("precision.json", lambda d: precision_table(d["rows"])),
        ("covariance_check.json", lambda d: covariance_table(d["sets"])),
    ):
        path = args.dir / name
        if path.exists():
            print(f"\n### {name}\n")
            print(make(json.loads(path.read_text())))
    if args.figure and (args.dir / "challenge.json").exists():
        coverage_figure(
            json.loads((args.dir / "challenge.json").read_text())["results"], args.figure
        )


if __name__ == "__main__":
    main()
