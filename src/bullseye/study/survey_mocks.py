"""Mocks of one survey from the boxes of a design: a study keyed by the survey's geometry
(issue 27; docs/survey.md, "f sigma8 of a survey from mocks of its footprint").

A :class:`~.survey_geometry.SurveyGeometry` is what the mocks share with the data
(:mod:`.survey_geometry`); its :meth:`~.survey_geometry.SurveyGeometry.key` names the
study's directory (:func:`study_dir`), so that a second catalogue with the same geometry
finds the mocks made already, and a changed footprint makes new ones.

Each mock is one task (:class:`MockTask`): a box of the design (or of its held-out set),
HOD parameters drawn from the design's flat prior (:data:`bullseye.inference.design.HOD_PRIOR`
is the inference stage's; the prior is passed in, so this module imports nothing from it),
an observer uniform in the box and the seeds of the HOD draw and the thinning, all from one
``numpy.random.default_rng([seed, box, draw])``. The tasks are written to ``plan.json``
before any mock is made (the declaration of the draws). Per task:

1. the box's FoF halos (the run's ``halos/`` file, or found once and cached in the study);
2. HOD galaxies (``hod_scaled``) at 1.05 times the largest target density in the box's own
   background, so that thinning can reach the target everywhere;
3. the mock (:func:`bullseye.survey.mocks.survey_mock`): the footprint, the target carried
   into the box's background (the same shells in redshift, their densities scaled by the
   shells' fiducial over box volume, so each shell holds the same galaxies), the observer,
   velocities rescaled to z_eff (:func:`~bullseye.survey.mocks.velocity_scaling`, an
   approximation: docs/survey.md); the box is replicated as the depth needs and the mock
   records its ``replicas`` and ``repeated_galaxies``;
4. the catalogue saved (``mocks/<task>.fits``: RA, DEC, Z, Z_COS and the provenance) so
   statistics can be recomputed without remaking it;
5. its redshifts read in the fiducial background, as the data's are, and the summary
   measured in the data's slabs (:func:`survey_summary`);
6. b_eff = P_tm / P_mm of the box's galaxies (:func:`bullseye.fields.bias.cross_bias`).

The row (``rows/<task>.json``) is written atomically, then a ``.done`` marker: a rerun skips
every task whose marker matches the study key, so it does nothing once all are made.
"""

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from .._version import __version__
from ..fields.bias import cross_bias
from ..fields.mesh import density_contrast
from ..snapshots.format import read_snapshot
from ..survey import mocks
from ..survey.catalog import catalog_from_table, read_table, write_catalog
from ..survey.multipoles import survey_multipoles
from ..survey.sky import DistanceRedshift
from ..survey.statistics import survey_statistics
from ..tracers.halos import find_halos, read_halos, write_halos
from . import config as study_config
from .survey_geometry import FILLING_FACTORS

#: The box's galaxies are drawn this much denser than the target's peak (thinning needs
#: n_box >= n_target everywhere).
DENSITY_MARGIN = 1.05
#: The halos a design's ``halos/`` files hold (``hod_scaled``'s defaults).
LINKING_LENGTH = 0.2
MIN_MEMBERS = 20
#: The k bands of the P0, P2 summary, h/Mpc (the box design's two bands 0-0.1 and 0.1-0.2,
#: split: below 0.02 a 300 Mpc/h deep survey has few modes).
K_EDGES = (0.02, 0.06, 0.1, 0.15, 0.2)
#: Randoms of the multipoles per galaxy of the target, and their seed (one set for the
#: data and every mock, so that their P_l share the window exactly).
RANDOMS_PER_GALAXY = 10
RANDOMS_SEED = 27
#: Mocks of each box by default (two observers and HOD draws: the box effect is estimated
#: within boxes).
MOCKS_PER_BOX = 2
#: The columns a saved mock keeps (the others follow from them).
SAVED_COLUMNS = ("RA", "DEC", "Z", "Z_COS")


def summary_names(filling_factors=FILLING_FACTORS):
    """Names of the Bull's Eye summary components, in the calibration's naming."""
    return tuple(
        f"{kind}_ratio_phi{phi:g}" for kind in ("void", "structure") for phi in filling_factors
    )


