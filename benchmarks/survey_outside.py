"""A galaxy model outside the survey calibration, in the survey's own geometry (issue 27;
docs/survey.md, "A galaxy model outside the calibration").

The box estimator's Validation 3 (docs/estimate.md) in a survey footprint: mocks of held-out
boxes (boxes the calibration never saw), each made twice from the same box, observer, HOD
seed and thinning seed, once with the reference HOD (the centre of the design's prior) and
once with velocity biases outside the prior (alpha_c = 0.8, alpha_s = 1.6, against the
prior's [0, 0.4] and [0.7, 1.3]). Both are estimated with the survey calibration; the shift
of a box is (posterior mean of the outside model - that of the reference) / the reference's
posterior sd, per output, and its mean over the boxes is compared with the box estimator's
bound, 0.5 (with its standard error). Pairing removes the box's and the observer's
fluctuation, so the shift is the model's alone.

Usage (resumable; ``--part I/N`` makes the I-th of N shares of the mocks in one process)::

    python benchmarks/survey_outside.py mocks --study STUDY --design /work/runs/cal/held_out \
        [--part 0/2]
    python benchmarks/survey_outside.py estimate --study STUDY \
        --design /work/runs/cal/held_out --calibration CAL.h5 [--out SHIFTS.json]

``--name`` and ``--dir`` pick the catalogue as in ``survey_fsigma8.py`` (default the SDSS
DR7 volume-limited sample). The boxes' observers and seeds come from :data:`SEED`, declared
here before any estimate (not the design's 2701 nor the held-out challenge's 2702).
"""

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import survey_fsigma8  # noqa: E402
from bullseye.inference.design import HOD_PRIOR  # noqa: E402
from bullseye.inference.galaxy_estimate import estimate_compressed  # noqa: E402
from bullseye.inference.survey_calibration import read_survey_calibration  # noqa: E402
from bullseye.inference.survey_estimate import epoch_estimate  # noqa: E402
from bullseye.study.survey_mocks import (  # noqa: E402
    add_multipoles,
    plan_tasks,
    read_rows,
    run_mock_study,
    study_dir,
)

SEED = 2703
N_BOXES = 30
#: The reference HOD: the prior's centre (offsets in dex from M_min, velocity biases).
CENTRE = {k: 0.5 * (lo + hi) for k, (lo, hi) in HOD_PRIOR.items()}
#: The outside model: velocity biases beyond the prior (the box Validation 3's values).
MODELS = {"reference": CENTRE, "velocity_bias": {**CENTRE, "alpha_c": 0.8, "alpha_s": 1.6}}
OUTPUTS = ("f", "f_sigma8", "omega_m")
PASS_SIGMA = 0.5


def paired_tasks(design, n_boxes=N_BOXES, seed=SEED):
    """Two tasks a box (one per model of :data:`MODELS`) sharing observer and seeds."""
    base = plan_tasks(design, HOD_PRIOR, n_boxes, seed)
    return [
        replace(t, name=f"{t.box}_{model}", hod=dict(hod))
        for t in base
        for model, hod in MODELS.items()
    ]


def mocks(args):
    geometry, _, _ = survey_fsigma8.geometry_of(args.dir, args.name)
    tasks = paired_tasks(args.design, args.n_boxes)
    if args.part:
        i, n = (int(v) for v in args.part.split("/"))
        boxes = sorted({t.box for t in tasks})[i::n]
        tasks = [t for t in tasks if t.box in boxes]
    out = study_dir(args.study, geometry, "outside")
    start = time.perf_counter()
    run_mock_study(args.design, geometry, tasks, out, progress=lambda s: print(s, flush=True))
    add_multipoles(out, geometry, tasks, progress=lambda s: print(s, flush=True))
    print(f"{len(tasks)} mocks in {out}, {time.perf_counter() - start:.0f} s")


def _estimates(survey, rows, name, seed):
    """{mock name: epoch Estimate} of the rows with every component of set ``name``."""
    cal = survey.get(name)
    n_g = float(survey.geometry["number_density_h3_mpc3"])
    made = [r for r in rows if "failed" not in r]
    values = np.array(
        [
            [
                dict(zip(r["names"], r["values"], strict=True)).get(c, np.nan)
                for c in cal.training.names
            ]
            for r in made
        ],
        dtype=np.float64,
    )
    ok = np.all(np.isfinite(values), axis=1)
    used = [r for r, good in zip(made, ok, strict=True) if good]
    data = cal.compression.apply(values[ok])
    found = estimate_compressed(cal, data, np.full(len(used), n_g), 1.0, seed)
    return {
        r["task"]["name"]: epoch_estimate(e, cal, survey.z_eff)
        for r, e in zip(used, found, strict=True)
    }


def paired_shifts(estimates, boxes, model):
    """Per output: (mean shift, its standard error, boxes) of ``model`` against the
    reference, in the reference's posterior sds, over the boxes with both mocks."""
    out = {}
    for output in OUTPUTS:
        z = []
        for box in boxes:
            ref, other = estimates.get(f"{box}_reference"), estimates.get(f"{box}_{model}")
            if ref is None or other is None:
                continue
            r, o = ref.summary()[output], other.summary()[output]
            z.append((o["mean"] - r["mean"]) / r["std"])
        z = np.array(z)
        out[output] = (float(z.mean()), float(z.std(ddof=1) / np.sqrt(len(z))), len(z))
    return out


def estimate(args):
    survey = read_survey_calibration(args.calibration)
    geometry, _, _ = survey_fsigma8.geometry_of(args.dir, args.name)
    survey.check(geometry.record())
    tasks = paired_tasks(args.design, args.n_boxes)
    rows = read_rows(study_dir(args.study, geometry, "outside"), tasks, multipoles=True)
    failed = sorted(r["task"]["name"] for r in rows if "failed" in r)
    boxes = sorted({t.box for t in tasks})
    result = {"seed": SEED, "models": MODELS, "failed": failed, "shifts": {}}
    print(f"{len(rows)} mocks of {len(boxes)} boxes, {len(failed)} failed")
    print("| set | model | output | mean shift (sd of one box) | boxes | passed (<= 0.5) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name in args.sets or survey.calibrations:
        estimates = _estimates(survey, rows, name, seed=7)
        for model in MODELS:
            if model == "reference":
                continue
            shifts = paired_shifts(estimates, boxes, model)
            result["shifts"].setdefault(name, {})[model] = shifts
            for output, (mean, se, n) in shifts.items():
                verdict = "yes" if abs(mean) <= PASS_SIGMA else "no"
                print(
                    f"| {name} | {model} | {output} | {mean:+.2f} +- {se:.2f} | {n} | {verdict} |"
                )
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("step", choices=("mocks", "estimate"))
    parser.add_argument("--study", type=Path, required=True)
    parser.add_argument("--design", type=Path, required=True)
    parser.add_argument("--calibration", type=Path)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--sets", nargs="*", default=None)
    parser.add_argument("--name", default="sdss_dr7_vollim")
    parser.add_argument("--dir", type=Path, default=Path("/work/runs/catalogues"))
    parser.add_argument("--n-boxes", type=int, default=N_BOXES)
    parser.add_argument("--part", default=None, help="I/N: the I-th of N shares of the boxes")
    args = parser.parse_args()
    {"mocks": mocks, "estimate": estimate}[args.step](args)


if __name__ == "__main__":
    main()
