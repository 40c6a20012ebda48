"""f sigma8 of observed catalogues from mocks of their own footprint (issue 27; docs/survey.md,
"f sigma8 of a survey from mocks of its footprint").

Usage (each step resumable; ``nice -n 19 python -u`` on a shared machine)::

    python benchmarks/survey_fsigma8.py mocks --study STUDY --design /work/runs/cal/design \
        --role design --n-mocks 400 [--boxes FIRST:LAST]
    python benchmarks/survey_fsigma8.py mocks --study STUDY --design /work/runs/cal/held_out \
        --role held_out --n-mocks 200
    python benchmarks/survey_fsigma8.py multipoles --study STUDY --design RUN --role ROLE \
        --n-mocks N
    python benchmarks/survey_fsigma8.py calibrate --study STUDY --design /work/runs/cal/design \
        --n-mocks 400 --out CAL.h5
    python benchmarks/survey_fsigma8.py challenge --study STUDY \
        --design /work/runs/cal/held_out --n-mocks 200 --calibration CAL.h5 --out CH.json
    python benchmarks/survey_fsigma8.py estimate --calibration CAL.h5

``--name`` picks the catalogue (default ``sdss_dr7_vollim``) and ``--dir`` the directory of
the files of ``benchmarks/survey_catalogues.py`` (default /work/runs/catalogues; sha256
checked). The sample is that script's (its coverage footprint of the whole catalogue, near
edge z = 0.01, limit where n(r) falls to 1e-3 (h/Mpc)^3, thinned with seed 1 to that
constant density); the geometry: that footprint, the constant target n_g = 1e-3 between the
near edge and the limit, the sample's slabs (``place_slabs``) at one smoothing, the
shot-noise floor at n_g. The seeds of the mocks' draws are declared in :data:`SEEDS` (2701
design, 2702 held-out) before any estimate.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import survey_catalogues as catalogues  # noqa: E402
from bullseye._errors import BullseyeError  # noqa: E402
from bullseye.inference.design import HOD_PRIOR  # noqa: E402
from bullseye.inference.survey_calibration import (  # noqa: E402
    build_survey_calibration,
    read_survey_calibration,
    write_survey_calibration,
)
from bullseye.inference.survey_challenge import run_challenge  # noqa: E402
from bullseye.inference.survey_estimate import estimate_catalog, survey_names  # noqa: E402
from bullseye.study.survey_geometry import SurveyGeometry  # noqa: E402
from bullseye.study.survey_mocks import (  # noqa: E402
    add_multipoles,
    plan_tasks,
    read_rows,
    run_mock_study,
    study_dir,
)
from bullseye.survey.statistics import place_slabs, shot_noise_smoothing  # noqa: E402

DENSITY = 1e-3
#: Seeds of the mock draws (declared here before any estimate): design and held-out.
SEEDS = {"design": 2701, "held_out": 2702}


def geometry_of(directory, name, density=DENSITY, max_limit=None):
    """(SurveyGeometry, the thinned sample, the sample's numbers) of one catalogue
    (``max_limit``: cut nearer than the density limit, Mpc/h)."""
    catalog, _ = catalogues.load(directory, name)
    built = catalogues.sample(catalog, density, max_limit=max_limit)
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
    tasks = _part(plan_tasks(args.design, HOD_PRIOR, args.n_mocks, SEEDS[args.role]), args.boxes)
    out = study_dir(args.study, geometry, args.role)
    start = time.perf_counter()
    rows = run_mock_study(
        args.design, geometry, tasks, out, progress=lambda s: print(s, flush=True)
    )
    print(f"{len(rows)} rows in {out}, {time.perf_counter() - start:.0f} s")


def _part(tasks, boxes):
    """The tasks of boxes FIRST:LAST of the plan (another process makes the rest)."""
    if not boxes:
        return tasks
    first, last = (int(v) for v in boxes.split(":"))
    return [t for t in tasks if first <= t.box_index < last]


def multipoles(args):
    geometry, _, _ = geometry_of(args.dir, args.name)
    tasks = _part(plan_tasks(args.design, HOD_PRIOR, args.n_mocks, SEEDS[args.role]), args.boxes)
    out = study_dir(args.study, geometry, args.role)
    add_multipoles(out, geometry, tasks, progress=lambda s: print(s, flush=True))


def k_cut(rows, k_min):
    """The rows without the P0, P2 bands whose lower edge is below ``k_min`` (h/Mpc; None
    keeps every band): the bands the box's replication moves (docs/survey.md,
    "Replication")."""
    if not k_min:
        return rows

    def below(name):
        return "_k" in name and float(name.split("_k")[1].split("_")[0]) < k_min

    out = []
    for row in rows:
        if "failed" not in row:
            keep = [i for i, n in enumerate(row["names"]) if not below(n)]
            row = {
                **row,
                "names": [row["names"][i] for i in keep],
                "values": [row["values"][i] for i in keep],
            }
        out.append(row)
    return out


def calibrate(args):
    geometry, _, _ = geometry_of(args.dir, args.name)
    tasks = plan_tasks(args.design, HOD_PRIOR, args.n_mocks, SEEDS["design"])
    rows = read_rows(study_dir(args.study, geometry, "design"), tasks, multipoles=True)
    rows = k_cut(rows, args.k_min)
    start = time.perf_counter()
    survey = build_survey_calibration(rows, geometry.record(), HOD_PRIOR, seed=0)
    write_survey_calibration(args.out, survey)
    print(
        f"{args.out}: {', '.join(survey.calibrations)}; mocks {survey.rows['made']} made of "
        f"{len(rows)}, {len(survey.rows['failed'])} failed; used per set "
        f"{survey.rows['per_set']}; {time.perf_counter() - start:.0f} s"
    )
    for name, cal in survey.calibrations.items():
        print(f"  {name}: {len(cal.emulators)} components, {cal.noise.n_boxes} boxes")


def challenge(args):
    geometry, _, _ = geometry_of(args.dir, args.name)
    survey = read_survey_calibration(args.calibration)
    survey.check(geometry.record())
    tasks = plan_tasks(args.design, HOD_PRIOR, args.n_mocks, SEEDS["held_out"])
    rows = read_rows(study_dir(args.study, geometry, "held_out"), tasks, multipoles=True)
    rows = k_cut(rows, args.k_min)
    report = {}
    for name in args.sets or survey.calibrations:
        start = time.perf_counter()
        try:
            result = run_challenge(survey, rows, name, seed=11)
        except BullseyeError as exc:
            print(f"\n{name}: {exc}")
            continue
        report[name] = result
        print(
            f"\n{name}: {result['n']} held-out mocks of {result['boxes']} boxes "
            f"({len(result['left_out'])} left out), {time.perf_counter() - start:.0f} s"
        )
        print(
            "| output | coverage 68 (band) | coverage 95 | SBC p | mean z (limit) | rms z (band) "
            "| median 68% width (limit) | thirds ok | passed |"
        )
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for output, row in result["scores"].items():
            c68, c95 = row["coverage68"], row["coverage95"]
            thirds = all(
                not np.isfinite(t["difference"]) or abs(t["difference"]) <= 3 * t["noise"]
                for key in ("thirds_omega_m", "thirds_sigma8")
                for t in row[key]
            )
            print(
                f"| {output} | {c68['value']:.3f} ({c68['band'][0]:.3f}-{c68['band'][1]:.3f}) "
                f"| {c95['value']:.3f} | {row['ranks']['p']:.3g} | {row['mean_z']['value']:+.3f} "
                f"({row['mean_z']['limit']:.3f}) | {row['rms_z']['value']:.3f} "
                f"({row['rms_z']['band'][0]:.3f}-{row['rms_z']['band'][1]:.3f}) "
                f"| {row['width']['value']:.3f} ({row['width']['limit']:.3f}) | {thirds} "
                f"| {result['passed'][output]} |"
            )
    with open(args.out, "w") as f:
        json.dump(report, f, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


#: Published f sigma8 of each catalogue: (value, minus, plus, redshift, reference).
PUBLISHED = {
    "sdss_dr7_vollim": (0.49, 0.14, 0.15, 0.15, "Howlett et al. 2015, MGS"),
    "6dfgs": (0.423, 0.055, 0.055, 0.067, "Beutler et al. 2012"),
    "2dfgrs_sgp": (0.51, 0.06, 0.06, 0.17, "Song & Percival 2009"),
}


def estimate(args):
    survey = read_survey_calibration(args.calibration)
    geometry, sample, built = geometry_of(args.dir, args.name)
    start = time.perf_counter()
    estimates, values, _ = estimate_catalog(survey, sample, geometry.footprint, seed=5)
    seconds = time.perf_counter() - start
    value, minus, plus, z, ref = PUBLISHED[args.name]
    area = built["area_deg2"]
    print(
        f"{args.name}: {sample.n_galaxies} galaxies, z_eff {survey.z_eff:.4f}, "
        f"{area:,.0f} deg^2, volume {geometry.volume:.3g} (Mpc/h)^3; estimate {seconds:.1f} s"
    )
    print(
        "| set | f sigma8(z_eff) median [68%] [95%] | f(z_eff) [68%] | Omega_m [68%] "
        "| published | area for the published sigma, deg^2 |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for name, e in estimates.items():
        s = e.summary()
        med = {k: float(e.marginals[k].quantile([0.5])[0]) for k in ("f_sigma8", "f", "omega_m")}
        sigma = 0.5 * (s["f_sigma8"]["hi68"] - s["f_sigma8"]["lo68"])
        needed = area * (sigma / (0.5 * (minus + plus))) ** 2
        print(
            f"| {name} | {med['f_sigma8']:.3f} [{s['f_sigma8']['lo68']:.3f}, "
            f"{s['f_sigma8']['hi68']:.3f}] [{s['f_sigma8']['lo95']:.3f}, "
            f"{s['f_sigma8']['hi95']:.3f}] | {med['f']:.3f} [{s['f']['lo68']:.3f}, "
            f"{s['f']['hi68']:.3f}] | {med['omega_m']:.3f} [{s['omega_m']['lo68']:.3f}, "
            f"{s['omega_m']['hi68']:.3f}] | {value} +{plus}/-{minus} at {z} ({ref}) "
            f"| {needed:,.0f} |"
        )
    print(
        "data summary:", dict(zip(survey_names(survey), np.round(values, 4).tolist(), strict=True))
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "step", choices=["mocks", "multipoles", "calibrate", "challenge", "estimate"]
    )
    parser.add_argument("--out", type=Path)
    parser.add_argument("--calibration", type=Path)
    parser.add_argument("--sets", nargs="*", default=None, help="statistic sets (default all)")
    parser.add_argument("--name", default="sdss_dr7_vollim")
    parser.add_argument("--dir", type=Path, default=Path("/work/runs/catalogues"))
    parser.add_argument("--study", type=Path)
    parser.add_argument("--design", type=Path)
    parser.add_argument("--role", default="design", choices=sorted(SEEDS))
    parser.add_argument("--n-mocks", type=int, default=400)
    parser.add_argument("--boxes", default=None, help="FIRST:LAST box indices of the plan to make")
    parser.add_argument(
        "--k-min", type=float, default=None, help="leave out the P0, P2 bands below, h/Mpc"
    )
    args = parser.parse_args()
    steps = dict(
        mocks=mocks,
        multipoles=multipoles,
        calibrate=calibrate,
        challenge=challenge,
        estimate=estimate,
    )
    steps[args.step](args)


if __name__ == "__main__":
    main()
