"""Friends-of-friends halos of a snapshot: :func:`find_halos` and the :class:`HaloCatalog`.

Groups (Davis, Efstathiou, Frenk & White 1985, ApJ 292, 371) link every pair of particles
closer than b times the mean interparticle separation (b = 0.2 by default) in the periodic
box (:func:`bullseye.tracers._fof.fof_labels`, exact: every such pair, no approximation);
groups of at least ``min_members`` particles are halos. Per halo: the centre of mass
(periodic-aware), the members' mean velocity and 1D velocity dispersion, the mass (members
times the particle mass) and R_200m from that mass (:func:`bullseye.tracers.profiles.r200m`,
not from the members: a PM run does not resolve a halo's inside). docs/tracers.md.
"""

from dataclasses import dataclass, field

import h5py
import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path, attribute_value, open_hdf5
from .._version import __version__
from ._fof import fof_labels
from .profiles import mean_matter_density, r200m

__all__ = ["HaloCatalog", "find_halos", "fof_labels", "read_halos", "write_halos"]

#: Default linking length, units of the mean interparticle separation.
LINKING_LENGTH = 0.2
#: Default smallest halo, particles.
MIN_MEMBERS = 20
#: The per-halo datasets of the file and their units.
COLUMNS = {
    "position": "Mpc/h, comoving, centre of mass",
    "velocity": "km/s, peculiar, mean of members",
    "mass": "Msun/h, members times particle mass",
    "n_members": "particles",
    "velocity_dispersion": "km/s, 1D rms of members about the mean",
    "radius": "Mpc/h, comoving, R_200m from the mass",
}
#: Units of the catalogue attributes that have one (the others are dimensionless, counts
#: or text); written beside each as ``<name>_units``.
ATTRIBUTE_UNITS = {
    "box_size": "Mpc/h, comoving",
    "linking_length": "mean interparticle separations",
    "linking_length_mpc_h": "Mpc/h, comoving",
    "min_members": "particles",
    "particle_mass": "Msun/h",
    "h": "H0 / (100 km/s/Mpc)",
    "scale_factor": "a = 1 today",
}
FORMAT = "bullseye-halos-1"


@dataclass(frozen=True)
class HaloCatalog:
    """Friends-of-friends halos in a periodic box, most massive first.

    Attributes
    ----------
    position : (n, 3) float64
        Centre of mass, comoving Mpc/h, in [0, box_size).
    velocity : (n, 3) float64
        Mean peculiar velocity of the members, km/s.
    mass : (n,) float64
        Members times the particle mass, Msun/h.
    n_members : (n,) int64
        Member particles.
    velocity_dispersion : (n,) float64
        1D rms velocity of the members about their mean, sqrt(sum |v - <v>|^2 / (3 N)),
        km/s.
    radius : (n,) float64
        R_200m from the mass (:func:`bullseye.tracers.profiles.r200m`), comoving Mpc/h.
    box_size : float
        Box side, comoving Mpc/h.
    particle_halo : (N,) int64 or None
        Per snapshot particle (in snapshot order), the row of its halo, -1 outside halos;
        only when asked for (``find_halos(..., keep_members=True)``).
    attrs : dict
        Provenance: ``linking_length`` (mean separations) and ``linking_length_mpc_h``,
        ``min_members``, ``particle_mass`` (Msun/h), ``omega_m``, ``omega_lambda``, ``h``,
        ``scale_factor``, ``sigma8`` where the snapshot knows it, the snapshot's
        ``n_particles`` and attributes (``snapshot_<name>``), ``bullseye_version``.
    """

    position: np.ndarray
    velocity: np.ndarray
    mass: np.ndarray
    n_members: np.ndarray
    velocity_dispersion: np.ndarray
    radius: np.ndarray
    box_size: float
    attrs: dict = field(default_factory=dict)
    particle_halo: np.ndarray | None = None

    @property
    def n_halos(self):
        """Number of halos."""
        return len(self.mass)

    @property
    def number_density(self):
        """Halos per volume, (h/Mpc)^3."""
        return self.n_halos / float(self.box_size) ** 3


