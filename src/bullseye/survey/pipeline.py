"""``bullseye.survey.run`` (:func:`run`, re-exported by the package): a redshift catalogue's
path statistics in its own run directory (docs/survey.md, "Run directory"); ``bullseye
survey`` is a thin layer over it.

The run directory holds what the study's does for a box: the statistics, the figures and
``report.html``, and ``manifest.json`` (the parameters, the inputs' sha256, the catalogue's
counts, every output, the versions). It is resumable: the statistics are written atomically,
then a ``slab_statistics.csv.done`` record of their key (the sha256 of the parameters that
determine them and of the input files); a rerun whose key matches reads them back instead of
measuring again, and the report likewise. Outputs of an earlier run that this run does not
make (the figures of a run with a report, rerun without) are removed, so that no old figure
sits beside new tables.

The choices a catalogue needs and their rules (each recorded in the manifest):

- footprint: :func:`bullseye.survey.footprint.catalog_footprint` (the RA range less the
  largest gap on the circle, the Dec extremes, a HEALPix coverage map of the galaxies), or
  a HEALPix map file, or explicit bounds;
- depth: where the galaxies' dN/dr, inside the footprint and beyond the near edge, falls below
  :data:`~bullseye.survey.catalog.DEPTH_FRACTION` of its peak
  (:func:`bullseye.survey.catalog.selection_depth`), or a stated quantile of their distances
  (``depth_quantile``), so that outliers (a redshift blunder, a background quasar) do not set
  it; the galaxies beyond are counted and named in the summary;
- rows every real catalogue has (blank or non-finite cells, z <= 0) are dropped and counted
  (:func:`bullseye.survey.catalog.catalog_from_table`), or refused with ``strict``;
- Omega_m: given, else the catalogue's own provenance (a bullseye mock records it), else
  :data:`DEFAULT_OMEGA_M`, and the summary says which.
"""

import contextlib
import hashlib
import json
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from .._version import __version__
from .catalog import DEPTH_FRACTION
from .footprint import (
    Footprint,
    catalog_footprint,
    ra_range_from_gap,
    read_healpix_footprint,
    write_healpix_footprint,
)
from .statistics import SLAB_LEFT_OUT_REASONS, place_slabs

#: Omega_m of the flat background when neither the caller nor the catalogue gives one.
DEFAULT_OMEGA_M = 0.3

#: A depth by quantile (``depth_quantile``) takes the distance of the galaxy at it (numpy's
#: "lower" method). 0.999 leaves out 1 in 1000, which for 25,000 galaxies is 25; a catalogue
#: with more outliers than that (the SDSS strip of docs/survey.md has 0.2% at z > 0.3) needs
#: a lower quantile, the default n(z) rule, or an explicit depth.
DEPTH_QUANTILE = 0.999


#: Every file a run may write, so that a rerun removes those it does not make again.
OUTPUT_NAMES = (
    "slab_statistics.csv",
    "null_slab_statistics.csv",
    "survey_ensemble.csv",
    "footprint.fits",
    "wedge.png",
    "wedge.pdf",
    "ratio_curves.png",
    "ratio_curves.pdf",
    "report.html",
)

#: Records of the resumable stages, beside their first output.
_RECORDS = ("slab_statistics.csv.done", "report.html.done")


def _positive(value, name):
    if value is not None and not (np.isfinite(value) and value > 0):
        raise BullseyeError(f"{name} must be a positive number, got {value:g}")


