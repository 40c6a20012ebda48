"""The survey chain on real catalogues: Corrfunc's Mr19 northern-sky mock and an observed
SDSS DR7 strip (docs/survey.md, "Real catalogues" says where each comes from).

Usage::

    nice -n 19 python benchmarks/survey_real.py --corrfunc-dir DIR [--sdss SDSS.fits] --out OUT

DIR holds Corrfunc 2.5.3's ``Mr19_mock_northonly.rdcz.ff`` and
``Mr19_randoms_northonly.rdcz.ff`` (``corrfunc-2.5.3/mocks/tests/data`` of the PyPI sdist);
SDSS.fits is the ``sdss.fits`` of github.com/epsteina16/astro32termproject (columns ra, dec,
z). Each catalogue goes through ``bullseye survey`` (the CLI, in this process) and through
:func:`bullseye.survey.statistics.survey_statistics` with the near edge of the sample set,
and, as a null of the geometry alone, through the same slabs with randoms thinned to the
galaxies' number (no clustering, same footprint and selection): the double ratio galaxies
over randoms. There is no real-space null for a catalogue whose real-space positions are
unknown. Prints per catalogue the counts, the smoothing, the median ratios per filling factor
and the wall times, as Markdown.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from bullseye.cli import main as cli_main
from bullseye.survey.catalog import SurveyCatalog, catalog_randoms, read_catalog, write_catalog
from bullseye.survey.corrfunc_mock import write_corrfunc_ecsv
from bullseye.survey.footprint import Footprint
from bullseye.survey.sky import radec_from_cartesian
from bullseye.survey.statistics import double_ratio, survey_statistics

OMEGA_M = 0.3


def randoms_catalog(position, like, footprint, distance_range, seed):
    """As many randoms (observer-frame Mpc/h) inside the footprint and distance range as
    ``like`` has galaxies there, as a catalogue in its background: the same number, so that
    the null's shot-noise smoothing is the galaxies'."""
    ra, dec, r = radec_from_cartesian(np.asarray(position))
    inside = footprint.contains(ra, dec) & (r >= distance_range[0]) & (r <= distance_range[1])
    n = like.n_galaxies
    if np.count_nonzero(inside) < n:
        raise ValueError("fewer randoms than galaxies in the footprint")
    pick = np.random.default_rng(seed).permutation(np.flatnonzero(inside))[:n]
    return SurveyCatalog(
        ra[pick],
        dec[pick],
        np.zeros(n),
        r[pick],
        np.asarray(position)[pick],
        np.ones(n),
        like.omega_m,
        "randoms",
    )


def medians(rows, key):
    """Median of ``key`` over slabs per filling factor, and how many slabs have a value."""
    out = {}
    for phi in sorted({r["filling_factor"] for r in rows}):
        values = np.array([r[key] for r in rows if r["filling_factor"] == phi], dtype=float)
        out[phi] = (float(np.nanmedian(values)), int(np.count_nonzero(np.isfinite(values))))
    return out


def chain(name, catalog, footprint, randoms_position, min_distance, max_distance):
    """Statistics of the galaxies and of the randoms null in the same slabs; prints a table."""
    inside = footprint.contains(catalog.ra, catalog.dec)
    inside &= (catalog.distance >= min_distance) & (catalog.distance <= max_distance)
    catalog = catalog.select(inside)
    options = dict(max_distance=max_distance, min_distance=min_distance)
    start = time.perf_counter()
    rows = survey_statistics(catalog, footprint, randoms_position, **options)
    seconds = time.perf_counter() - start
    null = randoms_catalog(
        randoms_position, catalog, footprint, (min_distance, max_distance), seed=11
    )
    null_rows = survey_statistics(null, footprint, randoms_position, **options)
    slabs = sorted({r["slab"] for r in rows})
    n_slab = [r["n_galaxies"] for r in rows if r["filling_factor"] == rows[0]["filling_factor"]]
    print(f"\n### {name}\n")
    print(
        f"{catalog.n_galaxies:,} galaxies in the footprint between {min_distance:.1f} and "
        f"{max_distance:.1f} Mpc/h; {len(slabs)} slabs, {min(n_slab)} to {max(n_slab)} "
        f"galaxies each; smoothing sigma {rows[0]['smoothing_mpch']:.2f} to "
        f"{max(r['smoothing_mpch'] for r in rows):.2f} Mpc/h; catalogue to statistics "
        f"{seconds:.1f} s.\n"
    )
    for kind in ("void", "structure"):
        for row, value in zip(rows, double_ratio(rows, null_rows, kind), strict=True):
            row[f"{kind}_double_ratio"] = float(value)
    columns = ["void_ratio", "structure_ratio", "void_double_ratio", "structure_double_ratio"]
    table = {c: medians(rows, c) for c in columns}
    null_table = {c: medians(null_rows, c) for c in ("void_ratio", "structure_ratio")}
    print(
        "| phi | void ratio | structure ratio | randoms void | randoms structure "
        "| void double | structure double |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for phi in table["void_ratio"]:
        cells = [table["void_ratio"][phi], table["structure_ratio"][phi]]
        cells += [null_table["void_ratio"][phi], null_table["structure_ratio"][phi]]
        cells += [table["void_double_ratio"][phi], table["structure_double_ratio"][phi]]
        print(f"| {phi:g} | " + " | ".join(f"{m:.3f} ({k})" for m, k in cells) + " |")
    spread = null_spread(catalog, footprint, randoms_position, options, seeds=range(12, 21))
    print("\nMedian ratio of the randoms null over 10 draws (mean +- std):\n")
    print("| phi | void | structure |\n| --- | --- | --- |")
    first = {k: null_table[k] for k in ("void_ratio", "structure_ratio")}
    for phi in table["void_ratio"]:
        void = [first["void_ratio"][phi][0]] + spread["void_ratio"][phi]
        structure = [first["structure_ratio"][phi][0]] + spread["structure_ratio"][phi]
        print(
            f"| {phi:g} | {np.mean(void):.3f} +- {np.std(void, ddof=1):.3f} "
            f"| {np.mean(structure):.3f} +- {np.std(structure, ddof=1):.3f} |"
        )
    return rows


def null_spread(catalog, footprint, randoms_position, options, seeds):
    """Median ratios per filling factor of further randoms nulls, one per seed."""
    out = {"void_ratio": {}, "structure_ratio": {}}
    distance_range = (options["min_distance"], options["max_distance"])
    for seed in seeds:
        null = randoms_catalog(randoms_position, catalog, footprint, distance_range, seed)
        rows = survey_statistics(null, footprint, randoms_position, **options)
        for key, values in out.items():
            for phi, (median, _) in medians(rows, key).items():
                values.setdefault(phi, []).append(median)
    return out


def cli_run(catalog_path, out, extra):
    """``bullseye survey`` in this process; its wall time in seconds."""
    start = time.perf_counter()
    status = cli_main(["survey", str(catalog_path), "--out", str(out), *extra])
    return status, time.perf_counter() - start


def corrfunc(directory, out):
    mock = out / "corrfunc_mr19_mock.ecsv"
    randoms = out / "corrfunc_mr19_randoms.ecsv"
    write_corrfunc_ecsv(directory / "Mr19_mock_northonly.rdcz.ff", mock)
    write_corrfunc_ecsv(directory / "Mr19_randoms_northonly.rdcz.ff", randoms)
    bounds = ["--ra-range", "130", "220", "--dec-range", "0", "60"]
    status, seconds = cli_run(
        mock, out / "corrfunc_cli", ["--cz-col", "CZ", "--randoms", str(randoms), *bounds]
    )
    print(
        f"bullseye survey (Corrfunc mock, randoms, RA 130-220, Dec 0-60): exit {status}, "
        f"{seconds:.1f} s"
    )
    catalog = read_catalog(mock, cz="CZ", omega_m=OMEGA_M)
    random_position = read_catalog(randoms, cz="CZ", omega_m=OMEGA_M).position
    footprint = Footprint.from_bounds(130, 220, 0, 60)
    near, far = float(catalog.distance.min()), float(catalog.distance.max())
    chain("Corrfunc Mr19 mock", catalog, footprint, random_position, near, far)


def sdss(path, out, z_min=0.02, z_max=0.15):
    from astropy.table import Table

    table = Table.read(path)
    keep = (table["z"] > z_min) & (table["z"] < z_max)
    strip = out / "sdss_dr7_strip.ecsv"
    write_catalog(strip, table[keep]["ra", "dec", "z"])
    bounds = ["--ra-range", "145", "236", "--dec-range", "-2", "2"]
    status, seconds = cli_run(
        strip, out / "sdss_cli", ["--ra-col", "ra", "--dec-col", "dec", "--z-col", "z", *bounds]
    )
    print(
        f"bullseye survey (SDSS DR7 strip, {z_min} < z < {z_max}, own n(z)): exit {status}, "
        f"{seconds:.1f} s"
    )
    catalog = read_catalog(strip, ra="ra", dec="dec", redshift="z", omega_m=OMEGA_M)
    footprint = Footprint.from_bounds(145, 236, -2, 2)
    near, far = float(catalog.distance.min()), float(catalog.distance.max())
    randoms = catalog_randoms(catalog, footprint, factor=10, seed=5, max_distance=far)
    chain("SDSS DR7 strip", catalog, footprint, randoms, near, far)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--corrfunc-dir", type=Path, default=None)
    parser.add_argument("--sdss", type=Path, default=None)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if args.corrfunc_dir:
        corrfunc(args.corrfunc_dir, args.out)
    if args.sdss:
        sdss(args.sdss, args.out)


if __name__ == "__main__":
    main()