def _check_parameters(snapshot, linking_length, min_members):
    try:
        link = float(linking_length)
    except (TypeError, ValueError):
        link = float("nan")
    if not np.isfinite(link) or not 0 < link < 1:
        raise BullseyeError(
            f"linking_length must lie in (0, 1) mean interparticle separations, "
            f"got {linking_length!r}"
        )
    whole = isinstance(min_members, int | np.integer) and not isinstance(min_members, bool)
    if not whole or min_members < 2:
        raise BullseyeError(f"min_members must be an integer >= 2, got {min_members!r}")
    if snapshot.n_particles < 2:
        raise BullseyeError("cannot find halos among fewer than 2 particles")


def _group_properties(position, velocity, labels, halo_labels, reference, box):
    """Centre of mass, mean velocity and 1D dispersion per group (label -> row)."""
    row = np.full(labels.max() + 1, -1, dtype=np.int64)
    row[halo_labels] = np.arange(len(halo_labels))
    members = np.flatnonzero(row[labels] >= 0)
    index = row[labels[members]]
    n = np.bincount(index, minlength=len(halo_labels)).astype(np.float64)
    # Offsets from one member, by minimum image: a group smaller than half the box comes
    # out whole however it straddles the boundary.
    offset = position[members] - reference[index]
    offset -= box * np.round(offset / box)
    centre = np.empty((len(halo_labels), 3))
    mean_velocity = np.empty((len(halo_labels), 3))
    square = np.zeros(len(halo_labels))
    for d in range(3):
        centre[:, d] = np.bincount(index, offset[:, d], len(halo_labels)) / n
        mean_velocity[:, d] = np.bincount(index, velocity[members, d], len(halo_labels)) / n
        deviation = velocity[members, d] - mean_velocity[index, d]
        square += np.bincount(index, deviation * deviation, len(halo_labels))
    centre = (centre + reference) % box
    centre[centre >= box] = 0.0
    return centre, mean_velocity, np.sqrt(square / (3.0 * n))


def particle_mass(snapshot):
    """Mass of one particle, Msun/h: Omega_m rho_crit,0 box^3 / N."""
    return (
        mean_matter_density(snapshot.omega_m) * float(snapshot.box_size) ** 3 / snapshot.n_particles
    )


def find_halos(
    snapshot, linking_length=LINKING_LENGTH, min_members=MIN_MEMBERS, keep_members=False
):
    """Friends-of-friends halos of a snapshot.

    Parameters
    ----------
    snapshot : Snapshot
        Particles (positions comoving Mpc/h, velocities km/s) of equal mass.
    linking_length : float
        b, units of the mean interparticle separation box / N^(1/3).
    min_members : int
        Smallest group kept as a halo, particles.
    keep_members : bool
        Also return each particle's halo (``particle_halo``).

    Returns
    -------
    HaloCatalog
        Halos sorted by membership, largest first (ties: by smallest member particle
        index); see :class:`HaloCatalog` for the columns and their units.
    """
    _check_parameters(snapshot, linking_length, min_members)
    box = float(snapshot.box_size)
    separation = box / snapshot.n_particles ** (1.0 / 3.0)
    position = np.asarray(snapshot.position, dtype=np.float64) % box
    labels = fof_labels(position, box, linking_length * separation)
    sizes = np.bincount(labels)
    halo_labels = np.flatnonzero(sizes >= int(min_members))
    halo_labels = halo_labels[np.argsort(-sizes[halo_labels], kind="stable")]
    # Each group's first particle is the reference of its offsets: labels are numbered in
    # the order of first appearance, so a group starts where the running maximum grows.
    running = np.maximum.accumulate(labels)
    first = np.flatnonzero(np.r_[True, running[1:] > running[:-1]])
    velocity = np.asarray(snapshot.velocity, dtype=np.float64)
    centre, mean_velocity, dispersion = _group_properties(
        position, velocity, labels, halo_labels, position[first[halo_labels]], box
    )
    m_particle = particle_mass(snapshot)
    n_members = sizes[halo_labels].astype(np.int64)
    mass = n_members * m_particle
    attrs = {
        "linking_length": float(linking_length),
        "linking_length_mpc_h": float(linking_length * separation),
        "min_members": int(min_members),
        "particle_mass": float(m_particle),
        "omega_m": float(snapshot.omega_m),
        "omega_lambda": float(snapshot.omega_lambda),
        "h": float(snapshot.h),
        "scale_factor": float(snapshot.scale_factor),
        "snapshot_n_particles": int(snapshot.n_particles),
        "snapshot_source": str(snapshot.source),
        **{f"snapshot_{k}": v for k, v in snapshot.attrs.items()},
        "bullseye_version": __version__,
    }
    if "sigma8" in snapshot.attrs:
        attrs["sigma8"] = float(snapshot.attrs["sigma8"])
    radius = r200m(mass, snapshot.omega_m) if len(mass) else np.zeros(0)
    particle_halo = None
    if keep_members:
        row = np.full(len(sizes), -1, dtype=np.int64)
        row[halo_labels] = np.arange(len(halo_labels))
        particle_halo = row[labels]
    return HaloCatalog(
        centre, mean_velocity, mass, n_members, dispersion, radius, box, attrs, particle_halo
    )


