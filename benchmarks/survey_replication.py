"""Does replicating the periodic box move the survey mocks' mean? (issue 27; docs/survey.md,
"Replication").

The survey mocks come from the design's 170.667 Mpc/h boxes, replicated as the survey's depth
needs. docs/estimate.md measured that 170.667 and 341.333 Mpc/h boxes differ in their box
statistics, so replication could bias the mean of the mocks and not only their scatter. The
test: the SDSS DR7 volume-limited sample's footprint (7,300 deg^2) cut at 170 Mpc/h, where an
observer at the centre of a 341.333 Mpc/h box sees no galaxy twice, mocked

- ``large``: from 341.333 Mpc/h boxes of 256^3 particles (the design's particle mass), the
  observer at the centre, no replication;
- ``small``: from 170.667 Mpc/h boxes of 128^3 (the design's boxes), the observer uniform in
  the box, the box replicated (about 40% of the galaxies are images of others);

one cosmology (Omega_m 0.3, sigma8 0.8, the camb Planck 2018 spectrum), one HOD (the prior's
centre), the design's PM settings. Each box gives two mocks: the footprint as it is and in the
box reflected through the observer (the antipodal cap: disjoint galaxies in the large box).
Both summaries of the calibration are measured (the Bull's Eye ratios and P0, P2 in the
survey's window).

The result per component is the shift (mean large - mean small) in units of one mock's
standard deviation (pooled over both sets), with the standard error from the box-to-box
scatter of the box means (the two mocks of a box are not independent), and per summary set
Hotelling's T^2 test of equal means. Seeds are declared in :data:`SEED` before any mock.

At 170 Mpc/h the Bull's Eye has no slab left (its wedges keep 4 smoothing lengths, 69 Mpc/h,
from every edge), so ``--geometry patch`` tests it where it is measured: the part of the SDSS
footprint at RA 150-200, Dec 10-40 deg (1,300 deg^2), 30-300 Mpc/h deep, its own slabs. Its
cone (half-opening about 25 deg) fits in a 341.333 Mpc/h box from an observer 150 Mpc/h behind
the centre, opposite the patch; the views of a box are the box as it is and turned by the two
cyclic permutations of its axes (cones 115 deg apart: disjoint in the large box).

Usage (resumable: a box's row is written atomically when its mocks are done)::

    python benchmarks/survey_replication.py boxes --size large --out DIR [--part 0/2] \
        [--geometry cut|patch]
    python benchmarks/survey_replication.py boxes --size small --out DIR [--geometry ...]
    python benchmarks/survey_replication.py compare --out DIR [--json SHIFTS.json]

The snapshots are not kept (a 256^3 snapshot is 580 MB); the halos are (``halos/``).
"""

import argparse
import dataclasses
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy import stats as scipy_stats
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).parent))
import survey_catalogues as catalogues  # noqa: E402
import survey_fsigma8  # noqa: E402
from bullseye._io import atomic_path  # noqa: E402
from bullseye.inference.design import HOD_PRIOR  # noqa: E402
from bullseye.sim.cosmology import Cosmology  # noqa: E402
from bullseye.sim.pm import SimulationConfig, simulate  # noqa: E402
from bullseye.study.survey_geometry import SurveyGeometry  # noqa: E402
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
from bullseye.survey.footprint import Footprint  # noqa: E402
from bullseye.survey.statistics import place_slabs, shot_noise_smoothing  # noqa: E402
from bullseye.tracers.halos import find_halos, write_halos  # noqa: E402

SEED = 2704
DEPTH = 170.0
COSMOLOGY = {
    "omega_m": 0.3,
    "omega_lambda": 0.7,
    "h": 0.6766,
    "sigma8": 0.8,
    "n_s": 0.9665,
    "spectrum": "camb_planck18",
}
#: (particles per side, box side Mpc/h, boxes) of each set.
SIZES = {"large": (256, 1024.0 / 3.0, 20), "small": (128, 512.0 / 3.0, 40)}
CENTRE = {k: 0.5 * (lo + hi) for k, (lo, hi) in HOD_PRIOR.items()}


