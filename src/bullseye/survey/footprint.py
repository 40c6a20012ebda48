"""Survey footprints on the sky: RA/Dec bounds (with RA wrap-around), optionally a HEALPix
mask, and random directions inside them.

A 2dF-like strip is about 75 x 10 deg (``Footprint.from_bounds(150, 225, -5, 5)``); a range
that crosses RA = 0 is given with ``ra_min > ra_max`` (``from_bounds(330, 30, ...)`` is the 60
deg from 330 through 0 to 30). RA and Dec are in degrees in the observer frame of
:mod:`bullseye.survey.sky`. healpy is imported only when a HEALPix mask is used, and is not a
dependency of bullseye.

A catalogue's own footprint (:func:`catalog_footprint`, docs/survey.md "Footprint from the
catalogue") follows one rule: the RA range is the circle less its largest empty gap
(:func:`ra_range_from_gap`, so a strip through RA = 0 stays a strip), the Dec range the
galaxies' extremes, and, unless only bounds are asked for, a HEALPix coverage map of the
galaxies inside those bounds (:func:`coverage_mask`): at the finest resolution
(``nside`` a power of two, :data:`COVERAGE_NSIDES`) whose occupied pixels hold a median of at
least :data:`COVERAGE_GALAXIES` galaxies, the pixels holding at least :data:`COVERAGE_FILL`
of that median.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from .._io import atomic_path
from .sky import unit_vectors

#: The resolutions a coverage map may take (HEALPix nside; 256 is 0.23 deg pixels, 4 is 15
#: deg).
COVERAGE_NSIDES = (256, 128, 64, 32, 16, 8, 4)

#: Median galaxies per occupied pixel the coverage map's resolution must reach: then a pixel
#: inside the survey is empty with Poisson probability e^-20, about 2e-9.
COVERAGE_GALAXIES = 20

#: A pixel is in the coverage map when it holds at least this fraction of the median count of
#: the occupied pixels: with a median of 20 an inside pixel falls below 5 with Poisson
#: probability 2e-5, while an edge pixel the survey covers by less than about a quarter is
#: left out (its galaxies are then outside the footprint, counted as such).
COVERAGE_FILL = 0.25


def _healpy():
    try:
        import healpy
    except ImportError:
        raise BullseyeError(
            "a HEALPix mask needs healpy, which is not installed (pip install healpy; "
            "bullseye survey --footprint bounds needs none)"
        ) from None
    return healpy


@dataclass(frozen=True, eq=False)
class Footprint:
    """The part of the sky a survey covers.

    Attributes
    ----------
    ra_min, ra_max : float
        RA bounds in deg, in [0, 360]; ``ra_min > ra_max`` wraps through RA = 0; 0 and 360 is
        the whole circle.
    dec_min, dec_max : float
        Dec bounds in deg, -90 <= dec_min < dec_max <= 90.
    healpix_mask : (12 nside^2,) bool array or None
        Also inside only where this HEALPix map (RING order unless ``nest``) is True.
    nest : bool
        NESTED pixel order of ``healpix_mask``.
    """

    ra_min: float = 0.0
    ra_max: float = 360.0
    dec_min: float = -90.0
    dec_max: float = 90.0
    healpix_mask: np.ndarray | None = None
    nest: bool = False

    def __post_init__(self):
        values = (self.ra_min, self.ra_max, self.dec_min, self.dec_max)
        if not all(np.isfinite(v) for v in values):
            raise BullseyeError(f"footprint bounds must be finite, got {values}")
        if not (0 <= self.ra_min <= 360 and 0 <= self.ra_max <= 360):
            raise BullseyeError(f"RA bounds must lie in [0, 360] deg, got {values[:2]}")
        if not -90 <= self.dec_min < self.dec_max <= 90:
            raise BullseyeError(
                f"empty footprint: Dec bounds must satisfy -90 <= min < max <= 90 deg, got "
                f"{self.dec_min:g} to {self.dec_max:g}"
            )
        if self.ra_width <= 0:
            raise BullseyeError(f"empty footprint: RA range {self.ra_min:g} to {self.ra_max:g}")
        if self.healpix_mask is not None:
            mask = np.asarray(self.healpix_mask).astype(bool)
            nside = int(round(np.sqrt(mask.size / 12)))
            if mask.ndim != 1 or 12 * nside**2 != mask.size:
                raise BullseyeError(f"a HEALPix mask has 12 nside^2 pixels, got {mask.shape}")
            if not mask.any():
                raise BullseyeError("empty footprint: the HEALPix mask has no pixel set")
            object.__setattr__(self, "healpix_mask", mask)

    @classmethod
    def from_bounds(cls, ra_min, ra_max, dec_min, dec_max):
        """RA/Dec bounds in degrees; ``ra_min > ra_max`` wraps through RA = 0."""
        ra_min, ra_max = float(ra_min), float(ra_max)
        if ra_max - ra_min >= 360:
            ra_min, ra_max = 0.0, 360.0
        elif not (ra_min == 0 and ra_max == 360):
            ra_min, ra_max = ra_min % 360.0, ra_max % 360.0
            if ra_max == 0.0 and ra_min > 0:
                ra_max = 360.0
        return cls(ra_min, ra_max, float(dec_min), float(dec_max))

    @classmethod
    def from_healpix(cls, mask, nest=False, ra_range=(0.0, 360.0), dec_range=(-90.0, 90.0)):
        """A HEALPix mask (True inside), within optional RA/Dec bounds (needs healpy)."""
        _healpy()
        bounds = cls.from_bounds(*ra_range, *dec_range)
        return cls(bounds.ra_min, bounds.ra_max, bounds.dec_min, bounds.dec_max, mask, nest)

    @property
    def wraps(self):
        """True when the RA range crosses RA = 0 (``ra_min > ra_max``)."""
        return self.ra_min > self.ra_max

    @property
    def ra_width(self):
        """Width of the RA range in degrees."""
        return self.ra_max - self.ra_min + (360.0 if self.wraps else 0.0)

    @property
    def bounds_solid_angle(self):
        """Solid angle of the RA/Dec bounds in steradians (the HEALPix mask not counted)."""
        sin = np.sin(np.radians([self.dec_min, self.dec_max]))
        return float(np.radians(self.ra_width) * (sin[1] - sin[0]))

    def solid_angle(self):
        """Solid angle inside the footprint in steradians (the mask's pixels counted, within
        the bounds, by their centres)."""
        if self.healpix_mask is None:
            return self.bounds_solid_angle
        hp = _healpy()
        nside = hp.npix2nside(self.healpix_mask.size)
        theta, phi = hp.pix2ang(nside, np.arange(self.healpix_mask.size), nest=self.nest)
        inside = self.contains(np.degrees(phi), 90.0 - np.degrees(theta))
        return float(np.count_nonzero(inside) * hp.nside2pixarea(nside))

    @property
    def centre(self):
        """(RA, Dec) in deg of the middle of the bounds."""
        ra = (self.ra_min + 0.5 * self.ra_width) % 360.0
        return ra, 0.5 * (self.dec_min + self.dec_max)

    def contains(self, ra, dec):
        """True for the directions (RA, Dec in deg) inside the footprint."""
        ra = np.asarray(ra, dtype=np.float64) % 360.0
        dec = np.asarray(dec, dtype=np.float64)
        if self.ra_width >= 360.0:
            inside = np.ones(ra.shape, dtype=bool)
        elif self.wraps:
            inside = (ra >= self.ra_min) | (ra < self.ra_max)
        else:
            inside = (ra >= self.ra_min) & (ra < self.ra_max)
        inside &= (dec >= self.dec_min) & (dec <= self.dec_max)
        if self.healpix_mask is not None:
            hp = _healpy()
            nside = hp.npix2nside(self.healpix_mask.size)
            pixel = hp.ang2pix(nside, ra, dec, nest=self.nest, lonlat=True)
            inside &= self.healpix_mask[pixel]
        return inside

    def random_directions(self, n, rng):
        """``n`` directions uniform on the sphere inside the footprint, as (RA, Dec) in deg.

        Uniform in RA and in sin(Dec) within the bounds (uniform in solid angle); a HEALPix
        mask is applied by rejection."""
        ra_parts, dec_parts, have = [], [], 0
        sin_lo, sin_hi = np.sin(np.radians([self.dec_min, self.dec_max]))
        while have < n:
            m = max(n - have, 16) if self.healpix_mask is None else 2 * (n - have) + 64
            ra = (self.ra_min + self.ra_width * rng.random(m)) % 360.0
            dec = np.degrees(np.arcsin(sin_lo + (sin_hi - sin_lo) * rng.random(m)))
            keep = self.contains(ra, dec)
            ra_parts.append(ra[keep])
            dec_parts.append(dec[keep])
            have += int(np.count_nonzero(keep))
        return np.concatenate(ra_parts)[:n], np.concatenate(dec_parts)[:n]

    def random_positions(self, n, max_distance, rng, min_distance=0.0):
        """``n`` observer-frame positions (Mpc/h) uniform in volume inside the footprint between
        ``min_distance`` and ``max_distance`` (Mpc/h): r^3 uniform."""
        ra, dec = self.random_directions(n, rng)
        lo, hi = float(min_distance) ** 3, float(max_distance) ** 3
        r = np.cbrt(lo + (hi - lo) * rng.random(n))
        return unit_vectors(ra, dec) * r[:, None]

    def attributes(self):
        """The bounds as plain values (provenance, deg); a HEALPix mask is named by its nside
        and pixel count, not stored."""
        mask = self.healpix_mask
        return {
            "ra_min": self.ra_min,
            "ra_max": self.ra_max,
            "dec_min": self.dec_min,
            "dec_max": self.dec_max,
            "healpix_nside": None if mask is None else int(np.sqrt(mask.size / 12)),
            "healpix_pixels": None if mask is None else int(np.count_nonzero(mask)),
        }


def ra_range_from_gap(ra):
    """The RA range (deg) of a set of directions: the circle less its largest empty gap.

    The gap between the sorted RAs is measured around the circle, the step from the last back
    to the first (through RA = 0) included, so that a strip through RA = 0 gives a range with
    ``ra_min > ra_max`` (wrapping) and not the 360 deg less the strip.

    Parameters
    ----------
    ra : (N,) array
        RA of the galaxies, deg in [0, 360).

    Returns
    -------
    (float, float)
        ``(ra_min, ra_max)`` in deg for :meth:`Footprint.from_bounds`, ``ra_max`` just beyond
        the last galaxy so that every galaxy is inside.
    """
    ra = np.sort(np.asarray(ra, dtype=np.float64) % 360.0)
    if ra.size == 0:
        raise BullseyeError("empty footprint: no galaxy to take an RA range from")
    gaps = np.append(np.diff(ra), ra[0] + 360.0 - ra[-1])
    k = int(np.argmax(gaps))  # the empty gap runs from ra[k] to ra[k + 1]
    first, last = ra[(k + 1) % ra.size], ra[k]
    return float(first), float(np.nextafter(last, np.inf))


def coverage_mask(ra, dec, nside=None, fill=COVERAGE_FILL, nest=False):
    """A HEALPix coverage map of galaxies: the pixels they fill (needs healpy).

    Parameters
    ----------
    ra, dec : (N,) array
        Directions of the galaxies, deg.
    nside : int, optional
        Resolution; default the finest of :data:`COVERAGE_NSIDES` whose occupied pixels hold a
        median of at least :data:`COVERAGE_GALAXIES` galaxies (the coarsest if none does).
    fill : float
        A pixel is in when it holds at least ``fill`` times the median count of the occupied
        pixels (:data:`COVERAGE_FILL`).
    nest : bool
        NESTED pixel order (default RING).

    Returns
    -------
    (12 nside^2,) bool array
    """
    hp = _healpy()
    if not 0 < fill <= 1:
        raise BullseyeError(f"the coverage fill threshold must be in (0, 1], got {fill:g}")
    for side in COVERAGE_NSIDES if nside is None else (int(nside),):
        counts = np.bincount(
            hp.ang2pix(side, ra, dec, nest=nest, lonlat=True), minlength=12 * side**2
        )
        median = float(np.median(counts[counts > 0])) if counts.any() else 0.0
        if median >= COVERAGE_GALAXIES:
            break
    if not counts.any():
        raise BullseyeError("empty footprint: no galaxy for a coverage map")
    return counts >= fill * median


def _bounds_of(ra, dec, pad=0.0):
    """RA (largest gap) and Dec bounds (deg) of directions, widened by ``pad`` deg."""
    ra_min, ra_max = ra_range_from_gap(ra)
    width = (ra_max - ra_min) % 360.0 or 360.0
    if width + 2 * pad >= 360.0:
        ra_min, ra_max = 0.0, 360.0
    else:
        ra_min, ra_max = ra_min - pad, ra_max + pad
    dec_min = max(float(np.min(dec)) - pad, -90.0)
    dec_max = min(float(np.nextafter(np.max(dec), np.inf)) + pad, 90.0)
    return ra_min, ra_max, dec_min, dec_max


def catalog_footprint(ra, dec, rule="coverage", nside=None, fill=COVERAGE_FILL):
    """The footprint of a catalogue by the documented rule (module docstring).

    Parameters
    ----------
    ra, dec : (N,) array
        Directions of the galaxies, deg.
    rule : {"coverage", "bounds"}
        ``"bounds"``: the RA range of :func:`ra_range_from_gap` and the Dec extremes;
        ``"coverage"`` (needs healpy): the :func:`coverage_mask` of the galaxies, within the
        same bounds of the galaxies it keeps.
    nside, fill
        Of :func:`coverage_mask`.

    Returns
    -------
    Footprint
    """
    if rule == "bounds":
        return Footprint.from_bounds(*_bounds_of(ra, dec))
    if rule != "coverage":
        raise BullseyeError(f"footprint rule must be coverage or bounds, got {rule!r}")
    mask = coverage_mask(ra, dec, nside, fill)
    # the bounds of the galaxies the map keeps, as for a map file (read_healpix_footprint)
    inside = Footprint.from_healpix(mask).contains(ra, dec)
    bounds = _bounds_of(np.asarray(ra)[inside], np.asarray(dec)[inside])
    return Footprint.from_healpix(mask, ra_range=bounds[:2], dec_range=bounds[2:])


#: The header keys of the RA/Dec bounds a map written here carries (deg).
BOUND_KEYS = ("RA_MIN", "RA_MAX", "DEC_MIN", "DEC_MAX")


def write_healpix_footprint(path, footprint):
    """A footprint's HEALPix map as a FITS file (``healpy.write_map``, float32 0/1) whose
    header carries its RA/Dec bounds (:data:`BOUND_KEYS`, deg), so that
    :func:`read_healpix_footprint` gives back the same footprint, bounds and sha256 included.
    Written to a temporary name and renamed (needs healpy)."""
    import warnings

    hp = _healpy()
    if footprint.healpix_mask is None:
        raise BullseyeError("a footprint of bounds only has no HEALPix map to write")
    bounds = (footprint.ra_min, footprint.ra_max, footprint.dec_min, footprint.dec_max)
    header = [(k, repr(float(v)), "deg") for k, v in zip(BOUND_KEYS, bounds, strict=True)]
    with atomic_path(path) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        hp.write_map(
            str(tmp),
            np.asarray(footprint.healpix_mask, dtype=np.float32),
            nest=bool(footprint.nest),
            dtype=np.float32,
            overwrite=True,
            extra_header=header,
        )
    return Path(path)


def _header_bounds(path, found):
    """The bounds a map's header ({KEY: value}) carries (:data:`BOUND_KEYS`), or None when
    it has none."""
    if not all(k in found for k in BOUND_KEYS):
        return None
    try:
        return tuple(float(found[k]) for k in BOUND_KEYS)
    except ValueError:
        keys = ", ".join(BOUND_KEYS)
        raise BullseyeError(f"{path}: its RA/Dec bounds ({keys}) are not numbers") from None


def read_healpix_footprint(path):
    """A footprint from a HEALPix map file (FITS, as ``healpy.write_map`` writes it): the
    pixels with a value > 0 (a completeness, a 0/1 mask; UNSEEN and NaN are out), within the
    bounds its header carries (:func:`write_healpix_footprint`) or else those of the pixels
    (their centres widened by one pixel's size), so that the slabs are centred on the map's
    sky (needs healpy)."""
    import warnings

    hp = _healpy()
    if not Path(path).is_file():
        raise BullseyeError(f"{path}: no such file")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            values, header = hp.read_map(str(path), dtype=np.float64, h=True, nest=None)
        except Exception as exc:  # healpy and astropy raise many kinds for a bad map
            message = " ".join(str(exc).split())[:200]
            raise BullseyeError(f"{path}: not a HEALPix map ({message})") from None
    header = {str(k).upper(): v for k, v, *_ in header}
    nest = header.get("ORDERING") == "NESTED"
    values = np.asarray(values)
    if values.ndim != 1:
        raise BullseyeError(f"{path}: a HEALPix footprint is one map, got shape {values.shape}")
    inside = np.isfinite(values) & (values != hp.UNSEEN) & (values > 0)
    if not inside.any():
        raise BullseyeError(f"empty footprint: {path} has no pixel > 0")
    bounds = _header_bounds(path, header)
    if bounds is None:
        nside = hp.npix2nside(values.size)
        ra, dec = hp.pix2ang(nside, np.flatnonzero(inside), lonlat=True, nest=nest)
        bounds = _bounds_of(ra, dec, pad=np.degrees(hp.nside2resol(nside)))
    return Footprint.from_healpix(inside, nest=nest, ra_range=bounds[:2], dec_range=bounds[2:])