def survey_summary(catalog, geometry):
    """The Bull's Eye summary of a catalogue in the geometry's slabs: per filling factor the
    median over slabs of the void and then the structure path ratio (radial / transverse,
    dimensionless), NaN where no slab has a value (:func:`summary_names`).

    ``catalog`` is a :class:`~bullseye.survey.catalog.SurveyCatalog` in the fiducial
    background."""
    rows = survey_statistics(
        catalog,
        geometry.footprint,
        max_distance=geometry.max_distance,
        min_distance=geometry.min_distance,
        slabs=list(geometry.slabs),
        smoothing_length=geometry.smoothing,
        filling_factors=geometry.filling_factors,
        percolation=False,
    )
    values = []
    for kind in ("void", "structure"):
        for phi in geometry.filling_factors:
            x = np.array(
                [float(r[f"{kind}_ratio"]) for r in rows if np.isclose(r["filling_factor"], phi)]
            )
            x = x[np.isfinite(x)]
            values.append(float(np.median(x)) if len(x) else float("nan"))
    return np.array(values), rows


def multipole_names(k_edges=K_EDGES):
    """Names of the P0, P2 summary components (their band in h/Mpc), the calibration's."""
    bands = [f"k{lo:g}_{hi:g}" for lo, hi in zip(k_edges[:-1], k_edges[1:], strict=True)]
    return tuple(f"p{ell}_{band}" for ell in (0, 2) for band in bands)


def geometry_randoms(geometry):
    """The randoms of the multipoles: :data:`RANDOMS_PER_GALAXY` times the target's galaxies,
    uniform in volume in the footprint and range (observer frame, Mpc/h), seed
    :data:`RANDOMS_SEED`."""
    n = int(round(RANDOMS_PER_GALAXY * geometry.number_density * geometry.volume))
    rng = np.random.default_rng(RANDOMS_SEED)
    return geometry.footprint.random_positions(
        n, geometry.max_distance, rng, min_distance=geometry.min_distance
    )


def multipole_summary(catalog, geometry, randoms):
    """P0 then P2 ((Mpc/h)^3, shot noise off) in the :data:`K_EDGES` bands of a catalogue in
    the geometry (:func:`bullseye.survey.multipoles.survey_multipoles`: FKP weights at the
    constant target n_g, the local line of sight, the mesh the randoms' bounding cube with
    5% margins, 128^3 cells: 4.8 Mpc/h for the SDSS sample)."""
    used = geometry.footprint.contains(catalog.ra, catalog.dec)
    used &= (catalog.distance >= geometry.min_distance) & (
        catalog.distance <= geometry.max_distance
    )
    lo, hi = randoms.min(axis=0), randoms.max(axis=0)
    side = 1.1 * float(np.max(hi - lo))
    measured = survey_multipoles(
        catalog.position[used],
        randoms,
        geometry.number_density,
        geometry.number_density,
        box_size=side,
        box_origin=0.5 * (lo + hi) - 0.5 * side,
        k_edges=np.asarray(K_EDGES),
    )
    return np.concatenate([measured.p0, measured.p2])


def add_multipoles(out_dir, geometry, tasks, progress=None):
    """P0, P2 of every saved mock of ``tasks`` that has none yet, from its saved catalogue
    (``rows/<task>.multipoles.json``, atomic, then a ``.done`` marker of the geometry key):
    statistics added without remaking a mock."""
    out = Path(out_dir)
    key = geometry.key()
    randoms = None
    for row in read_rows(out, tasks):
        if "failed" in row:
            continue
        path = out / "rows" / f"{row['task']['name']}.multipoles.json"
        if _marker_matches(Path(f"{path}.done"), key):
            continue
        randoms = geometry_randoms(geometry) if randoms is None else randoms
        start = time.perf_counter()
        values = multipole_summary(read_mock(out, row, geometry), geometry, randoms)
        record = {
            "names": list(multipole_names()),
            "units": "(Mpc/h)^3, shot noise subtracted",
            "values": [float(v) for v in values],
            "seconds": round(time.perf_counter() - start, 2),
        }
        _write_json(path, record)
        _write_json(Path(f"{path}.done"), {"key": key})
        if progress is not None:
            progress(f"{row['task']['name']}: P0, P2 ({record['seconds']} s)")


