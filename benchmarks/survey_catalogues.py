"""Observed catalogues through the survey stage at a density the calibration covers
(docs/survey.md, "Real catalogues": where each file comes from and what it holds).

Usage::

    nice -n 19 python benchmarks/survey_catalogues.py --dir DIR --out OUT [--density N]
        [--only NAME ...] [--null-draws K]

DIR holds the copied files (none is in the repository; their sha256 are checked):

- ``vollim_dr7_cbp_102709.fits``: github.com/DESI-UR/VAST, ``example_scripts/``, the SDSS
  DR7 main galaxy sample, volume-limited by its makers (columns z, ra, dec, weight);
- ``surveyvisualiser_2df.npy``, ``surveyvisualiser_6df.npy``: github.com/Samreay/
  SurveyVisualiser, ``surveyvis/data/2df.npy`` and ``6df.npy``, float32 (N, 3) arrays of RA
  (deg), Dec (deg) and redshift of the 2dFGRS and 6dFGS (no column names, no magnitudes;
  the columns as that repository's ``surveys.py`` reads them).

Per catalogue (a sky region of it: the 2dFGRS's NGP and SGP strips separately, so that each
footprint is one piece): the footprint by the survey stage's coverage rule, its depth by the
n(z) rule, the distance limit where the catalogue's n(r) falls to ``--density`` (default
1e-3 (h/Mpc)^3, the top of the calibration's range), a sample thinned (seeded) to that
constant density between the near edge (z = 0.01) and the limit, and then
``bullseye.survey.run`` on it with a null of randoms uniform in the same footprint and
distance range, as many as the sample has galaxies (the geometry alone: no clustering).
Prints the counts, the volume, z_eff, and the median ratios and double ratios per filling
factor as Markdown; ``--null-draws K`` adds the null's draw-to-draw scatter over K more
randoms (K more runs of the statistics).
"""

import argparse
import hashlib
import time
from pathlib import Path

import numpy as np
from astropy.table import Table

from bullseye._errors import BullseyeError
from bullseye.survey import run
from bullseye.survey.catalog import (
    catalog_from_table,
    constant_density_sample,
    density_limit,
    read_catalog,
    selection_depth,
    write_catalog,
)
from bullseye.survey.ensemble import survey_ensemble
from bullseye.survey.figures import write_csv
from bullseye.survey.footprint import catalog_footprint
from bullseye.survey.pipeline import place_slabs, read_rows
from bullseye.survey.sky import DistanceRedshift
from bullseye.survey.statistics import double_ratio, survey_statistics

OMEGA_M = 0.3

#: The near edge: nearer than z = 0.01 a peculiar velocity of 300 km/s is over a tenth of cz.
NEAR_REDSHIFT = 0.01

#: sha256 of the copied files (docs/survey.md records their repositories and commits).
SHA256 = {
    "vollim_dr7_cbp_102709.fits": (
        "b81508993aaf5f34aa403bf6c60e090d5d6582195e8ea39ef40698705bf36ed0"
    ),
    "surveyvisualiser_2df.npy": "f382ee3713fa109945041bcc10d1987dd40c26b8a7d0c5bd82de17653c9cccf5",
    "surveyvisualiser_6df.npy": "dbf0ee6b49150c1c3df850bf5d38e9a15a634bb2e7d92950ff8f285d8ebe3160",
}


def _in_ra(ra, lo, hi):
    """RA (deg) inside [lo, hi), wrapping through 0 when lo > hi."""
    return (ra >= lo) & (ra < hi) if lo <= hi else (ra >= lo) | (ra < hi)


