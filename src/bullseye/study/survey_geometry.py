"""What a survey's mocks share with its data: the geometry that keys the mock study (issue 27;
docs/survey.md, "f sigma8 of a survey from mocks of its footprint").

A :class:`SurveyGeometry` holds the footprint (its sha256,
:func:`bullseye.survey.mocks.footprint_sha256`), the n(r) target (shells in Mpc/h and
(h/Mpc)^3 of the fiducial background, hashed), the distance range, the fiducial Omega_m the
redshifts are read in, z_eff, the slabs and the smoothing of the statistics. Its
:meth:`SurveyGeometry.key` names the study's directory (:mod:`.survey_mocks`), so that a
second catalogue with the same geometry (the same map and the same constant n_g, say) finds
the mocks made already, and a changed footprint makes new ones. A catalogue's geometry
follows stated rules (:func:`geometry_from_catalog`) from its sample (:func:`catalog_sample`).
"""

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from ..survey.catalog import read_catalog, selection_depth
from ..survey.footprint import Footprint, catalog_footprint, read_healpix_footprint
from ..survey.mocks import footprint_sha256
from ..survey.slabs import Slab
from ..survey.statistics import place_slabs, shot_noise_smoothing

#: The filling factors of the summary (void and structure ratios): the survey stage's
#: defaults less 0.05, where the void ratio has a value in almost no slab at n_g = 1e-3.
FILLING_FACTORS = (0.1, 0.15, 0.2, 0.3)


def target_sha256(target):
    """sha256 (hex) of an n(r) target: shell edges (Mpc/h) and densities ((h/Mpc)^3), as
    float64 bytes."""
    edges, density = (np.ascontiguousarray(a, dtype=np.float64) for a in target)
    return hashlib.sha256(edges.tobytes() + b"|" + density.tobytes()).hexdigest()


@dataclass(frozen=True)
class SurveyGeometry:
    """What a survey's mocks share with its data.

    Attributes
    ----------
    footprint : Footprint
    target : (edges, density)
        n(r): shell edges in Mpc/h and densities in (h/Mpc)^3, in the fiducial background.
    min_distance, max_distance : float
        The sample's distance range, comoving Mpc/h (fiducial background).
    omega_m : float
        The fiducial flat background's Omega_m the redshifts are read in.
    z_eff : float
        The sample's effective redshift (the mocks' velocities are rescaled to it).
    number_density : float
        The sample's n_g, (h/Mpc)^3.
    slabs : tuple of Slab
        The slabs measured (:class:`~bullseye.survey.slabs.Slab`: the data's
        :func:`~bullseye.survey.statistics.place_slabs`; thickness Mpc/h, tilt deg).
    smoothing : float
        Gaussian sigma of every wedge, Mpc/h (the data's shot-noise floor, fixed for mocks
        and data alike).
    """

    footprint: object
    target: tuple
    min_distance: float
    max_distance: float
    omega_m: float
    z_eff: float
    number_density: float
    slabs: tuple
    smoothing: float
    filling_factors: tuple = FILLING_FACTORS

    @property
    def volume(self):
        """The sample's volume, (Mpc/h)^3 (fiducial): solid angle times (r^3 - r0^3) / 3."""
        omega = self.footprint.solid_angle()
        return omega * (self.max_distance**3 - self.min_distance**3) / 3.0

    def record(self):
        """The geometry as JSON-able numbers and hashes (the study's and the calibration's
        setup), units in the keys."""
        return {
            "footprint_sha256": footprint_sha256(self.footprint),
            "footprint": self.footprint.attributes(),
            "target_sha256": target_sha256(self.target),
            "target": {
                "edges_mpch": [float(v) for v in self.target[0]],
                "density_h3_mpc3": [float(v) for v in self.target[1]],
            },
            "min_distance_mpch": float(self.min_distance),
            "max_distance_mpch": float(self.max_distance),
            "omega_m_fiducial": float(self.omega_m),
            "z_eff": float(self.z_eff),
            "number_density_h3_mpc3": float(self.number_density),
            "slabs": [_slab_record(s) for s in self.slabs],
            "smoothing_mpch": float(self.smoothing),
            "filling_factors": [float(p) for p in self.filling_factors],
            "volume_mpch3": float(self.volume),
        }

    def key(self):
        """sha256 (hex) of :meth:`record` (the target by its sha256): the study's name."""
        record = {k: v for k, v in self.record().items() if k != "target"}
        return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()


def _slab_record(slab):
    """A slab as numbers: unit normal and in-plane axis (observer frame), thickness
    (Mpc/h), tilt (deg), profile."""
    return {
        "normal": [round(float(v), 12) for v in slab.normal],
        "axis_u": [round(float(v), 12) for v in slab.axis_u],
        "thickness_mpch": float(slab.thickness),
        "tilt_deg": round(float(slab.tilt), 9),
        "profile": slab.profile,
    }


