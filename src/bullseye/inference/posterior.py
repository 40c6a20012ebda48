"""The likelihood model of a calibration and the posterior of one data vector.

A calibration's nodes (each a simulated model, or a tagged subset of one, at known
Omega_m, sigma8 of the mass and measured bias b) carry the per-realization summary
vectors of :mod:`bullseye.inference.summaries`. :class:`CalibratedModel` turns them into
what the likelihood needs: an emulator of the mean summary over (Omega_m, sigma8, b)
(:class:`bullseye.stats.emulator.Emulator`), the covariance of one box's summary pooled
over nodes with its degrees of freedom (:func:`bullseye.stats.likelihood.pooled_covariance`),
and the parameter ranges the calibration covers. :func:`posterior_summary` evaluates the
posterior of a data vector on a grid over those ranges (flat priors) and summarises
Omega_m, sigma8, b and the derived growth rate f and f sigma8.

The growth rate is the linear f = dlnD/dlna at a = 1 of the calibration's background
(flat: Omega_Lambda = 1 - Omega_m; open: Omega_Lambda = 0), from
:class:`bullseye.sim.cosmology.Cosmology`; f sigma8 multiplies it by the mass's sigma8.
"""

import functools
import math
import weakref
from dataclasses import dataclass

import numpy as np

from .._errors import BullseyeError
from ..sim.cosmology import Cosmology
from ..stats.emulator import Emulator
from ..stats.likelihood import grid_posterior, pooled_covariance

#: The parameters of the posterior, in the emulator's order.
PARAMETERS = ("omega_m", "sigma8", "b")
#: Every summarised quantity: the parameters and the derived growth rate and f sigma8.
QUANTITIES = ("f", "f_sigma8", "omega_m", "sigma8", "b")
#: Grid points per parameter of the posterior (Omega_m, sigma8, b).
GRID_POINTS = (49, 29, 41)


def growth_rate(omega_m, background):
    """Linear growth rate f at a = 1 (dimensionless) for an array of Omega_m.

    ``background`` is ``"flat"`` (Omega_Lambda = 1 - Omega_m) or ``"open"``
    (Omega_Lambda = 0), as in the calibration.
    """
    omega_m = np.asarray(omega_m, dtype=np.float64)
    values, inverse = np.unique(omega_m, return_inverse=True)
    rates = np.array([_growth_rate(om, background) for om in values.tolist()])
    return rates[inverse].reshape(omega_m.shape)


@functools.lru_cache(maxsize=4096)
def _growth_rate(omega_m, background):
    # one ODE solve per Omega_m (0.1 s): the posterior grid repeats the same few
    omega_lambda = 1.0 - omega_m if background == "flat" else 0.0
    return float(Cosmology(omega_m=omega_m, omega_lambda=omega_lambda).growth_rate(1.0))


