"""The sky as an observer sees it: directions, (RA, Dec), comoving distance and redshift.

Conventions (docs/survey.md):

- The *observer frame* has its origin at the observer and its axes parallel to the box's
  x, y, z: the z axis points to the celestial pole (Dec = +90 deg) and the x axis to
  RA = 0, Dec = 0. RA = atan2(y, x) in [0, 360) deg, Dec = asin(z / r) in [-90, 90] deg.
- Distances are comoving, in Mpc/h: astropy's cosmologies with H0 = 100 km/s/Mpc give their
  distances in Mpc/h. The distance-redshift relation is the radial (line-of-sight)
  comoving distance D_C(z) of the model's background (astropy.cosmology ``LambdaCDM``,
  no radiation, as bullseye's simulations), tabulated once and inverted by interpolation.
"""

from dataclasses import dataclass, field

import numpy as np

from .._errors import BullseyeError

#: Speed of light in km/s (for cz).
SPEED_OF_LIGHT = 299792.458

#: Redshift steps of the tabulated D_C(z): linear interpolation between them is accurate to
#: about (dz)^2 |D_C''| / 8, below 1e-6 Mpc/h for z < 1.
_TABLE_POINTS = 8193


def radec_from_cartesian(position):
    """(RA, Dec, r) of observer-frame positions.

    Parameters
    ----------
    position : (N, 3) array
        Positions relative to the observer, comoving Mpc/h.

    Returns
    -------
    ra, dec : (N,) float64 arrays
        Right ascension in [0, 360) deg and declination in [-90, 90] deg (0, 0 at r = 0).
    distance : (N,) float64 array
        r = |position| in Mpc/h.
    """
    p = np.asarray(position, dtype=np.float64)
    distance = np.sqrt(np.einsum("ij,ij->i", p, p))
    ra = np.degrees(np.arctan2(p[:, 1], p[:, 0])) % 360.0
    with np.errstate(invalid="ignore", divide="ignore"):
        sin_dec = np.where(distance > 0, p[:, 2] / distance, 0.0)
    dec = np.degrees(np.arcsin(np.clip(sin_dec, -1.0, 1.0)))
    return ra, dec, distance


def unit_vectors(ra, dec):
    """(N, 3) unit vectors in the observer frame towards (RA, Dec) in degrees."""
    ra = np.radians(np.asarray(ra, dtype=np.float64))
    dec = np.radians(np.asarray(dec, dtype=np.float64))
    cos_dec = np.cos(dec)
    return np.stack([cos_dec * np.cos(ra), cos_dec * np.sin(ra), np.sin(dec)], axis=-1)


def cartesian_from_radec(ra, dec, distance):
    """Observer-frame positions (Mpc/h) from RA, Dec (deg) and comoving distance (Mpc/h)."""
    return unit_vectors(ra, dec) * np.asarray(distance, dtype=np.float64)[..., None]


@dataclass(frozen=True)
class DistanceRedshift:
    """The comoving distance-redshift relation of one background, via astropy.cosmology.

    Attributes
    ----------
    omega_m : float
        Matter density today.
    omega_lambda : float or None
        Cosmological constant today; None for flat (1 - omega_m).
    """

    omega_m: float
    omega_lambda: float | None = None
    _table: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        if not 0 < float(self.omega_m) <= 5:
            raise BullseyeError(f"omega_m must lie in (0, 5], got {self.omega_m}")
        lam = 1.0 - float(self.omega_m) if self.omega_lambda is None else self.omega_lambda
        object.__setattr__(self, "omega_m", float(self.omega_m))
        object.__setattr__(self, "omega_lambda", float(lam))

    def astropy(self):
        """The astropy cosmology (H0 = 100 km/s/Mpc, so lengths are Mpc/h; no radiation)."""
        from astropy.cosmology import LambdaCDM

        return LambdaCDM(H0=100.0, Om0=self.omega_m, Ode0=self.omega_lambda, Tcmb0=0.0)

    def _tabulated(self, distance_max):
        """(z, D_C) tables reaching at least ``distance_max`` Mpc/h."""
        z_max = self._table.get("z_max", 0.0)
        if z_max == 0.0 or self._table["distance"][-1] < distance_max:
            cosmology = self.astropy()
            z_max = max(z_max, 0.1)
            while cosmology.comoving_distance(z_max).value < distance_max:
                z_max *= 2.0
                if z_max > 1e3:
                    raise BullseyeError(f"distance {distance_max:g} Mpc/h is beyond the horizon")
            z = np.linspace(0.0, z_max, _TABLE_POINTS)
            self._table.update(z_max=z_max, z=z, distance=cosmology.comoving_distance(z).value)
        return self._table["z"], self._table["distance"]

    def distance(self, redshift):
        """Radial comoving distance D_C(z) in Mpc/h of redshifts ``redshift`` (>= 0)."""
        z = np.asarray(redshift, dtype=np.float64)
        if z.size and np.nanmax(z) > self._table.get("z_max", 0.0):
            cosmology = self.astropy()
            self._tabulated(float(cosmology.comoving_distance(np.nanmax(z)).value) + 1.0)
        table_z, table_d = self._tabulated(1.0)
        return np.interp(z, table_z, table_d)

    def redshift(self, distance):
        """The redshift z >= 0 whose radial comoving distance is ``distance`` (Mpc/h, >= 0)."""
        d = np.asarray(distance, dtype=np.float64)
        table_z, table_d = self._tabulated(float(np.nanmax(d)) if d.size else 1.0)
        if "inverse" not in self._table or self._table["inverse"][0] != table_d[-1]:
            # z on a uniform grid of distance: linear interpolation then needs no search,
            # which matters for the millions of galaxies of a mock.
            grid = np.linspace(0.0, table_d[-1], _TABLE_POINTS)
            self._table["inverse"] = (table_d[-1], np.interp(grid, table_d, table_z))
        top, z_of_grid = self._table["inverse"]
        step = top / (_TABLE_POINTS - 1)
        where = np.clip(d, 0.0, top) / step
        index = np.minimum(where.astype(np.int64), _TABLE_POINTS - 2)
        fraction = where - index
        return z_of_grid[index] * (1.0 - fraction) + z_of_grid[index + 1] * fraction
