"""May the 170.667 Mpc/h calibration serve the paper's 341.333 Mpc/h boxes? (docs/estimate.md)

Usage::

    python benchmarks/paper_box_check.py RUN_DIR [--realizations 3] [--workers 2]

Simulates (resumably, in RUN_DIR) boxes of the paper's size and cell (256^3 particles in
341.333 Mpc/h) at the calibration's anchor node, tagged at the grid's nu, sliced and measured
as the grid is, and sets their mean summary vector against the anchor's level at the same
node (its independent boxes and the grid's own there), in units of the difference's error
C / n_small + C / (8 n_big) (a big box taken as 8 small ones); then estimates them with the
small-box calibration (volume factor 8 n_big), bypassing the setup check that refuses it.
Prints a Markdown table. Several minutes a box on 2 cores.
"""

import argparse

import numpy as np

from bullseye.inference import grid as grid_module
from bullseye.inference.calibration import (
    default_calibration_path,
    grid_and_anchor,
    model_of,
    read_calibration,
)
from bullseye.inference.estimate import set_components
from bullseye.inference.posterior import growth_rate, posterior_summary
from bullseye.inference.summaries import study_summaries
from bullseye.study import config as config_module
from bullseye.study.executor import ProcessExecutor
from bullseye.study.pipeline import run

PREFIX = "pb"


def paper_box_config(spec, realizations):
    """The anchor node's model and tags at 256^3 in 341.333 Mpc/h."""
    a = spec.anchor
    name = grid_module.node_name(a.omega_m, a.sigma8, prefix=PREFIX)
    models = grid_module.grid_node_models(
        spec.grid, name, a.omega_m, a.sigma8, realizations, "paper_box_check"
    )
    data = {k: v for k, v in spec.base.items() if k != "_base_dir"}
    data["models"] = models
    data["simulation"] = {"n_side": 256, "box_size": 341.333}
    return config_module.from_dict(data)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir")
    parser.add_argument("--realizations", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    spec = grid_module.load_spec(None)
    config = paper_box_config(spec, args.realizations)
    executor = ProcessExecutor(args.workers)
    run(config, args.run_dir, executor=executor, collect=False, quiet=True)
    summaries = study_summaries(args.run_dir, config, executor=executor)
    calibration = read_calibration(default_calibration_path())
    model = model_of(calibration)
    anchors = {n.model.replace(grid_module.ANCHOR_PREFIX, PREFIX, 1): n
               for n in grid_and_anchor(calibration.nodes)[1]}  # fmt: skip
    f_true = float(growth_rate(np.array([spec.anchor.omega_m]), spec.grid.background)[0])
    head = " | ".join(model.names)
    print(f"| tracers (b) | {head} | chi^2 | f (paths) | f sigma8 (paths) |")
    print("| --- " * (len(model.names) + 4) + "|")
    for name, s in summaries.items():
        big = np.asarray(s.values, dtype=np.float64)
        small = np.asarray(anchors[name].values, dtype=np.float64)
        diff = np.nanmean(big, axis=0) - np.nanmean(small, axis=0)
        cov = model.covariance / len(small) + model.covariance / (8 * len(big))
        ok = np.isfinite(diff)
        chi2 = float(diff[ok] @ np.linalg.solve(cov[np.ix_(ok, ok)], diff[ok]))
        z = diff / np.sqrt(np.diag(cov))
        idx = model.component_indices(set_components(model.names, "paths"))
        est = posterior_summary(model, np.nanmean(big, axis=0), idx, volume_factor=8 * len(big))
        cells = " | ".join(f"{v:+.1f}" for v in z)
        print(
            f"| {name} ({np.nanmean(s.b):.2f}) | {cells} | {chi2:.0f} | "
            f"{est['f']['median']:.3f} (truth {f_true:.3f}) | "
            f"{est['f_sigma8']['median']:.3f} (truth {f_true * spec.anchor.sigma8:.3f}) |"
        )


if __name__ == "__main__":
    main()
