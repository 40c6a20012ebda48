"""Survey footprints on the sky: RA/Dec bounds (with RA wrap-around), optionally a HEALPix
mask, and random directions inside them.

A 2dF-like strip is about 75 x 10 deg (``Footprint.from_bounds(150, 225, -5, 5)``); a range
that crosses RA = 0 is given with ``ra_min > ra_max`` (``from_bounds(330, 30, ...)`` is the 60
deg from 330 through 0 to 30). RA and Dec are in degrees in the observer frame of
:mod:`bullseye.survey.sky`. healpy is imported only when a HEALPix mask is used, and is not a
dependency of bullseye.
"""

from dataclasses import dataclass

import numpy as np

from .._errors import BullseyeError
from .sky import unit_vectors


def _healpy():
    try:
        import healpy
    except ImportError:
        raise BullseyeError("a HEALPix mask needs healpy, which is not installed") from None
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
        """The bounds as plain values (provenance); a HEALPix mask is named, not stored."""
        return {
            "ra_min": self.ra_min,
            "ra_max": self.ra_max,
            "dec_min": self.dec_min,
            "dec_max": self.dec_max,
            "healpix_nside": (
                None if self.healpix_mask is None else int(np.sqrt(self.healpix_mask.size / 12))
            ),
        }