def check_options(options):
    """Refuse contradictory or impossible options before any file is read (one line each).

    ``options`` is the dict of :func:`run`'s keywords; returns it with ``redshift`` resolved
    (``"Z"`` unless ``cz`` is given)."""
    if options["redshift"] is not None and options["cz"] is not None:
        raise BullseyeError(
            "give a redshift column (--z-col) or a cz column (--cz-col), not both "
            f"({options['redshift']!r} and {options['cz']!r})"
        )
    options = dict(
        options, redshift=options["redshift"] or ("Z" if options["cz"] is None else None)
    )
    _positive(options["smoothing"], "the smoothing (--smoothing, Gaussian sigma in Mpc/h)")
    _positive(options["max_distance"], "the depth (--max-distance, Mpc/h)")
    _positive(options["omega_m"], "Omega_m")
    near, far = options["min_distance"], options["max_distance"]
    if not (np.isfinite(near) and near >= 0):
        raise BullseyeError(f"min_distance (--min-distance) must be >= 0 Mpc/h, got {near:g}")
    if far is not None and not near < far:
        raise BullseyeError(
            f"min_distance (--min-distance) {near:g} must be less than max_distance "
            f"(--max-distance) {far:g} Mpc/h"
        )
    if not 0 < options["depth_fraction"] < 1:
        raise BullseyeError(
            f"the depth's fraction of the n(z) peak (--depth-fraction) must be in (0, 1), got "
            f"{options['depth_fraction']}"
        )
    if options["depth_quantile"] is not None and not 0 < options["depth_quantile"] <= 1:
        raise BullseyeError(
            f"the depth quantile (--depth-quantile) must be in (0, 1], got "
            f"{options['depth_quantile']}"
        )
    for key in ("ra_range", "dec_range"):
        if options[key] is not None and len(options[key]) != 2:
            raise BullseyeError(f"{key} is two numbers (deg), got {options[key]}")
    return options


def file_sha256(path, chunk=1 << 24):
    """sha256 (hex) of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def _provenance(table):
    """The catalogue's bullseye PROVENANCE, or None for a catalogue not made here."""
    from .catalog import catalog_provenance

    try:
        return catalog_provenance(table)
    except (BullseyeError, json.JSONDecodeError):
        return None


def _omega_m(given, provenance):
    """(Omega_m, where it came from): given, else the catalogue's provenance, else default."""
    recorded = None if provenance is None else provenance.get("omega_m")
    if given is not None:
        if recorded is not None and not np.isclose(float(recorded), given):
            return float(given), f"given (the catalogue's provenance says {float(recorded):g})"
        return float(given), "given"
    if recorded is not None:
        return float(recorded), "the catalogue's provenance"
    return DEFAULT_OMEGA_M, "the default (not given, and the catalogue records none)"


def _read(path, options, omega_m, table=None):
    """(catalogue of the run's columns in its background, its table); rows dropped counted."""
    from .catalog import catalog_from_table, read_table

    table = read_table(path) if table is None else table
    columns = {k: options[k] for k in ("ra", "dec", "redshift", "cz", "weight")}
    return catalog_from_table(
        table, **columns, omega_m=omega_m, source=str(path), strict=options["strict"]
    ), table


def _footprint(options, catalog):
    """The footprint: a HEALPix map file, explicit bounds, or the catalogue's own rule."""
    rule = options["footprint"]
    ra, dec = options["ra_range"], options["dec_range"]
    if isinstance(rule, Footprint):
        return rule, "given"
    if rule not in ("coverage", "bounds"):
        if not Path(rule).is_file():
            raise BullseyeError(f"footprint {rule}: no such file (and not coverage or bounds)")
        mapped = read_healpix_footprint(rule)
        inside = mapped.contains(catalog.ra, catalog.dec)
        if not inside.any():
            raise BullseyeError(f"empty footprint: no galaxy of the catalogue is inside {rule}")
        # the slabs go where the data are: the bounds of the galaxies inside the map
        data = catalog_footprint(catalog.ra[inside], catalog.dec[inside], "bounds")
        ra = ra or (data.ra_min, data.ra_max)
        dec = dec or (data.dec_min, data.dec_max)
        return Footprint.from_healpix(mapped.healpix_mask, False, ra, dec), f"HEALPix map {rule}"
    if ra is None and dec is None:
        return catalog_footprint(catalog.ra, catalog.dec, rule), f"the catalogue's {rule}"
    ra = ra or ra_range_from_gap(catalog.ra)
    dec = dec or (float(catalog.dec.min()), float(np.nextafter(catalog.dec.max(), 91)))
    return Footprint.from_bounds(*ra, *dec), "given bounds"


