"""Wall time of issue 15's two budgets: a mock from a 256^3 snapshot (under 15 s) and a
25,000-galaxy strip from catalogue to statistics (under 30 s on 2 cores).

Usage::

    nice -n 19 python benchmarks/survey_speed.py [--catalog CAT.ecsv --z-col Z] [--repeat 1]

The snapshot is synthetic (positions uniform in the paper's 341.333 Mpc/h box, velocities
Gaussian of 300 km/s per axis, 256^3 particles, Omega_m = 0.3 flat), written to a temporary
HDF5 file so that the read is timed too. Mocks at the L* density 0.037 (h/Mpc)^3: a full sky
to half the box, and a 75 x 10 deg strip to 300 Mpc/h. The strip: the catalogue given
(``--catalog``, e.g. the SDSS DR7 strip of docs/survey.md, "Real catalogues"), otherwise a
75 x 10 deg mock
strip thinned to 25,000 galaxies and written as ECSV; timed from the file read
(:func:`bullseye.survey.catalog.read_catalog`) to the per-slab statistics
(:func:`bullseye.survey.statistics.survey_statistics`, selection from the catalogue's own
n(z)). Prints a table of best-of-``--repeat`` wall times in seconds; numba kernels are
compiled by a warm-up call first.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from bullseye.sim.snapshot import Snapshot
from bullseye.snapshots.format import read_snapshot, write_snapshot
from bullseye.survey.catalog import read_catalog, write_catalog
from bullseye.survey.footprint import Footprint
from bullseye.survey.mock import mock_catalog
from bullseye.survey.statistics import survey_statistics

BOX = 341.333
STRIP = Footprint.from_bounds(150, 225, -5, 5)


def best_of(repeat, function):
    """Shortest wall time (s) of ``repeat`` calls of ``function`` and its last result."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return min(times), result


def synthetic_snapshot(n_side=256, seed=0):
    """Uniform positions (Mpc/h) and Gaussian 300 km/s velocities, n_side^3 particles."""
    rng = np.random.default_rng(seed)
    n = n_side**3
    return Snapshot(
        box_size=BOX,
        scale_factor=1.0,
        omega_m=0.3,
        omega_lambda=0.7,
        h=0.7,
        position=rng.uniform(0, BOX, (n, 3)).astype(np.float32),
        velocity=rng.normal(0, 300.0, (n, 3)).astype(np.float32),
        id=np.arange(n, dtype=np.uint64),
        source="synthetic",
    )


def strip_catalog(snapshot, directory, n_galaxies=25_000):
    """A 75 x 10 deg mock strip to 300 Mpc/h thinned to ``n_galaxies``, as ECSV."""
    table = mock_catalog(snapshot, max_distance=300.0, footprint=STRIP, seed=3)
    keep = np.sort(np.random.default_rng(4).permutation(len(table))[:n_galaxies])
    path = Path(directory) / "strip.ecsv"
    write_catalog(path, table[keep])
    return path


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--catalog", type=Path, default=None, help="strip catalogue to time")
    parser.add_argument("--z-col", default="Z", help="its redshift column")
    parser.add_argument("--ra-range", type=float, nargs=2, default=None)
    parser.add_argument("--dec-range", type=float, nargs=2, default=None)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "snap.h5"
        write_snapshot(path, synthetic_snapshot())
        snapshot = read_snapshot(path)
        mock_catalog(snapshot, max_distance=50.0, seed=0)  # compile the numba kernels
        for label, options in [
            ("full sky, 170.7 Mpc/h", dict(max_distance=BOX / 2)),
            ("75 x 10 deg strip, 300 Mpc/h", dict(max_distance=300.0, footprint=STRIP)),
        ]:
            seconds, table = best_of(
                args.repeat, lambda o=options: mock_catalog(read_snapshot(path), seed=1, **o)
            )
            rows.append((f"mock 256^3 (HDF5 read + mock): {label}", len(table), seconds))
        catalog_path = args.catalog or strip_catalog(snapshot, tmp)
        footprint = (
            Footprint.from_bounds(*args.ra_range, *args.dec_range)
            if args.ra_range and args.dec_range
            else (STRIP if args.catalog is None else None)
        )

        def strip_statistics():
            catalog = read_catalog(catalog_path, redshift=args.z_col)
            sky = footprint or Footprint.from_bounds(
                catalog.ra.min(), np.nextafter(catalog.ra.max(), 361), *_dec(catalog)
            )
            return catalog, survey_statistics(catalog, sky)

        strip_statistics()  # compile
        seconds, (catalog, statistics) = best_of(args.repeat, strip_statistics)
        slabs = len({r["slab"] for r in statistics})
        rows.append(
            (f"strip, catalogue to statistics ({slabs} slabs)", catalog.n_galaxies, seconds)
        )
    print("| step | galaxies | wall time (s) |\n| --- | --- | --- |")
    for label, n, seconds in rows:
        print(f"| {label} | {n:,} | {seconds:.2f} |")


def _dec(catalog):
    return float(catalog.dec.min()), float(catalog.dec.max())


if __name__ == "__main__":
    main()
