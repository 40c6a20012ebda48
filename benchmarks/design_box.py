"""Time one box of the galaxy calibration's design end to end (docs/estimate.md, "The galaxy
calibration's design and boxes").

One 128^3 box in 170.667 Mpc/h (the design's first, camb Planck 2018 spectrum) with its 4
tracer draws: PM, FoF, the draws, slices, statistics and multipoles, inline in one process,
from an empty run directory; then the training-set rows. Prints the per-stage seconds of
the run's manifest and the rows' densities and resolution flags.

    python benchmarks/design_box.py [OUT_DIR] [BOX_INDEX]
"""

import json
import sys
import tempfile
import time
from pathlib import Path

from bullseye.inference.design import DesignSpec, design_boxes
from bullseye.inference.design_run import run_design


def main():
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    index = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    spec = DesignSpec()
    box = design_boxes(spec)[index]
    print(f"box {box.label}: omega_m = {box.omega_m:.4f}, sigma8 = {box.sigma8:.4f}")
    start = time.perf_counter()
    path, columns = run_design(spec, out, boxes=(box,), quiet=True)
    total = time.perf_counter() - start
    manifest = json.loads((out / "design" / "manifest.json").read_text())
    for stage, timing in manifest["stages"].items():
        print(f"{stage:>10}: {timing['seconds']:7.2f} s ({timing['tasks']} tasks)")
    print(f"{'total':>10}: {total:7.2f} s (with the rows: {path})")
    for label, n_g, b in zip(
        [d.label for d in box.draws], columns["number_density"], columns["b_eff"], strict=True
    ):
        print(f"  {label}: n_g = {n_g:.3g} (h/Mpc)^3, b_eff = {b:.3f}")
    print("resolution capped:", columns["provenance"]["resolution_capped"] or "none")


if __name__ == "__main__":
    main()