def box_target(target, omega_m, omega_m_box):
    """The target n(r) carried from the fiducial background (``omega_m``) into a box's
    (``omega_m_box``, flat): each shell's edges at the same redshifts, its density scaled by
    its fiducial over box volume, so it holds the same galaxies (edges Mpc/h, (h/Mpc)^3)."""
    edges, density = (np.asarray(a, dtype=np.float64) for a in target)
    z = DistanceRedshift(omega_m).redshift(edges)
    moved = DistanceRedshift(omega_m_box).distance(z)
    moved[edges == 0] = 0.0
    scale = np.diff(edges**3) / np.diff(moved**3)
    return moved, density * scale


@dataclass(frozen=True)
class MockTask:
    """One mock: a box, its HOD draw and observer, and their seeds.

    Attributes
    ----------
    name : str
        ``<box>_m<draw>``, the files' stem.
    box : str
        The box's model name in the design's config.
    box_index, draw : int
    omega_m, sigma8 : float
        The box's cosmology (a = 1; sigma8 of the linear mass in 8 Mpc/h spheres).
    hod : dict
        The ``hod_scaled`` parameters (offsets in dex, velocity biases in sigma_vir).
    observer : tuple of float
        Mpc/h, box coordinates.
    hod_seed, thinning_seed : int
    """

    name: str
    box: str
    box_index: int
    draw: int
    omega_m: float
    sigma8: float
    hod: dict = field(default_factory=dict)
    observer: tuple = ()
    hod_seed: int = 0
    thinning_seed: int = 0

    def record(self):
        return {
            "name": self.name,
            "box": self.box,
            "box_index": self.box_index,
            "draw": self.draw,
            "omega_m": self.omega_m,
            "sigma8": self.sigma8,
            "hod": dict(self.hod),
            "observer_mpch": list(self.observer),
            "hod_seed": self.hod_seed,
            "thinning_seed": self.thinning_seed,
        }


def plan_tasks(design_dir, hod_prior, n_mocks=None, seed=0, prefix=None):
    """``n_mocks`` tasks over the boxes of a design run, round robin (mock j from box
    j mod B, its draw j // B), each with its own draws from ``hod_prior`` ({name: (lo, hi)},
    flat) and an observer uniform in the box, from ``default_rng([seed, box, draw])``.

    Parameters
    ----------
    design_dir : path
        A finished design (or held-out) run: ``config.toml``, ``snapshots/``.
    hod_prior : dict
    n_mocks : int, optional
        Default :data:`MOCKS_PER_BOX` per box.
    seed : int
    prefix : str, optional
        Only the boxes whose names start with it (default: every simulated box, the models
        without tracers).
    """
    config = study_config.load(Path(design_dir) / "config.toml")
    boxes = [m for m in config.models if m.tracers is None and m.omega_m is not None]
    if prefix is not None:
        boxes = [m for m in boxes if m.name.startswith(prefix)]
    if not boxes:
        raise BullseyeError(f"{design_dir}: no simulated box in the design's config")
    n_mocks = MOCKS_PER_BOX * len(boxes) if n_mocks is None else int(n_mocks)
    if n_mocks < 1:
        raise BullseyeError(f"the number of mocks must be >= 1, got {n_mocks}")
    box_size = float(config.simulation.box_size)
    names = sorted(hod_prior)
    tasks = []
    for j in range(int(n_mocks)):
        b, draw = j % len(boxes), j // len(boxes)
        model = boxes[b]
        rng = np.random.default_rng([int(seed), b, draw])
        hod = {k: float(rng.uniform(*hod_prior[k])) for k in names}
        observer = tuple(float(v) for v in rng.uniform(0.0, box_size, 3))
        hod_seed, thinning_seed = (int(s) for s in rng.integers(0, 2**31, 2))
        tasks.append(
            MockTask(
                name=f"{model.name}_m{draw}",
                box=model.name,
                box_index=b,
                draw=draw,
                omega_m=float(model.omega_m),
                sigma8=float(model.sigma8),
                hod=hod,
                observer=observer,
                hod_seed=hod_seed,
                thinning_seed=thinning_seed,
            )
        )
    return tasks