#: The patch of ``--geometry patch``: RA and Dec bounds (deg), depth (Mpc/h), the observer's
#: distance behind the box centre (Mpc/h).
PATCH = {"ra": (150.0, 200.0), "dec": (10.0, 40.0), "depth": 300.0, "behind": 150.0}


def geometry(kind="cut"):
    """The SDSS DR7 sample's geometry cut at :data:`DEPTH`, or its :data:`PATCH`."""
    if kind == "cut":
        geom, _, _ = survey_fsigma8.geometry_of(
            "/work/runs/catalogues", "sdss_dr7_vollim", max_limit=DEPTH
        )
        return geom
    return patch_geometry()


def patch_geometry():
    """The :data:`PATCH` of the SDSS sample: its coverage map within the bounds, the sample's
    galaxies there, slabs placed on them at the sample's smoothing."""
    catalog, _ = catalogues.load("/work/runs/catalogues", "sdss_dr7_vollim")
    built = catalogues.sample(catalog, survey_fsigma8.DENSITY, max_limit=PATCH["depth"])
    whole = built["footprint"]
    footprint = Footprint.from_healpix(whole.healpix_mask, whole.nest, PATCH["ra"], PATCH["dec"])
    sample = built["sample"]
    sample = sample.select(footprint.contains(sample.ra, sample.dec))
    slabs, _ = place_slabs(sample, footprint, built["limit"], built["near"])
    smoothing = shot_noise_smoothing(survey_fsigma8.DENSITY, slabs[0].thickness)
    slabs, _ = place_slabs(
        sample, footprint, built["limit"], built["near"], smoothing_length=smoothing
    )
    return SurveyGeometry(
        footprint=footprint,
        target=(np.array([built["near"], built["limit"]]), np.array([survey_fsigma8.DENSITY])),
        min_distance=built["near"],
        max_distance=built["limit"],
        omega_m=catalogues.OMEGA_M,
        z_eff=float(np.average(sample.redshift, weights=sample.weight)),
        number_density=survey_fsigma8.DENSITY,
        slabs=tuple(slabs),
        smoothing=smoothing,
    )


def _observer(size, box, rng, kind, geom):
    """The observer of a box's views (Mpc/h, box coordinates)."""
    if size == "small":
        return tuple(float(v) for v in rng.uniform(0, box, 3))
    if kind == "cut":
        return (0.5 * box,) * 3
    ra, dec = np.radians(geom.footprint.centre)
    d = np.array([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)])
    return tuple(float(v) for v in 0.5 * box - PATCH["behind"] * d)


def permuted(halos, turn):
    """The halos of the box with its axes turned cyclically ``turn`` times (a rotation)."""
    order = np.roll(np.arange(3), -int(turn))
    return dataclasses.replace(
        halos,
        position=np.ascontiguousarray(halos.position[:, order]),
        velocity=np.ascontiguousarray(halos.velocity[:, order]),
    )


def reflected(halos):
    """The halos of the box reflected through its centre (x -> L - x, v -> -v)."""
    box = float(halos.box_size)
    return dataclasses.replace(
        halos, position=np.mod(box - halos.position, box), velocity=-halos.velocity
    )


#: Views of a box per geometry: the box and its reflection through the centre (``cut``, an
#: observer at the centre sees the antipodal cap), or its cyclic turns (``patch``).
VIEWS = {"cut": (0, 1), "patch": (0, 1, 2)}


def box_tasks(size, index, kind="cut", geom=None):
    """The mocks' tasks of one box (observer, HOD and thinning seeds), one per view."""
    n_side, box, _ = SIZES[size]
    salt = [] if kind == "cut" else [1]
    rng = np.random.default_rng([SEED, list(SIZES).index(size), index, *salt])
    observer = _observer(size, box, rng, kind, geom)
    tasks = []
    for view in VIEWS[kind]:
        hod_seed, thinning_seed = (int(s) for s in rng.integers(0, 2**31, 2))
        reflect = kind == "cut" and view == 1
        where = tuple(float((box - v) % box) for v in observer) if reflect else observer
        tasks.append(
            MockTask(
                name=f"{size}{index:03d}_v{view}",
                box=f"{size}{index:03d}",
                box_index=index,
                draw=view,
                omega_m=COSMOLOGY["omega_m"],
                sigma8=COSMOLOGY["sigma8"],
                hod=dict(CENTRE),
                observer=where,
                hod_seed=hod_seed,
                thinning_seed=thinning_seed,
            )
        )
    return tasks