def _depth(catalog, footprint, options):
    """(depth in Mpc/h, its rule, galaxy counts): given, a quantile's, or the n(z) rule's."""
    from .catalog import selection_depth

    inside = footprint.contains(catalog.ra, catalog.dec)
    if not inside.any():
        raise BullseyeError("empty footprint: no galaxy of the catalogue lies inside it")
    distance = catalog.distance[inside]
    beyond_near = distance >= options["min_distance"]
    if not beyond_near.any():
        raise BullseyeError(f"no galaxy beyond min_distance {options['min_distance']:g} Mpc/h")
    far, rule = options["max_distance"], "given"
    if far is None and options["depth_quantile"] is not None:
        # "lower": a galaxy's own distance, never one interpolated towards an outlier
        q = options["depth_quantile"]
        far = float(np.quantile(distance[beyond_near], q, method="lower"))
        rule = f"the {q:g} quantile of the distances in the footprint"
    elif far is None:
        far = selection_depth(distance[beyond_near], options["depth_fraction"])
        rule = f"dN/dr in the footprint below {options['depth_fraction']:g} of its peak"
    if not far > options["min_distance"]:
        raise BullseyeError(f"the depth {far:g} Mpc/h is not beyond the near edge")
    counts = {
        "read": catalog.n_galaxies + sum(catalog.dropped.values()),
        "dropped": dict(catalog.dropped),
        "outside_footprint": int(np.count_nonzero(~inside)),
        "nearer_than_min_distance": int(np.count_nonzero(~beyond_near)),
        "beyond_depth": int(np.count_nonzero(beyond_near & (distance > far))),
        "used": int(np.count_nonzero(beyond_near & (distance <= far))),
    }
    return far, rule, counts


def _inputs(options):
    """Everything read: catalogues, Omega_m, footprint, depth; and the inputs' hashes."""
    from .catalog import read_table

    table = read_table(options["catalog"])
    provenance = _provenance(table)
    omega_m, omega_m_source = _omega_m(options["omega_m"], provenance)
    catalog, _ = _read(options["catalog"], options, omega_m, table)
    footprint, footprint_rule = _footprint(options, catalog)
    depth, depth_rule, counts = _depth(catalog, footprint, options)
    null = null_provenance = randoms = None
    if options["null"] is not None:
        null, table = _read(options["null"], options, omega_m)
        null_provenance = _provenance(table)
    if options["randoms"] is not None:
        randoms = _read(options["randoms"], options, omega_m)[0].position
    files = {k: options[k] for k in ("catalog", "null", "randoms") if options[k] is not None}
    if footprint_rule.startswith("HEALPix map"):
        files["footprint"] = options["footprint"]
    slabs, left_out = place_slabs(
        catalog,
        footprint,
        depth,
        options["min_distance"],
        smoothing_length=options["smoothing"],
        randoms=randoms,
        null=null,
    )
    return {
        "catalog": catalog,
        "slabs": slabs,
        "slabs_left_out": left_out,
        "provenance": provenance,
        "omega_m": {"value": omega_m, "source": omega_m_source},
        "footprint": footprint,
        "footprint_rule": footprint_rule,
        "depth": {"max_distance_mpch": depth, "rule": depth_rule},
        "counts": counts,
        "null": null,
        "null_space": "real" if (null_provenance or {}).get("space") == "real" else "null",
        "randoms": randoms,
        "files": {k: {"path": str(p), "sha256": file_sha256(p)} for k, p in files.items()},
    }