def write_halos(path, catalog):
    """Write a :class:`HaloCatalog` to an HDF5 file, atomically.

    Layout: root attributes ``format`` (``"bullseye-halos-1"``) and the catalogue's
    ``attrs``, each with a unit beside it (``<name>_units``) where it has one; group
    ``halos`` with one dataset per column (:data:`COLUMNS`, each with its ``units``
    attribute, fletcher32 checksums).
    """
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        for key, value in {**catalog.attrs, "box_size": float(catalog.box_size)}.items():
            f.attrs[key] = value
            if key in ATTRIBUTE_UNITS:
                f.attrs[f"{key}_units"] = ATTRIBUTE_UNITS[key]
        group = f.create_group("halos")
        for name, units in COLUMNS.items():
            data = np.asarray(getattr(catalog, name))
            chunks = True if len(data) else None
            dataset = group.create_dataset(name, data=data, fletcher32=bool(chunks), chunks=chunks)
            dataset.attrs["units"] = units
        if catalog.particle_halo is not None:
            members = f.create_dataset(
                "particles/halo", data=catalog.particle_halo, fletcher32=True, chunks=True
            )
            members.attrs["units"] = "halo row per snapshot particle, -1 outside halos"


def read_halos(path):
    """Read a halo catalogue written by :func:`write_halos`.

    Raises :class:`BullseyeError` (one line, naming the file) for a missing file, a file
    that is not a halo catalogue, or a missing or inconsistent column.
    """
    with open_hdf5(path) as f:
        if attribute_value(f.attrs.get("format")) != FORMAT or "halos" not in f:
            raise BullseyeError(f"{path}: not a bullseye halo catalogue")
        missing = [name for name in COLUMNS if name not in f["halos"]]
        if missing:
            raise BullseyeError(f"{path}: missing halo column(s) {', '.join(missing)}")
        columns = {name: f["halos"][name][...] for name in COLUMNS}
        if "particles/halo" in f:
            columns["particle_halo"] = f["particles/halo"][...]
        attrs = {k: attribute_value(v) for k, v in f.attrs.items() if k != "format"}
    for key in ATTRIBUTE_UNITS:
        attrs.pop(f"{key}_units", None)
    n = len(columns["mass"])
    if any(len(columns[k]) != n for k in COLUMNS) or columns["position"].shape != (n, 3):
        raise BullseyeError(f"{path}: halo columns of different lengths")
    box = float(attrs.pop("box_size"))
    return HaloCatalog(box_size=box, attrs=attrs, **columns)
