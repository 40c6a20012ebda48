"""Mocks at the survey's epoch against the a = 1 field with rescaled velocities (issue 27;
docs/survey.md, "The epoch").

The survey calibration's mocks take the design's a = 1 boxes, rescale their velocities to the
sample's z_eff (:func:`bullseye.survey.mocks.velocity_scaling`) and read the box's sigma8 as
the amplitude at z_eff. That is exact in linear theory; this measures what it costs beyond.
Pairs of boxes share their initial phases (the seed), the observer, the HOD (the prior's
centre) and its seeds:

- ``today``: run to a = 1 with sigma8 = 0.8, velocities rescaled to z_eff (the calibration's
  mocks);
- ``epoch``: run to a_eff = 1 / (1 + z_eff) (``SimulationConfig.a_end``) with
  sigma8(a = 1) = 0.8 / D(a_eff), so that the linear amplitude at a_eff is 0.8 again, and
  its own velocities (factor 1).

Both are mocked in the SDSS DR7 sample's geometry (z_eff 0.080), measured (the Bull's Eye
ratios, P0 and P2) and estimated with the SDSS survey calibration. The shift of a pair is
(epoch - today) in the today mock's posterior sd, per output, averaged over the pairs
(pairing removes the box's and the observer's fluctuation); per summary component, in one
mock's sd. Seeds are declared in :data:`SEED` before any mock.

    python benchmarks/survey_epoch.py mocks --out DIR [--part 0/2]
    python benchmarks/survey_epoch.py estimate --out DIR --calibration CAL.h5 [--json OUT]
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).parent))
import survey_fsigma8  # noqa: E402
import survey_outside  # noqa: E402
from bullseye._io import atomic_path  # noqa: E402
from bullseye.inference.survey_calibration import read_survey_calibration  # noqa: E402
from bullseye.sim.cosmology import Cosmology  # noqa: E402
from bullseye.sim.pm import SimulationConfig, simulate  # noqa: E402
from bullseye.study.survey_mocks import (  # noqa: E402
    LINKING_LENGTH,
    MIN_MEMBERS,
    MockTask,
    geometry_randoms,
    make_mock,
    mock_catalog,
    multipole_names,
    multipole_summary,
    summary_names,
    survey_summary,
)
from bullseye.tracers.halos import find_halos  # noqa: E402

SEED = 2705
N_PAIRS = 30
SIGMA8 = 0.8
COSMOLOGY = {"omega_m": 0.3, "omega_lambda": 0.7, "h": 0.6766, "n_s": 0.9665}
SPECTRUM = "camb_planck18"
N_SIDE, BOX = 128, 512.0 / 3.0
CENTRE = survey_outside.CENTRE
MODES = ("today", "epoch")


def geometry():
    geom, _, _ = survey_fsigma8.geometry_of("/work/runs/catalogues", "sdss_dr7_vollim")
    return geom


def pair_task(index):
    """The task both mocks of pair ``index`` share (observer, HOD seeds)."""
    rng = np.random.default_rng([SEED, index])
    observer = tuple(float(v) for v in rng.uniform(0.0, BOX, 3))
    hod_seed, thinning_seed = (int(s) for s in rng.integers(0, 2**31, 2))
    return MockTask(
        name=f"p{index:03d}",
        box=f"p{index:03d}",
        box_index=index,
        draw=0,
        omega_m=COSMOLOGY["omega_m"],
        sigma8=SIGMA8,
        hod=dict(CENTRE),
        observer=observer,
        hod_seed=hod_seed,
        thinning_seed=thinning_seed,
    )


def run_box(mode, index, z_eff):
    """The snapshot of one side of a pair (``mode`` of :data:`MODES`)."""
    a_end = 1.0 if mode == "today" else 1.0 / (1.0 + z_eff)
    shape = Cosmology(**COSMOLOGY, spectrum=SPECTRUM)
    sigma8 = SIGMA8 * float(shape.growth(1.0) / shape.growth(a_end))
    cosmology = Cosmology(**COSMOLOGY, sigma8=sigma8, spectrum=SPECTRUM)
    config = SimulationConfig(n_side=N_SIDE, box_size=BOX, seed=SEED * 1000 + index, a_end=a_end)
    return simulate(cosmology, config), sigma8


def one_pair(index, geom, randoms):
    task = pair_task(index)
    row = {"pair": index, "task": task.record()}
    for mode in MODES:
        start = time.perf_counter()
        snapshot, sigma8 = run_box(mode, index, geom.z_eff)
        halos = find_halos(snapshot, LINKING_LENGTH, MIN_MEMBERS)
        table, _, _ = make_mock(task, snapshot, halos, geom)
        catalog = mock_catalog(table, geom)
        values, _ = survey_summary(catalog, geom)
        poles = multipole_summary(catalog, geom, randoms)
        provenance = json.loads(table.meta["PROVENANCE"])
        row[mode] = {
            "scale_factor": float(snapshot.scale_factor),
            "sigma8_today": sigma8,
            "velocity_factor": provenance["velocity_scaling"]["factor"],
            "n_galaxies": len(table),
            "names": list(summary_names(geom.filling_factors)) + list(multipole_names()),
            "values": [float(v) for v in values] + [float(v) for v in poles],
            "seconds": round(time.perf_counter() - start, 1),
        }
    return row


def mocks(args):
    out = Path(args.out)
    (out / "rows").mkdir(parents=True, exist_ok=True)
    geom = geometry()
    randoms = geometry_randoms(geom)
    part, parts = (int(v) for v in args.part.split("/"))
    for index in range(args.n_pairs):
        path = out / "rows" / f"p{index:03d}.json"
        if index % parts != part or path.exists():
            continue
        with threadpool_limits(args.threads):
            row = one_pair(index, geom, randoms)
        with atomic_path(path) as tmp:
            Path(tmp).write_text(json.dumps(row, indent=1))
        print(
            f"{path.name}: galaxies {[row[m]['n_galaxies'] for m in MODES]}, "
            f"velocity factors {[round(row[m]['velocity_factor'], 4) for m in MODES]}, "
            f"{[row[m]['seconds'] for m in MODES]} s",
            flush=True,
        )


def estimate(args):
    survey = read_survey_calibration(args.calibration)
    geom = geometry()
    survey.check(geom.record())
    pairs = [json.loads(p.read_text()) for p in sorted(Path(args.out, "rows").glob("*.json"))]
    rows = [
        {"task": {"name": f"p{p['pair']:03d}_{mode}"}, **p[mode]} for p in pairs for mode in MODES
    ]
    values = {m: np.array([p[m]["values"] for p in pairs]) for m in MODES}
    sd = np.nanstd(values["today"], axis=0, ddof=1)
    diff = (values["epoch"] - values["today"]) / sd
    names = pairs[0]["today"]["names"]
    result = {"seed": SEED, "pairs": len(pairs), "components": {}, "shifts": {}}
    print(f"{len(pairs)} pairs; per component, epoch - today in one mock's sd:")
    for j, name in enumerate(names):
        d = diff[:, j][np.isfinite(diff[:, j])]
        shift = (float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d))))
        result["components"][name] = shift
        print(f"  {name:>28}: {shift[0]:+.3f} +- {shift[1]:.3f}")
    boxes = [f"p{p['pair']:03d}" for p in pairs]
    print("| set | output | mean shift (posterior sd) | pairs |")
    print("| --- | --- | --- | --- |")
    for name in survey.calibrations:
        found = survey_outside._estimates(survey, rows, name, seed=7)
        renamed = {k.replace("_today", "_reference"): v for k, v in found.items()}
        shifts = survey_outside.paired_shifts(renamed, boxes, "epoch")
        result["shifts"][name] = shifts
        for output, (mean, se, n) in shifts.items():
            print(f"| {name} | {output} | {mean:+.3f} +- {se:.3f} | {n} |")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("step", choices=("mocks", "estimate"))
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--calibration", type=Path)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--part", default="0/1")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--n-pairs", type=int, default=N_PAIRS)
    args = parser.parse_args()
    {"mocks": mocks, "estimate": estimate}[args.step](args)


if __name__ == "__main__":
    main()