#: name -> (file, sky region (RA range, Dec range) in deg or None for the whole file, the
#: published f sigma8 it is to be compared with)
CATALOGUES = {
    "sdss_dr7_vollim": (
        "vollim_dr7_cbp_102709.fits",
        None,
        "0.49 +0.15/-0.14 at z = 0.15 (Howlett et al. 2015, MGS)",
    ),
    "2dfgrs_ngp": (
        "surveyvisualiser_2df.npy",
        ((140.0, 230.0), (-10.0, 5.0)),
        "0.51 +- 0.06 at z = 0.17 (Song & Percival 2009)",
    ),
    "2dfgrs_sgp": (
        "surveyvisualiser_2df.npy",
        ((320.0, 60.0), (-38.0, -22.0)),
        "0.51 +- 0.06 at z = 0.17 (Song & Percival 2009)",
    ),
    "6dfgs": (
        "surveyvisualiser_6df.npy",
        None,
        "0.423 +- 0.055 at z = 0.067 (Beutler et al. 2012)",
    ),
}


def checked(path):
    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    if digest != SHA256[Path(path).name]:
        raise SystemExit(f"{path}: sha256 {digest} is not the recorded one")
    return path


def load(directory, name):
    """The catalogue's SurveyCatalog (Omega_m 0.3) inside its sky region, and its row count."""
    file, region, _ = CATALOGUES[name]
    path = checked(Path(directory) / file)
    if path.suffix == ".npy":
        data = np.load(path).astype(np.float64)
        table = Table({"RA": data[:, 0], "DEC": data[:, 1], "Z": data[:, 2]})
        table["RA"].unit = table["DEC"].unit = "deg"
        catalog = catalog_from_table(table, omega_m=OMEGA_M, source=str(path))
    else:
        catalog = read_catalog(path, ra="ra", dec="dec", redshift="z", omega_m=OMEGA_M)
    total = catalog.n_galaxies + sum(catalog.dropped.values())
    if region is not None:
        (ra_lo, ra_hi), (dec_lo, dec_hi) = region
        keep = _in_ra(catalog.ra, ra_lo, ra_hi) & (catalog.dec >= dec_lo) & (catalog.dec < dec_hi)
        catalog = catalog.select(keep)
    return catalog, total


def write_sample(path, ra, dec, redshift, source):
    table = Table({"RA": ra, "DEC": dec, "Z": redshift}, meta={"SOURCE": source})
    table["RA"].unit = table["DEC"].unit = "deg"
    write_catalog(path, table)
    return path


def sample(catalog, density, nside=None, seed=1, max_limit=None):
    """Footprint, depth, distance limit and the constant-density sample of a catalogue
    (``max_limit``, Mpc/h: a nearer limit than the density's, for a shallower cut)."""
    near = float(DistanceRedshift(OMEGA_M).distance(NEAR_REDSHIFT))
    footprint = catalog_footprint(catalog.ra, catalog.dec, "coverage", nside=nside)
    inside = footprint.contains(catalog.ra, catalog.dec)
    distance = catalog.distance[inside]
    depth = selection_depth(distance[distance >= near])
    omega = footprint.solid_angle()
    limit = density_limit(distance, omega, density, min_distance=near, max_distance=depth)
    if max_limit is not None:
        limit = min(limit, float(max_limit))
    thinned = constant_density_sample(catalog, footprint, density, limit, near, seed=seed)
    volume = omega * (limit**3 - near**3) / 3.0
    return {
        "footprint": footprint,
        "outside": int(np.count_nonzero(~inside)),
        "depth": depth,
        "near": near,
        "limit": limit,
        "in_range": int(np.count_nonzero((distance >= near) & (distance <= limit))),
        "sample": thinned,
        "volume": volume,
        "area_deg2": omega * (180.0 / np.pi) ** 2,
        "z_eff": float(np.average(thinned.redshift, weights=thinned.weight)),
        "z_limit": float(DistanceRedshift(OMEGA_M).redshift(limit)),
    }


def randoms_null(built, seed):
    """As many positions uniform in volume in the footprint and range as the sample has, as
    a catalogue (the null of the geometry alone: constant n(r), no clustering)."""
    rng = np.random.default_rng(seed)
    position = built["footprint"].random_positions(
        built["sample"].n_galaxies, built["limit"], rng, min_distance=built["near"]
    )
    r = np.linalg.norm(position, axis=1)
    table = Table(
        {
            "RA": np.degrees(np.arctan2(position[:, 1], position[:, 0])) % 360.0,
            "DEC": np.degrees(np.arcsin(position[:, 2] / r)),
            "Z": DistanceRedshift(OMEGA_M).redshift(r),
        }
    )
    return catalog_from_table(table, omega_m=OMEGA_M, source="randoms")