def _key(options, inputs):
    """sha256 of what determines the statistics: the parameters and the input files' bytes."""
    what = {k: v for k, v in options.items() if k not in ("report", "wedge_slab", "command")}
    if not isinstance(what["footprint"], str):
        what["footprint"] = "given"
    what.update(
        files={k: v["sha256"] for k, v in inputs["files"].items()},
        omega_m=inputs["omega_m"]["value"],
        footprint=inputs["footprint"].attributes(),
        mask=_mask_hash(inputs["footprint"]),
        depth=inputs["depth"]["max_distance_mpch"],
    )
    text = json.dumps(what, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def _mask_hash(footprint):
    mask = footprint.healpix_mask
    return None if mask is None else hashlib.sha256(np.packbits(mask).tobytes()).hexdigest()


def _record_matches(out, name, key):
    try:
        return json.loads((out / name).read_text()).get("key") == key
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return False


def _write_record(out, name, key):
    with atomic_path(out / name) as tmp:
        Path(tmp).write_text(json.dumps({"key": key}))


def _value(text):
    """A CSV cell back as the number (or bool) it was written from."""
    if text in ("True", "False"):
        return text == "True"
    try:
        number = float(text)
    except ValueError:
        return text
    return int(number) if text.lstrip("-").isdigit() else number


def read_rows(path):
    """Rows of a ``slab_statistics.csv`` as dicts of numbers."""
    import csv

    with open(path, newline="") as f:
        return [{k: _value(v) for k, v in row.items()} for row in csv.DictReader(f)]


def _statistics(out, key, inputs, options):
    """(rows, null rows, resumed): measured, or read back when their record matches."""
    from .figures import write_csv
    from .statistics import double_ratio, survey_statistics

    paths = [out / "slab_statistics.csv"] + (
        [out / "null_slab_statistics.csv"] * bool(inputs["null"])
    )
    if _record_matches(out, _RECORDS[0], key) and all(p.exists() for p in paths):
        rows = read_rows(paths[0])
        return rows, (read_rows(paths[1]) if len(paths) > 1 else None), True
    measure = dict(
        max_distance=inputs["depth"]["max_distance_mpch"],
        min_distance=options["min_distance"],
        smoothing_length=options["smoothing"],
        slabs=inputs["slabs"],
    )
    rows = survey_statistics(inputs["catalog"], inputs["footprint"], inputs["randoms"], **measure)
    real = None
    if inputs["null"] is not None:
        real = survey_statistics(inputs["null"], inputs["footprint"], inputs["randoms"], **measure)
        for kind in ("void", "structure"):
            for row, value in zip(rows, double_ratio(rows, real, kind), strict=True):
                row[f"{kind}_double_ratio"] = float(value)
    out.mkdir(exist_ok=True)  # only now: a failed measurement writes nothing
    with contextlib.suppress(FileNotFoundError):
        (out / _RECORDS[0]).unlink()
    write_csv(paths[0], rows)
    if real is not None:
        write_csv(paths[1], real)
    _write_record(out, _RECORDS[0], key)
    return rows, real, False


def _write_footprint(out, footprint):
    """The footprint's HEALPix map as ``footprint.fits`` (reusable as ``--footprint``: it
    carries its bounds, so it reads back as the same footprint)."""
    return write_healpix_footprint(out / "footprint.fits", footprint)


def _report(out, key, inputs, options, rows, real, ensemble, record):
    """The figures and ``report.html`` (skipped when their record matches); their names."""
    from .report import make_survey_figures, write_survey_report

    names = ["wedge.png", "wedge.pdf", "ratio_curves.png", "ratio_curves.pdf", "report.html"]
    key = f"{key} wedge_slab={options['wedge_slab']}"  # the slab drawn is the report's alone
    if _record_matches(out, _RECORDS[1], key) and all((out / n).exists() for n in names):
        return names
    figures = make_survey_figures(
        out,
        inputs["catalog"],
        inputs["footprint"],
        rows,
        inputs["null"],
        real,
        inputs["randoms"],
        inputs["depth"]["max_distance_mpch"],
        options["wedge_slab"],
        min_distance=options["min_distance"],
        null_space=inputs["null_space"],
        slabs=inputs["slabs"],
    )
    provenance = {
        **record,
        "catalogue provenance": inputs["provenance"] or "none (not a bullseye mock)",
    }
    write_survey_report(
        out / "report.html",
        provenance,
        figures,
        rows,
        real,
        ensemble,
        null_space=inputs["null_space"],
    )
    _write_record(out, _RECORDS[1], key)
    return names


def _remove_stale(out, made):
    """Remove the outputs (and records) of an earlier run that this run did not make."""
    for name in OUTPUT_NAMES:
        if name not in made:
            for stale in (out / name, out / f"{name}.done"):
                with contextlib.suppress(FileNotFoundError):
                    stale.unlink()


def _versions():
    versions = {"bullseye": __version__}
    for name in ("numpy", "scipy", "astropy", "healpy", "matplotlib"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def _check_wedge_slab(options, inputs):
    """Refuse a wedge slab that the footprint's slabs do not have, before any measuring."""
    if options["wedge_slab"] is None or not options["report"]:
        return
    count = len(inputs["slabs"])
    if not 0 <= options["wedge_slab"] < count:
        raise BullseyeError(
            f"wedge_slab (--wedge-slab) {options['wedge_slab']} is not a slab (0 to {count - 1})"
        )


def _prepare(out_dir):
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise BullseyeError(f"{out} exists and is not a directory")
    if not out.parent.is_dir():
        raise BullseyeError(f"cannot write {out}: directory {out.parent} does not exist")
    return out


def run(
    catalog,
    out_dir,
    *,
    ra="RA",
    dec="DEC",
    redshift=None,
    cz=None,
    weight=None,
    omega_m=None,
    footprint="coverage",
    ra_range=None,
    dec_range=None,
    max_distance=None,
    depth_fraction=DEPTH_FRACTION,
    depth_quantile=None,
    min_distance=0.0,
    smoothing=None,
    randoms=None,
    null=None,
    strict=False,
    report=True,
    wedge_slab=None,
    command=None,
):
    """Measure a redshift catalogue's path statistics into a resumable run directory.

    Parameters
    ----------
    catalog : path
        FITS, ECSV or CSV catalogue: RA and Dec (deg) and a redshift or cz (km/s) column.
    out_dir : path
        The run directory (made if missing; its parent must exist).
    ra, dec, redshift, cz, weight : str
        Column names: RA and Dec in deg, the redshift (default ``"Z"``) or instead cz in km/s
        (not both), an optional per-galaxy weight.
    omega_m : float, optional
        Flat background; default the catalogue's provenance, else :data:`DEFAULT_OMEGA_M`.
    footprint : {"coverage", "bounds"}, path or Footprint
        The catalogue's own rule (module docstring), a HEALPix map file (pixels > 0 inside).
    ra_range, dec_range : (float, float), optional
        Explicit bounds, deg (``ra_range[0] > ra_range[1]`` wraps through RA = 0); they replace
        the catalogue's rule, or bound a map file's pixels.
    max_distance : float, optional
        Depth, comoving Mpc/h; default where dN/dr falls below ``depth_fraction`` of its peak.
    depth_fraction, depth_quantile : float, optional
        That fraction, in (0, 1); or instead the depth at this quantile of the distances, in
        (0, 1] (1 is the farthest galaxy).
    min_distance, smoothing : float
        Near edge, comoving Mpc/h; Gaussian sigma, Mpc/h (default the shot-noise floor).
    randoms, null : path, optional
        Randoms of the same columns (for the selection), and a null catalogue of the same
        footprint (a real-space mock: the double ratio; any other null is labelled "null").
    strict : bool
        Refuse rows otherwise dropped (blank or non-finite cells, z <= 0).
    report : bool
        Also the figures and ``report.html``.
    wedge_slab : int, optional
        The slab the wedge figure draws (default the middle one).
    command : dict, optional
        The command line that asked for the run (shown in the report).

    Returns
    -------
    dict
        The manifest (also ``out_dir/manifest.json``): ``parameters``, ``key``, ``inputs``
        (paths and sha256), ``omega_m`` (value and source), ``footprint``, ``depth``,
        ``galaxies`` (read, dropped by reason, outside the footprint, nearer than the near
        edge, beyond the depth, used), ``slabs``, ``outputs``, ``resumed``, ``versions``,
        ``wall_seconds``.
    """
    started = time.perf_counter()
    options = _options({k: v for k, v in locals().items() if k not in ("started", "out_dir")})
    out = _prepare(out_dir)
    inputs = _inputs(options)
    _check_wedge_slab(options, inputs)
    key = _key(options, inputs)
    rows, real, resumed = _statistics(out, key, inputs, options)
    return _finish(out, key, options, inputs, rows, real, resumed, started)


def _options(options):
    """:func:`run`'s keywords checked, and its paths as text (the manifest and key are JSON)."""
    from .footprint import Footprint

    options = check_options(options)
    for name in ("catalog", "null", "randoms"):
        options[name] = None if options[name] is None else str(options[name])
    if not isinstance(options["footprint"], Footprint):
        options["footprint"] = str(options["footprint"])
    return options


def _finish(out, key, options, inputs, rows, real, resumed, started):
    """The ensemble table, footprint map, figures, report and manifest of a run."""
    from .ensemble import survey_ensemble
    from .figures import write_csv

    label = [{**r, "realization": 0} for r in rows]
    null_label = None if real is None else [{**r, "realization": 0} for r in real]
    ensemble = survey_ensemble(label, null_label)
    write_csv(out / "survey_ensemble.csv", ensemble)
    made = ["slab_statistics.csv", "survey_ensemble.csv"] + ["null_slab_statistics.csv"] * bool(
        real
    )
    if inputs["footprint"].healpix_mask is not None:
        made.append(_write_footprint(out, inputs["footprint"]).name)
    record = _manifest(key, options, inputs, rows, resumed)
    if options["report"]:
        made += _report(out, key, inputs, options, rows, real, ensemble, record)
    _remove_stale(out, made)
    record.update(outputs=sorted(made), wall_seconds=round(time.perf_counter() - started, 2))
    with atomic_path(out / "manifest.json") as tmp:
        Path(tmp).write_text(json.dumps(record, indent=1, sort_keys=True, default=str))
    return record


def _manifest(key, options, inputs, rows, resumed):
    """The run's record, less its outputs and wall time."""
    parameters = {k: v for k, v in options.items() if k != "command"}
    if not isinstance(parameters["footprint"], str):
        parameters["footprint"] = "given"
    return {
        "bullseye_version": __version__,
        "command": options["command"],
        "parameters": parameters,
        "key": key,
        "inputs": inputs["files"],
        "omega_m": inputs["omega_m"],
        "footprint": {"rule": inputs["footprint_rule"], **inputs["footprint"].attributes()},
        "depth": dict(inputs["depth"], min_distance_mpch=options["min_distance"]),
        "galaxies": inputs["counts"],
        "null": None if inputs["null"] is None else inputs["null_space"],
        "slabs": len({r["slab"] for r in rows}),
        "slabs_left_out_tilts_deg": [s["tilt_deg"] for s in inputs["slabs_left_out"]],
        "slabs_left_out": inputs["slabs_left_out"],
        "median_void_ratio_phi_0.1": _median_at(rows, "void_ratio", 0.1),
        "resumed": bool(resumed),
        "versions": _versions(),
    }


def _median_at(rows, column, phi):
    """Median over slabs of a column at one filling factor (NaN where no slab has a value)."""
    values = [float(r[column]) for r in rows if float(r["filling_factor"]) == phi]
    values = [v for v in values if np.isfinite(v)]
    return float(np.median(values)) if values else float("nan")


def summary(manifest, out_dir):
    """The lines a command prints after a run: what was measured, what was left out and why,
    and where Omega_m came from."""
    from .catalog import DROP_REASONS

    galaxies, depth = manifest["galaxies"], manifest["depth"]
    lines = [
        f"{Path(out_dir) / 'slab_statistics.csv'}: {manifest['slabs']} slabs, "
        f"{galaxies['used']} galaxies in the footprint and distance range "
        f"({galaxies['read']} rows read); median void ratio at phi = 0.1: "
        f"{manifest['median_void_ratio_phi_0.1']:.4g}"
        + ("; statistics resumed" if manifest["resumed"] else "")
    ]
    left_out = manifest.get("slabs_left_out", [])
    for reason, text in SLAB_LEFT_OUT_REASONS.items():
        tilts = [s["tilt_deg"] for s in left_out if s["reason"] == reason]
        if tilts:
            listed = ", ".join(f"{t:.3g}" for t in tilts)
            lines.append(f"left out {len(tilts)} slabs with {text} (tilts {listed} deg)")
    for reason, count in galaxies["dropped"].items():
        lines.append(f"dropped {count} rows with {DROP_REASONS[reason]}")
    lines.append(
        f"footprint: {manifest['footprint']['rule']}; {galaxies['outside_footprint']} galaxies "
        "outside it"
    )
    lines.append(
        f"depth {depth['max_distance_mpch']:.4g} Mpc/h ({depth['rule']}); "
        f"{galaxies['beyond_depth']} galaxies beyond it left out"
    )
    omega = manifest["omega_m"]
    lines.append(f"Omega_m = {omega['value']:g} from {omega['source']}")
    return lines
