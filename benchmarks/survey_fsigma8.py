"""f sigma8 of observed catalogues from mocks of their own footprint (issue 27; docs/survey.md,
"f sigma8 of a survey from mocks of its footprint").

Usage::

    nice -n 19 python benchmarks/survey_fsigma8.py mocks --name sdss_dr7_vollim --dir DIR
        --study STUDY --design RUN --role design --n-mocks 400
    nice -n 19 python benchmarks/survey_fsigma8.py calibrate --name ... --study STUDY
        --design RUN --n-mocks 400 --out CAL.h5
    nice -n 19 python benchmarks/survey_fsigma8.py challenge --name ... --study STUDY
        --held-out RUN --n-mocks 150 --calibration CAL.h5 --out CHALLENGE.json
    nice -n 19 python benchmarks/survey_fsigma8.py estimate --name ... --calibration CAL.h5

DIR holds the catalogue files of ``benchmarks/survey_catalogues.py`` (sha256 checked); the
sample is that script's (its footprint, near edge z = 0.01, limit where n(r) falls to
1e-3 (h/Mpc)^3, thinned with seed 1 to that constant density). The geometry: that footprint,
the constant target n_g = 1e-3 between the near edge and the limit, the sample's slabs
(``place_slabs``) and one smoothing, the shot-noise floor at n_g.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import survey_catalogues as catalogues  # noqa: E402

from bullseye.inference.design import HOD_PRIOR  # noqa: E402
from bullseye.study.survey_mocks import (  # noqa: E402
    SurveyGeometry,
    add_multipoles,
    plan_tasks,
    run_mock_study,
    study_dir,
)
from bullseye.survey.statistics import place_slabs, shot_noise_smoothing  # noqa: E402

DENSITY = 1e-3
#: Seeds of the mock draws (declared here before any estimate): design and held-out.
SEEDS = {"design": 2701, "held_out": 2702}


def geometry_of(directory, name, density=DENSITY):
    """(SurveyGeometry, the thinned sample, the sample's numbers) of one catalogue."""
    catalog, _ = catalogues.load(directory, name)
    built = catalogues.sample(catalog, density)
    footprint = built["footprint"]
    sample = built["sample"]
    slabs, _ = place_slabs(sample, footprint, built["limit"], built["near"])
    smoothing = shot_noise_smoothing(density, slabs[0].thickness)
    slabs, left_out = place_slabs(
        sample, footprint, built["limit"], built["near"], smoothing_length=smoothing
    )
    geometry = SurveyGeometry(
        footprint=footprint,
        target=(np.array([built["near"], built["limit"]]), np.array([density])),
        min_distance=built["near"],
        max_distance=built["limit"],
        omega_m=catalogues.OMEGA_M,
        z_eff=built["z_eff"],
        number_density=density,
        slabs=tuple(slabs),
        smoothing=smoothing,
    )
    return geometry, sample, built


def mocks(args):
    geometry, _, _ = geometry_of(args.dir, args.name)
    tasks = plan_tasks(args.design, HOD_PRIOR, args.n_mocks, SEEDS[args.role])
    out = study_dir(args.study, geometry, args.role)
    start = time.perf_counter()
    rows = run_mock_study(args.design, geometry, tasks, out, progress=lambda s: print(s, flush=True))
    print(f"{len(rows)} rows in {out}, {time.perf_counter() - start:.0f} s")


def multipoles(args):
    geometry, _, _ = geometry_of(args.dir, args.name)
    tasks = plan_tasks(args.design, HOD_PRIOR, args.n_mocks, SEEDS[args.role])
    out = study_dir(args.study, geometry, args.role)
    add_multipoles(out, geometry, tasks, progress=lambda s: print(s, flush=True))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("step", choices=["mocks", "multipoles"])
    parser.add_argument("--name", default="sdss_dr7_vollim")
    parser.add_argument("--dir", type=Path, default=Path("/work/runs/catalogues"))
    parser.add_argument("--study", type=Path, required=True)
    parser.add_argument("--design", type=Path)
    parser.add_argument("--role", default="design", choices=sorted(SEEDS))
    parser.add_argument("--n-mocks", type=int, default=400)
    args = parser.parse_args()
    {"mocks": mocks, "multipoles": multipoles}[args.step](args)


if __name__ == "__main__":
    main()