def slab_rows(catalog, built, slabs):
    """survey_statistics slab by slab; slabs whose wedge has no interior beyond the edge
    margin (a sliver at the footprint's Dec edge) are left out and their tilts returned."""
    rows, left_out = [], []
    for index, slab in enumerate(slabs):
        try:
            measured = survey_statistics(
                catalog,
                built["footprint"],
                max_distance=built["limit"],
                min_distance=built["near"],
                slabs=[slab],
            )
        except BullseyeError as exc:
            if "farther than" not in str(exc):
                raise
            left_out.append(float(slab.tilt))
            continue
        rows += [{**row, "slab": index, "realization": 0} for row in measured]
    return rows, left_out


def medians(rows, key):
    out = {}
    for phi in sorted({float(r["filling_factor"]) for r in rows}):
        values = np.array([float(r[key]) for r in rows if float(r["filling_factor"]) == phi])
        out[phi] = (float(np.nanmedian(values)), int(np.count_nonzero(np.isfinite(values))))
    return out


def measure(name, directory, out, density, null_draws, nside=None):
    catalog, total = load(directory, name)
    built = sample(catalog, density, nside)
    thinned = built["sample"]
    galaxies = write_sample(
        out / f"{name}_sample.ecsv", thinned.ra, thinned.dec, thinned.redshift, name
    )
    start = time.perf_counter()
    slabs, empty = place_slabs(thinned, built["footprint"], built["limit"], built["near"])
    rows, sliver = slab_rows(thinned, built, slabs)
    null = randoms_null(built, seed=11)
    null_path = write_sample(out / f"{name}_null.ecsv", null.ra, null.dec, null.redshift, "null")
    kept = [s for i, s in enumerate(slabs) if i in {r["slab"] for r in rows}]
    null_rows, null_sliver = slab_rows(null, built, kept)
    if null_sliver:  # keep the slabs both have
        index = {i for i, s in enumerate(slabs) if float(s.tilt) in set(null_sliver)}
        rows = [r for r in rows if r["slab"] not in index]
    # the null's slab numbers are those of the kept list: pair them by order
    numbers = sorted({r["slab"] for r in rows})
    relabel = dict(zip(sorted({r["slab"] for r in null_rows}), numbers, strict=True))
    null_rows = [{**r, "slab": relabel[r["slab"]]} for r in null_rows]
    for kind in ("void", "structure"):
        for row, value in zip(rows, double_ratio(rows, null_rows, kind), strict=True):
            row[f"{kind}_double_ratio"] = float(value)
    ensemble = survey_ensemble(rows, null_rows)
    seconds = time.perf_counter() - start
    write_csv(out / f"{name}_slab_statistics.csv", rows)
    write_csv(out / f"{name}_null_slab_statistics.csv", null_rows)
    write_csv(out / f"{name}_survey_ensemble.csv", ensemble)
    fp = built["footprint"]
    n_slab = [r["n_galaxies"] for r in rows if r["filling_factor"] == rows[0]["filling_factor"]]
    print(f"\n### {name}\n")
    print(
        f"{total:,} rows in the file, {catalog.n_galaxies:,} in the region; footprint "
        f"(coverage, nside {fp.attributes()['healpix_nside']}) {built['area_deg2']:,.0f} deg^2, "
        f"RA {fp.ra_min:.1f}-{fp.ra_max:.1f}, Dec {fp.dec_min:.1f}-{fp.dec_max:.1f}, "
        f"{built['outside']:,} outside; depth (n(z) rule) {built['depth']:.1f} Mpc/h; limit at "
        f"n = {density:g} (h/Mpc)^3: {built['limit']:.1f} Mpc/h (z = {built['z_limit']:.4f}); "
        f"{built['in_range']:,} galaxies between {built['near']:.1f} and that, "
        f"{thinned.n_galaxies:,} kept (n = {thinned.n_galaxies / built['volume']:.3g}); "
        f"volume {built['volume']:.3g} (Mpc/h)^3; z_eff {built['z_eff']:.4f}; "
        f"{len(numbers)} slabs measured ({min(n_slab)} to {max(n_slab)} galaxies, smoothing "
        f"{rows[0]['smoothing_mpch']:.1f} Mpc/h), {len(empty)} left out with < 10 galaxies, "
        f"{len(sliver) + len(null_sliver)} slivers with no interior; {seconds:.1f} s.\n"
    )
    print(
        "| kind | phi | ratio median +- jackknife | null | double ratio +- jackknife "
        "| slabs | P signed-rank (slabs) |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for e in ensemble:
        print(
            f"| {e['kind']} | {e['filling_factor']:g} | {e['ratio_median']:.3f} +- "
            f"{e['ratio_error']:.3f} | {e['null_ratio_median']:.3f} | "
            f"{e['double_ratio_median']:.3f} +- {e['double_ratio_error']:.3f} | {e['n_slabs']} "
            f"| {e['p_signed_rank_slabs']:.3g} |"
        )
    print("\n" + through_run(galaxies, null_path, built, out / name, rows, null_rows))
    if null_draws:
        spread(built, kept, null_draws, null_rows)
    return built, ensemble


def through_run(galaxies, null, built, out_dir, rows, null_rows):
    """``bullseye.survey.run`` on the same files: the same rows, or why it stops."""
    try:
        manifest = run(
            galaxies,
            out_dir,
            redshift="Z",
            omega_m=OMEGA_M,
            footprint=built["footprint"],
            max_distance=built["limit"],
            min_distance=built["near"],
            null=null,
            report=False,
        )
    except BullseyeError as exc:
        return f"bullseye.survey.run stops: {exc}"
    same = all(
        np.allclose(
            [float(a[k]) for a in read_rows(out_dir / name) for k in KEYS],
            [float(b[k]) for b in mine for k in KEYS],
            rtol=1e-9,
            equal_nan=True,
        )
        for name, mine in (("slab_statistics.csv", rows), ("null_slab_statistics.csv", null_rows))
    )
    return (
        f"bullseye.survey.run: {manifest['slabs']} slabs, {manifest['wall_seconds']} s; the "
        f"same rows as slab by slab: {same}"
    )


KEYS = ("slab", "n_galaxies", "void_ratio", "structure_ratio")


def spread(built, slabs, draws, first):
    """The null's median ratios over more randoms draws (seeds 12, 13, ...)."""
    values = {k: {phi: [m] for phi, (m, _) in medians(first, k).items()} for k in KINDS}
    for seed in range(12, 12 + draws):
        rows, _ = slab_rows(randoms_null(built, seed), built, slabs)
        for k in values:
            for phi, (m, _) in medians(rows, k).items():
                values[k][phi].append(m)
    print(f"\nNull's median ratio over {draws + 1} randoms draws (mean +- std):\n")
    print("| phi | void | structure |\n| --- | --- | --- |")
    for phi in values["void_ratio"]:
        v, s = values["void_ratio"][phi], values["structure_ratio"][phi]
        print(
            f"| {phi:g} | {np.mean(v):.3f} +- {np.std(v, ddof=1):.3f} "
            f"| {np.mean(s):.3f} +- {np.std(s, ddof=1):.3f} |"
        )


KINDS = ("void_ratio", "structure_ratio")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dir", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--density", type=float, default=1e-3)
    parser.add_argument("--only", nargs="*", choices=sorted(CATALOGUES), default=None)
    parser.add_argument("--null-draws", type=int, default=0)
    parser.add_argument("--nside", type=int, default=None)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.only or CATALOGUES:
        measure(name, args.dir, args.out, args.density, args.null_draws, args.nside)


if __name__ == "__main__":
    main()