def study_dir(root, geometry, role):
    """The study's directory: ``root/<first 16 hex of the geometry key>/<role>``."""
    return Path(root) / geometry.key()[:16] / role


def _write_json(path, value):
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(value, indent=1, sort_keys=True, default=str))


def _halos(design_dir, label, snapshot, cache_dir):
    """The box's FoF halos: the design's file, or found once and cached in the study."""
    name = f"{label}_linking_length{LINKING_LENGTH:g}_min_members{MIN_MEMBERS}_r0.h5"
    for path in (Path(design_dir) / "halos" / name, Path(cache_dir) / name):
        if path.exists() and Path(f"{path}.done").exists():
            return read_halos(path)
    halos = find_halos(snapshot, LINKING_LENGTH, MIN_MEMBERS)
    Path(cache_dir).mkdir(parents=True, exist_ok=True)
    path = Path(cache_dir) / name
    write_halos(path, halos)
    Path(f"{path}.done").write_text("{}")
    return halos


def make_mock(task, snapshot, halos, geometry, matter_mesh=None):
    """(mock table, galaxies, b_eff and its error) of one task (module docstring, 2-3, 6)."""
    target = box_target(geometry.target, geometry.omega_m, task.omega_m)
    near, far = (
        float(v)
        for v in box_target(
            ([geometry.min_distance, geometry.max_distance], [1.0]), geometry.omega_m, task.omega_m
        )[0]
    )
    density = DENSITY_MARGIN * float(np.max(target[1]))
    galaxies = mocks.hod_galaxies(snapshot, halos, density, seed=task.hod_seed, **task.hod)
    table = mocks.survey_mock(
        galaxies,
        geometry.footprint,
        target,
        task.observer,
        far,
        near,
        seed=task.thinning_seed,
        target_redshift=geometry.z_eff,
        source=task.box,
    )
    b_eff = (float("nan"), float("nan"))
    if matter_mesh is not None:
        n_mesh = matter_mesh.shape[0]
        tracer = density_contrast(galaxies.position, snapshot.box_size, n_mesh)
        b_eff = tuple(float(v) for v in cross_bias(matter_mesh, tracer, snapshot.box_size))
    return table, galaxies, b_eff


def mock_catalog(table, geometry):
    """A mock's table as the data are read: its redshifts in the fiducial background."""
    return catalog_from_table(table, omega_m=geometry.omega_m, source="mock")


def _saved(table):
    """The table with the columns a saved mock keeps and its provenance."""
    from astropy.table import Table

    out = Table({k: table[k] for k in SAVED_COLUMNS}, meta=dict(table.meta))
    return out


def run_mock_study(design_dir, geometry, tasks, out_dir, progress=None):
    """Make (or resume) the mocks of ``tasks`` and their summaries (module docstring).

    Parameters
    ----------
    design_dir : path
        The run whose ``snapshots/`` (and ``halos/``) hold the tasks' boxes.
    geometry : SurveyGeometry
    tasks : list of MockTask
        :func:`plan_tasks`; written to ``out_dir/plan.json`` before any mock (a rerun with
        another plan for the same directory is refused).
    out_dir : path
        The study directory (:func:`study_dir`).
    progress : callable, optional
        Called with a line per task made.

    Returns
    -------
    list of dict
        One row per task (:func:`read_rows`), those already done read back.
    """
    out = Path(out_dir)
    (out / "mocks").mkdir(parents=True, exist_ok=True)
    (out / "rows").mkdir(exist_ok=True)
    key = geometry.key()
    plan = {
        "bullseye_version": __version__,
        "geometry_key": key,
        "geometry": geometry.record(),
        "design_dir": str(design_dir),
        "tasks": [t.record() for t in tasks],
    }
    plan_path = out / "plan.json"
    if plan_path.exists():
        old = json.loads(plan_path.read_text())
        if old["geometry_key"] != key:
            raise BullseyeError(f"{out}: holds mocks of another geometry; use another directory")
        planned = {t["name"]: t for t in old["tasks"]}
        changed = [t.name for t in tasks if planned.get(t.name, t.record()) != t.record()]
        if changed:
            raise BullseyeError(
                f"{out}: its plan draws {changed[0]} otherwise (another seed or prior); use "
                "another directory"
            )
        # more mocks of the same seeds extend the plan; the ones declared stay declared
        names = {t.name for t in tasks}
        plan["tasks"] = [t for t in old["tasks"] if t["name"] not in names] + plan["tasks"]
        if len(plan["tasks"]) > len(old["tasks"]):
            _write_json(plan_path, plan)
    else:
        _write_json(plan_path, plan)
    by_box = {}
    for task in tasks:
        if not _done(out, task, key):
            by_box.setdefault(task.box, []).append(task)
    for box, todo in by_box.items():
        snapshot = read_snapshot(
            Path(design_dir) / "snapshots" / f"{box}_r0.h5", load_initial_conditions=False
        )
        halos = _halos(design_dir, box, snapshot, out / "halos")
        n_mesh = int(round(len(snapshot.position) ** (1 / 3)))
        matter = density_contrast(snapshot.position, snapshot.box_size, n_mesh)
        for task in todo:
            _one(out, task, snapshot, halos, geometry, matter, key, progress)
    return read_rows(out, tasks)