def geometry_from_catalog(
    catalog, footprint, min_distance, max_distance, density=None, smoothing=None, z_eff=None
):
    """The geometry of a catalogue's sample, by the stated rules.

    Parameters
    ----------
    catalog : SurveyCatalog
        The sample (distances in its own fiducial background, ``catalog.omega_m``).
    footprint : Footprint
    min_distance, max_distance : float
        The range, Mpc/h.
    density : float, optional
        The constant target n_g, (h/Mpc)^3; default the sample's own count in the
        footprint and range over its volume (a volume-limited or constant-density sample).
    smoothing : float, optional
        Gaussian sigma, Mpc/h; default the shot-noise floor at n_g and the slicing rule's
        thickness (:func:`~bullseye.survey.statistics.shot_noise_smoothing`), one for every
        slab, mock and data alike.
    z_eff : float, optional
        Default the mean (weighted) redshift of the galaxies in the range; a second
        catalogue of a geometry passes the first's, to share its mocks.

    Returns
    -------
    SurveyGeometry
        Its slabs those :func:`~bullseye.survey.statistics.place_slabs` keeps at that
        smoothing.
    """
    inside = footprint.contains(catalog.ra, catalog.dec)
    near, far = float(min_distance), float(max_distance)
    used = inside & (catalog.distance >= near) & (catalog.distance <= far)
    if not used.any():
        raise BullseyeError("no galaxy of the catalogue in the footprint and distance range")
    volume = footprint.solid_angle() * (far**3 - near**3) / 3.0
    n_g = float(np.count_nonzero(used)) / volume if density is None else float(density)
    if not (np.isfinite(n_g) and n_g > 0):
        raise BullseyeError(f"the target density must be > 0 (h/Mpc)^3, got {n_g:g}")
    if smoothing is None:
        slabs, _ = place_slabs(catalog, footprint, far, near)
        smoothing = shot_noise_smoothing(n_g, slabs[0].thickness)
    slabs, _ = place_slabs(catalog, footprint, far, near, smoothing_length=smoothing)
    if z_eff is None:
        z_eff = float(np.average(catalog.redshift[used], weights=catalog.weight[used]))
    return SurveyGeometry(
        footprint=footprint,
        target=(np.array([near, far]), np.array([n_g])),
        min_distance=near,
        max_distance=far,
        omega_m=float(catalog.omega_m),
        z_eff=float(z_eff),
        number_density=n_g,
        slabs=tuple(slabs),
        smoothing=float(smoothing),
    )


def geometry_from_record(record, footprint):
    """The :class:`SurveyGeometry` of a record (:meth:`SurveyGeometry.record`) with its
    footprint (the record holds only the footprint's bounds and sha256)."""
    slabs = tuple(
        Slab(
            normal=np.array(s["normal"]),
            axis_u=np.array(s["axis_u"]),
            thickness=s["thickness_mpch"],
            tilt=s["tilt_deg"],
            profile=s["profile"],
        )
        for s in record["slabs"]
    )
    target = record["target"]
    return SurveyGeometry(
        footprint=footprint,
        target=(np.array(target["edges_mpch"]), np.array(target["density_h3_mpc3"])),
        min_distance=record["min_distance_mpch"],
        max_distance=record["max_distance_mpch"],
        omega_m=record["omega_m_fiducial"],
        z_eff=record["z_eff"],
        number_density=record["number_density_h3_mpc3"],
        slabs=slabs,
        smoothing=record["smoothing_mpch"],
        filling_factors=tuple(record["filling_factors"]),
    )


def catalog_sample(
    path,
    *,
    ra="RA",
    dec="DEC",
    redshift=None,
    cz=None,
    weight=None,
    omega_m=0.3,
    footprint="coverage",
    max_distance=None,
    min_distance=0.0,
    strict=False,
):
    """A catalogue file's sample by the survey stage's rules: (catalogue, footprint,
    min_distance, max_distance in Mpc/h).

    ``footprint`` is ``coverage`` or ``bounds``
    (:func:`~bullseye.survey.footprint.catalog_footprint` of the galaxies), a HEALPix map file
    (pixels > 0 inside), or a :class:`~bullseye.survey.footprint.Footprint`; the depth
    ``max_distance`` (Mpc/h) is given or the n(z) rule's
    (:func:`~bullseye.survey.catalog.selection_depth`, in the footprint, beyond
    ``min_distance``)."""
    if redshift is not None and cz is not None:
        raise BullseyeError(
            f"give a redshift column or a cz column, not both ({redshift!r}, {cz!r})"
        )
    redshift = redshift or ("Z" if cz is None else None)
    catalog = read_catalog(path, ra, dec, redshift, cz, weight, omega_m, strict)
    if isinstance(footprint, Footprint):
        sky = footprint
    elif footprint in ("coverage", "bounds"):
        sky = catalog_footprint(catalog.ra, catalog.dec, footprint)
    elif Path(footprint).is_file():
        sky = read_healpix_footprint(footprint)
    else:
        raise BullseyeError(f"footprint {footprint}: no such file (and not coverage or bounds)")
    inside = sky.contains(catalog.ra, catalog.dec) & (catalog.distance >= float(min_distance))
    if not inside.any():
        raise BullseyeError("empty footprint: no galaxy of the catalogue lies inside it")
    far = selection_depth(catalog.distance[inside]) if max_distance is None else max_distance
    if not float(far) > float(min_distance) >= 0:
        raise BullseyeError(f"need 0 <= min_distance < max_distance, got {min_distance} and {far}")
    return catalog, sky, float(min_distance), float(far)