def sim_seed(size, index):
    return SEED * 100_000 + 1000 * list(SIZES).index(size) + index


def one_box(size, index, geom, randoms, kind="cut", halo_dir=None):
    """Simulate one box, find its halos (kept in ``halo_dir``), make and measure its
    mocks: the row."""
    n_side, box, _ = SIZES[size]
    config = SimulationConfig(n_side=n_side, box_size=box, seed=sim_seed(size, index))
    start = time.perf_counter()
    snapshot = simulate(Cosmology(**COSMOLOGY), config)
    seconds = {"pm": time.perf_counter() - start}
    start = time.perf_counter()
    halos = find_halos(snapshot, LINKING_LENGTH, MIN_MEMBERS)
    seconds["fof"] = time.perf_counter() - start
    if halo_dir is not None:
        halo_dir.mkdir(exist_ok=True)
        write_halos(halo_dir / f"{size}{index:03d}.h5", halos)
    start = time.perf_counter()
    views = []
    for task in box_tasks(size, index, kind, geom):
        if kind == "cut":  # the view through the reflected box: the observer reflected with it
            view_halos = halos if task.draw == 0 else reflected(halos)
        else:
            view_halos = permuted(halos, task.draw)
        table, _, _ = make_mock(task, snapshot, view_halos, geom)
        provenance = json.loads(table.meta["PROVENANCE"])
        catalog = mock_catalog(table, geom)
        values, _ = survey_summary(catalog, geom)
        views.append(
            {
                "task": task.record(),
                "n_galaxies": len(table),
                "replicas": provenance["replicas"],
                "repeated_galaxies": provenance["repeated_galaxies"],
                "bulls_eye": [float(v) for v in values],
                "multipoles": [float(v) for v in multipole_summary(catalog, geom, randoms)],
            }
        )
    seconds["mocks"] = time.perf_counter() - start
    return {
        "geometry": kind,
        "size": size,
        "box": index,
        "n_side": n_side,
        "box_size_mpch": box,
        "sim_seed": config.seed,
        "n_halos": int(halos.n_halos),
        "views": views,
        "seconds": {k: round(v, 1) for k, v in seconds.items()},
    }


def boxes(args):
    out = Path(args.out)
    (out / "rows").mkdir(parents=True, exist_ok=True)
    geom = geometry(args.geometry)
    randoms = geometry_randoms(geom)
    part, parts = (int(v) for v in args.part.split("/"))
    for index in range(SIZES[args.size][2]):
        path = out / "rows" / f"{args.size}{index:03d}.json"
        if index % parts != part or path.exists():
            continue
        with threadpool_limits(args.threads):
            row = one_box(args.size, index, geom, randoms, args.geometry, out / "halos")
        with atomic_path(path) as tmp:
            Path(tmp).write_text(json.dumps(row, indent=1))
        n = [v["n_galaxies"] for v in row["views"]]
        rep = [v["repeated_galaxies"] for v in row["views"]]
        print(f"{path.name}: galaxies {n}, repeated {rep}, {row['seconds']}", flush=True)


def _box_means(rows, key):
    """(per-box mean over its views, all views) of one summary; NaN where no view of the
    box has a value (a component no slab measured)."""
    per_view = np.array([v[key] for r in rows for v in r["views"]], dtype=np.float64)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN boxes stay NaN
        per_box = np.nanmean(per_view.reshape(len(rows), -1, per_view.shape[1]), axis=1)
    return per_box, per_view


def _measured(rows_large, rows_small, key, fraction=0.8):
    """Per component of ``key``: whether at least ``fraction`` of the boxes of each set
    measure it."""
    return np.all(
        [np.mean(np.isfinite(_box_means(rows, key)[0]), 0) >= fraction
         for rows in (rows_large, rows_small)],
        axis=0,
    )  # fmt: skip