@dataclass(frozen=True)
class CalibratedModel:
    """Emulator, pooled covariance and parameter ranges of a calibration.

    Attributes
    ----------
    names : tuple of str
        Summary components (dimensionless), in the order of the data vectors.
    emulator : Emulator
        Mean summary over (Omega_m, sigma8 of the mass, b).
    covariance : (d, d) ndarray
        Covariance of one calibration box's summary vector, pooled over nodes.
    dof : int
        Degrees of freedom of ``covariance`` (realizations minus one, summed over nodes).
    ranges : dict
        Parameter name -> (low, high) covered by the nodes (the flat prior's default).
    background : str
        ``flat`` or ``open``: how f follows from Omega_m.
    anchor_count : int
        Independent boxes per level at the anchor's node, the grid's own included (0: no
        anchor). The anchored means are uncertain by their level, covariance
        ``covariance / anchor_count``, the same for every estimate:
        :func:`posterior_summary` adds it to the data's.
    """

    names: tuple
    emulator: Emulator
    covariance: np.ndarray
    dof: int
    ranges: dict
    background: str
    anchor_count: int = 0

    @classmethod
    def from_nodes(cls, names, params, groups, background, emulator=None, anchors=None):
        """Fit the model to calibration nodes.

        Parameters
        ----------
        names : sequence of str
            Summary components.
        params : (n, 3) array
            Omega_m, sigma8 of the mass and mean measured b of each node.
        groups : list of (m_i, d) arrays
            Each node's per-realization summary vectors.
        background : str
        emulator : Emulator or None
            A stored fit to reuse (a calibration file's); fitted here when None.
        anchors : (params, groups) or None
            The anchor's levels (independent boxes at one node, the grid's tags): their
            parameters (k, 3) and summary vectors. The emulator of the grid's
            common-random-number means is then shifted to the anchor's level
            (:class:`AnchoredEmulator`), and the anchor's boxes join the covariance.
        """
        params = np.asarray(params, dtype=np.float64)
        if len(groups) != len(params):
            raise BullseyeError("calibration: one group of summaries per node is needed")
        means, errors, _ = node_means(groups)
        if emulator is None:
            emulator = Emulator.fit(
                params, means, errors, names=list(names), parameter_names=list(PARAMETERS)
            )
        all_groups = list(groups) + (list(anchors[1]) if anchors else [])
        covariance, dof = pooled_covariance([np.asarray(g, dtype=np.float64) for g in all_groups])
        ranges = {
            name: (float(params[:, i].min()), float(params[:, i].max()))
            for i, name in enumerate(PARAMETERS)
        }
        count = 0
        if anchors:
            grid_count = int(np.median([np.sum(np.all(np.isfinite(g), axis=1)) for g in groups]))
            emulator = AnchoredEmulator.fit(emulator, *anchors, grid_count)
            count = _anchor_count(anchors[1]) + grid_count
        return cls(tuple(names), emulator, covariance, int(dof), ranges, background, count)

    def component_indices(self, names):
        """Indices of the named components (a statistic set), each one present."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise BullseyeError(f"calibration has no summary {missing[0]!r}")
        return [self.names.index(n) for n in names]

    def axes(self, priors=None, points=GRID_POINTS):
        """The posterior grid: ``points`` values per parameter across the prior ranges."""
        priors = dict(priors or {})
        axes = {}
        for name, n in zip(PARAMETERS, points, strict=True):
            low, high = priors.get(name, self.ranges[name])
            lo, hi = self.ranges[name]
            if low < lo - 1e-9 or high > hi + 1e-9 or not low < high:
                raise BullseyeError(
                    f"prior on {name}: [{low}, {high}] must lie inside the calibration's "
                    f"range [{lo:.4g}, {hi:.4g}] (the emulator does not extrapolate)"
                )
            axes[name] = np.linspace(low, high, n)
        return axes


def node_means(groups):
    """Per group: the mean summary vector, its standard error, and the finite counts."""
    means = np.array([np.nanmean(g, axis=0) for g in groups])
    counts = np.array([np.sum(np.isfinite(g), axis=0) for g in groups])
    spread = np.array([_nanstd(g) for g in groups])
    return means, spread / np.sqrt(np.maximum(counts, 1)), counts


def _anchor_count(groups):
    """Boxes of the anchor's least-measured level (what bounds its mean's error)."""
    return int(min(np.sum(np.all(np.isfinite(g), axis=1)) for g in groups))


@dataclass(frozen=True, eq=False)
class AnchoredEmulator:
    """The grid's emulator shifted to the level of independent boxes.

    The grid's nodes share one set of seeds (common random numbers), so that node
    differences are sharp; but every node mean then carries that set's fluctuation, the
    same everywhere, which leave-one-out cannot see and which biases every estimate
    alike. The anchor's boxes, each from its own seed at one node, measure it. The level
    at the anchor is the mean of all the independent boxes there: the anchor's m and the
    grid's own g (its seeds are independent of the anchor's), so the offset of a level is
    m / (m + g) times the anchor's mean minus the emulator at their (Omega_m, sigma8,
    mean b). Per component the offset ``a + c ln b`` is the weighted least-squares line
    through the levels' offsets (one level: a constant), added to every prediction. What
    stays uncertain is the level itself (covariance C / (m + g) a level, bounding the
    line's error inside its range), which :func:`posterior_summary` adds to the data's
    covariance; and any change of the common fluctuation across the grid, which the
    held-out boxes test.
    The differences between nodes come from the common seeds, the level from independent
    ones; fixed-amplitude initial conditions (Angulo & Pontzen 2016, MNRAS 462, L1) would
    shrink the level's scatter instead, at the price of a second grid.

    Attributes
    ----------
    base : Emulator
        The fit to the grid's node means.
    offset : (d, 2) ndarray
        ``a`` and ``c`` per component (component units; ``c`` per unit ln b).
    """

    base: Emulator
    offset: np.ndarray

    @classmethod
    def fit(cls, base, params, groups, grid_count):
        """The offset of ``base`` from the anchor levels (``params`` (k, 3), ``groups``),
        the grid's node there having ``grid_count`` boxes of its own."""
        params = np.asarray(params, dtype=np.float64)
        means, errors, counts = node_means(groups)
        predicted, _ = base.predict(params)
        residual = (means - predicted) * counts / (counts + grid_count)
        log_b = np.log(params[:, PARAMETERS.index("b")])
        offset = np.zeros((residual.shape[1], 2))
        for k in range(residual.shape[1]):
            ok = np.isfinite(residual[:, k]) & np.isfinite(errors[:, k]) & (errors[:, k] > 0)
            if not ok.any():
                continue
            weight = 1.0 / errors[ok, k] ** 2
            if np.unique(np.round(log_b[ok], 9)).size < 2:
                offset[k, 0] = np.sum(weight * residual[ok, k]) / np.sum(weight)
                continue
            design = np.stack([np.ones(ok.sum()), log_b[ok]], axis=1) * np.sqrt(weight)[:, None]
            offset[k] = np.linalg.lstsq(design, residual[ok, k] * np.sqrt(weight), rcond=None)[0]
        return cls(base, offset)

    @property
    def names(self):
        return self.base.names

    def predict(self, params):
        """The base emulator's mean plus the offset, and its stated error (see :meth:`
        Emulator.predict`; the anchor's error enters the likelihood's covariance)."""
        mean, sigma = self.base.predict(params)
        params = np.atleast_2d(np.asarray(params, dtype=np.float64))
        log_b = np.log(params[:, PARAMETERS.index("b")])
        return mean + self.offset[:, 0] + log_b[:, None] * self.offset[:, 1], sigma


def _nanstd(group):
    group = np.asarray(group, dtype=np.float64)
    out = np.full(group.shape[1], math.nan)
    for j in range(group.shape[1]):
        column = group[:, j][np.isfinite(group[:, j])]
        if len(column) > 1:
            out[j] = column.std(ddof=1)
    return out


#: Emulator predictions by emulator and parameter chunk: every data set of a calibration is
#: evaluated on the same grid, so its emulator is evaluated once per grid. Keyed by the
#: emulator object itself (weakly): a key by ``id()`` would hand a new emulator that reuses
#: a collected one's id the old one's predictions.
_PREDICTIONS = weakref.WeakKeyDictionary()


def _cached_predict(emulator):
    import hashlib

    cache = _PREDICTIONS.setdefault(emulator, {})

    def predict(params):
        params = np.ascontiguousarray(params, dtype=np.float64)
        key = (params.shape, hashlib.sha1(params.tobytes()).hexdigest())
        if key not in cache:
            if len(cache) > 64:  # a few grids (priors, fixed b) at most; forget the oldest
                cache.pop(next(iter(cache)))
            cache[key] = emulator.predict(params)
        return cache[key]

    return predict


def posterior_summary(
    model,
    data,
    components,
    volume_factor=1.0,
    fixed=None,
    priors=None,
    method="sellentin-heavens",
    points=GRID_POINTS,
    full=False,
):
    """Median and 68%/95% intervals of f, f sigma8, Omega_m, sigma8 and b.

    Parameters
    ----------
    model : CalibratedModel
    data : (d,) array
        The data's summary vector (the mean over its boxes), in ``model.names`` order;
        components outside ``components`` may be NaN.
    components : list of int
        The components used (a statistic alone, or jointly).
    volume_factor : float
        Analysed volume over one calibration box (m boxes of the calibration's size: m).
        With an anchored model the covariance is C (1 / m + 1 / anchor_count).
    fixed : dict or None
        Parameters held at a value (e.g. ``{"b": 1.7}``: b known).
    priors : dict or None
        name -> (low, high) of the flat priors (default: the calibration's ranges).
    method : str
        Likelihood of :func:`bullseye.stats.likelihood.log_likelihood`.
    points : tuple of int
        Grid points per parameter.
    full : bool
        Also return the :class:`~bullseye.stats.likelihood.GridPosterior` and the
        quantities on its grid (for figures).

    Returns
    -------
    dict
        quantity -> dict(median, lo68, hi68, lo95, hi95), for :data:`QUANTITIES`
        (f and Omega_m, sigma8, b dimensionless); with ``full``, ``(that dict,
        posterior, quantity -> array on the grid)``.
    """
    data = np.asarray(data, dtype=np.float64)
    if not np.all(np.isfinite(data[components])):
        raise BullseyeError("data: a summary used by the estimate is not finite")
    if model.anchor_count:
        # C / V for the data, plus C / m for the anchored level: C / V_eff
        volume_factor = 1.0 / (1.0 / volume_factor + 1.0 / model.anchor_count)
    axes = model.axes(priors, points)
    posterior = grid_posterior(
        data,
        _cached_predict(model.emulator),
        model.covariance,
        model.dof,
        axes,
        fixed=fixed,
        components=components,
        volume_factor=volume_factor,
        method=method,
    )
    grid = {name: posterior.mesh(name) for name in PARAMETERS}
    f = growth_rate(grid["omega_m"], model.background)
    values = {"f": f, "f_sigma8": f * grid["sigma8"], **grid}
    summary = {q: posterior.summarize(values[q]) for q in QUANTITIES}
    return (summary, posterior, values) if full else summary