def _done(out, task, key):
    return _marker_matches(out / "rows" / f"{task.name}.json.done", key)


def _marker_matches(marker, key):
    try:
        return json.loads(marker.read_text()).get("key") == key
    except (FileNotFoundError, json.JSONDecodeError):
        return False


def _one(out, task, snapshot, halos, geometry, matter, key, progress):
    """Make one task's mock, save it, measure it, write its row and marker."""
    start = time.perf_counter()
    row = {"task": task.record(), "geometry_key": key}
    try:
        table, galaxies, b_eff = make_mock(task, snapshot, halos, geometry, matter)
        path = out / "mocks" / f"{task.name}.fits"
        write_catalog(path, _saved(table))
        values, _ = survey_summary(mock_catalog(table, geometry), geometry)
    except BullseyeError as exc:
        # a box too poor in halos for the target, a slab too poor in galaxies: recorded,
        # never made up
        row.update(failed=str(exc))
    else:
        provenance = json.loads(table.meta["PROVENANCE"])
        row.update(
            mock=str(path.relative_to(out)),
            n_galaxies=int(len(table)),
            number_density_box_h3_mpc3=galaxies.number_density,
            log_m_min=float(galaxies.provenance.get("log_m_min_used", float("nan"))),
            resolution_capped=bool(galaxies.provenance.get("resolution_capped", False)),
            replicas=provenance["replicas"],
            repeated_galaxies=provenance["repeated_galaxies"],
            velocity_factor=provenance["velocity_scaling"]["factor"],
            b_eff=b_eff[0],
            b_eff_error=b_eff[1],
            names=list(summary_names(geometry.filling_factors)),
            values=[float(v) for v in values],
        )
    row["seconds"] = round(time.perf_counter() - start, 2)
    _write_json(out / "rows" / f"{task.name}.json", row)
    _write_json(out / "rows" / f"{task.name}.json.done", {"key": key})
    if progress is not None:
        progress(f"{task.name}: {row.get('failed') or row['n_galaxies']} ({row['seconds']} s)")


def read_rows(out_dir, tasks, multipoles=False):
    """The rows of the tasks that are done (dicts of :func:`run_mock_study`); with
    ``multipoles`` their P0, P2 appended to ``names`` and ``values`` (NaN where a mock has
    none yet, :func:`add_multipoles`)."""
    out = Path(out_dir)
    rows = []
    for task in tasks:
        path = out / "rows" / f"{task.name}.json"
        if not path.exists():
            continue
        row = json.loads(path.read_text())
        if multipoles and "failed" not in row:
            poles = out / "rows" / f"{task.name}.multipoles.json"
            found = json.loads(poles.read_text()) if poles.exists() else None
            names = list(multipole_names())
            values = found["values"] if found else [float("nan")] * len(names)
            row.update(names=row["names"] + names, values=row["values"] + values)
        rows.append(row)
    return rows


def read_mock(out_dir, row, geometry):
    """A saved mock back as a catalogue in the fiducial background (to recompute statistics
    without remaking it)."""
    return mock_catalog(read_table(Path(out_dir) / row["mock"]), geometry)