def shifts(rows_large, rows_small, key, names):
    """The shift of each component and Hotelling's T^2 of the box means (module doc), over
    the boxes where the component (for T^2: every component) has a value."""
    columns = _measured(rows_large, rows_small, key)
    boxes_l, views_l = (a[:, columns] for a in _box_means(rows_large, key))
    boxes_s, views_s = (a[:, columns] for a in _box_means(rows_small, key))
    sd = np.sqrt(0.5 * (np.nanvar(views_l, axis=0, ddof=1) + np.nanvar(views_s, axis=0, ddof=1)))
    components = []
    for j, name in enumerate(names):
        a, b = boxes_l[:, j], boxes_s[:, j]
        a, b = a[np.isfinite(a)], b[np.isfinite(b)]
        delta = a.mean() - b.mean()
        error = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
        components.append(
            {
                "name": name,
                "shift_in_mock_sd": float(delta / sd[j]),
                "error": float(error / sd[j]),
                "mean_large": float(a.mean()),
                "mean_small": float(b.mean()),
                "mock_sd": float(sd[j]),
                "boxes": [len(a), len(b)],
            }
        )
    full_l = boxes_l[np.all(np.isfinite(boxes_l), axis=1)]
    full_s = boxes_s[np.all(np.isfinite(boxes_s), axis=1)]
    n_l, n_s, p = len(full_l), len(full_s), len(names)
    delta = full_l.mean(axis=0) - full_s.mean(axis=0)
    pooled = ((n_l - 1) * np.cov(full_l.T) + (n_s - 1) * np.cov(full_s.T)) / (n_l + n_s - 2)
    t2 = float(n_l * n_s / (n_l + n_s) * delta @ np.linalg.solve(pooled, delta))
    dof = n_l + n_s - p - 1
    f_stat = t2 * dof / (p * (n_l + n_s - 2))
    return {
        "components": components,
        "hotelling_t2": t2,
        "p_value": float(scipy_stats.f.sf(f_stat, p, dof)),
        "boxes": {"large": n_l, "small": n_s},
    }


def compare(args):
    rows = [json.loads(p.read_text()) for p in sorted(Path(args.out, "rows").glob("*.json"))]
    large = [r for r in rows if r["size"] == "large"]
    small = [r for r in rows if r["size"] == "small"]
    kind = large[0].get("geometry", "cut")
    geom = geometry(kind)
    names = {"bulls_eye": summary_names(geom.filling_factors), "multipoles": multipole_names()}
    # a component is compared where at least 80% of the boxes of each set measure it (in
    # one of their views); a summary set where one of its components is
    keep = {key: _measured(large, small, key) for key in names}
    names = {key: [n for n, k in zip(names[key], keep[key], strict=True) if k] for key in names}
    measured = [key for key in names if names[key]]
    result = {
        "geometry": kind,
        **{key: shifts(large, small, key, names[key]) for key in measured},
        "not_measured": [key for key in names if key not in measured],
        "repeated_fraction": {
            size: float(
                np.mean([v["repeated_galaxies"] / v["n_galaxies"] for r in rs for v in r["views"]])
            )
            for size, rs in (("large", large), ("small", small))
        },
        "seconds_per_box": {
            size: {k: float(np.mean([r["seconds"][k] for r in rs])) for k in rs[0]["seconds"]}
            for size, rs in (("large", large), ("small", small))
            if rs
        },
    }
    for key in result["not_measured"]:
        print(f"{key}: not compared (no component measured in 80% of the boxes)")
    for key in measured:
        s = result[key]
        print(f"{key}: T^2 {s['hotelling_t2']:.1f}, p {s['p_value']:.3f}, boxes {s['boxes']}")
        for c in s["components"]:
            print(f"  {c['name']:>28}: {c['shift_in_mock_sd']:+.2f} +- {c['error']:.2f} sd")
    print("repeated galaxies:", result["repeated_fraction"])
    print("seconds per box:", result["seconds_per_box"])
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("boxes")
    b.add_argument("--size", choices=sorted(SIZES), required=True)
    b.add_argument("--out", required=True)
    b.add_argument("--part", default="0/1")
    b.add_argument("--threads", type=int, default=1)
    b.add_argument("--geometry", choices=sorted(VIEWS), default="cut")
    c = sub.add_parser("compare")
    c.add_argument("--out", required=True)
    c.add_argument("--json")
    args = parser.parse_args()
    {"boxes": boxes, "compare": compare}[args.command](args)


if __name__ == "__main__":
    main()
