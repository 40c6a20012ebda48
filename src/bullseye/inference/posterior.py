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

import hashlib
import math
import weakref
from dataclasses import dataclass

import numpy as np

from .._errors import BullseyeError
from ..sim.cosmology import growth_rates_today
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
    (Omega_Lambda = 0), as in the calibration. The distinct values are solved as one
    system (:func:`bullseye.sim.cosmology.growth_rates_today`) and remembered.
    """
    omega_m = np.asarray(omega_m, dtype=np.float64)
    values, inverse = np.unique(omega_m, return_inverse=True)
    known = _GROWTH_RATES.setdefault(background, {})
    missing = [v for v in values.tolist() if v not in known]
    if missing:
        lambdas = [1.0 - v if background == "flat" else 0.0 for v in missing]
        known.update(zip(missing, growth_rates_today(missing, lambdas).tolist(), strict=True))
    rates = np.array([known[v] for v in values.tolist()])
    return rates[inverse].reshape(omega_m.shape)


#: f at a = 1 by background and Omega_m, solved once per process.
_GROWTH_RATES = {}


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
        Independent boxes behind the anchored level (the anchor's and the anchor sets'
        boxes, and the grid's own at the nodes they share; 0: no anchor). The anchored
        means are uncertain by their level, covariance ``covariance * h(params)``
        (:meth:`AnchoredEmulator.level_variance`, about 1 / anchor_count near the
        anchors), the same for every estimate: :func:`posterior_summary` adds it to the
        data's.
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
        anchors : (params, groups) or (params, groups, boxes) or None
            The levels of independent boxes (the anchor's at a grid node, the anchor
            sets' anywhere): their parameters (k, 3), summary vectors and, per level, a
            hashable name of the boxes it was measured on (levels of the same boxes,
            tagged at several nu, are not independent; default: one set of boxes per
            (Omega_m, sigma8)). The emulator of the grid's common-random-number means is
            then shifted to their level (:class:`AnchoredEmulator`), and their boxes join
            the covariance.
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
            anchor_params, anchor_groups = np.asarray(anchors[0], dtype=np.float64), anchors[1]
            boxes = anchors[2] if len(anchors) > 2 else [tuple(p[:2]) for p in anchor_params]
            grid_count = int(np.median([np.sum(np.all(np.isfinite(g), axis=1)) for g in groups]))
            at_grid = _at_grid_nodes(anchor_params, params)
            emulator = AnchoredEmulator.fit(
                emulator,
                anchor_params,
                anchor_groups,
                np.where(at_grid, grid_count, 0),
                boxes,
                np.diag(covariance),
            )
            count = _anchor_count(anchor_groups, boxes) + grid_count * len(
                {b for b, g in zip(boxes, at_grid, strict=True) if g}
            )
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


def _anchor_count(groups, boxes):
    """Independent boxes of the anchor levels: per set of boxes, its least-measured level."""
    fewest = {}
    for g, b in zip(groups, boxes, strict=True):
        n = int(np.sum(np.all(np.isfinite(g), axis=1)))
        fewest[b] = min(fewest.get(b, n), n)
    return int(sum(fewest.values()))


def _at_grid_nodes(params, grid_params):
    """Per level: whether its (Omega_m, sigma8) is a node of the grid (rounded to 1e-9)."""
    nodes = {tuple(np.round(p[:2], 9)) for p in np.asarray(grid_params)}
    return np.array([tuple(np.round(p[:2], 9)) in nodes for p in np.asarray(params)], dtype=bool)


@dataclass(frozen=True, eq=False)
class AnchoredEmulator:
    """The grid's emulator shifted to the level of independent boxes.

    The grid's nodes share one set of seeds (common random numbers), so that node
    differences are sharp; but every node mean then carries that set's fluctuation,
    which leave-one-out cannot see and which biases every estimate alike. Independent
    boxes measure it: the anchor's, each from its own seed at one grid node, and the
    anchor sets' (retired held-out sets) at off-grid nodes.

    Per level (a set of boxes, tagged or not), the target is the difference between the
    level of all the independent boxes there and the grid's emulator. At a grid node the
    grid's own g boxes are independent of the anchor's m, so the level is their pooled
    mean, and the difference is m / (m + g) times the anchor's mean minus the emulator,
    uncertain by sigma / sqrt(m + g); off the grid it is the set's mean minus the
    emulator, uncertain by sigma / sqrt(m). Levels of the same boxes (several nu) are
    strongly correlated, so each level's error is counted sqrt(L) times larger, L the
    levels of its boxes (as if fully correlated: one set of boxes counts once).

    The offset is itself emulated: an :class:`~bullseye.stats.emulator.Emulator` fitted to
    these differences over (Omega_m, sigma8, b), its degree and its inadequacy tau chosen
    per component by leave-one-out, as the grid's (one anchor node: a constant or a line
    in ln b; several: lines in ln Omega_m and ln sigma8 too, and higher degrees where
    leave-one-out asks for them). The prediction is the base emulator's plus the offset;
    the offset's inadequacy joins the stated error in quadrature, and its statistical
    error, the level's, is :meth:`level_variance`: in units of one box's covariance, the
    same for every estimate (:func:`posterior_summary` adds it to the data's). Outside
    the anchors' hull the offset extrapolates and that error grows with the design.

    Fixed-amplitude initial conditions (Angulo & Pontzen 2016, MNRAS 462, L1) would
    shrink the level's scatter instead, at the price of a second grid.

    Attributes
    ----------
    base : Emulator
        The fit to the grid's node means.
    offset : Emulator
        The fit to the levels' differences (component units).
    box_variance : (d,) ndarray
        One box's variance per component (the pooled covariance's diagonal): the unit of
        :meth:`level_variance`.
    """

    base: Emulator
    offset: Emulator
    box_variance: np.ndarray

    @classmethod
    def fit(cls, base, params, groups, grid_counts, boxes, box_variance):
        """The offset of ``base`` from independent levels.

        Parameters
        ----------
        base : Emulator
        params : (k, 3) array
            Omega_m, sigma8 and mean measured b of each level.
        groups : list of (m_i, d) arrays
            Each level's summary vectors.
        grid_counts : (k,) int
            The grid's own boxes at each level's node (0 off the grid).
        boxes : sequence of hashable
            Per level, the name of the boxes it was measured on.
        box_variance : (d,) array
        """
        params = np.asarray(params, dtype=np.float64)
        means, errors, counts = node_means(groups)
        grid_counts = np.asarray(grid_counts, dtype=np.float64)[:, None]
        predicted, _ = base.predict(params)
        shrink = counts / (counts + grid_counts)
        residual = (means - predicted) * shrink
        # spread / sqrt(m + g): the pooled level's error (errors are spread / sqrt(m))
        levels = np.array([sum(b == other for other in boxes) for b in boxes], dtype=np.float64)
        error = errors * np.sqrt(counts / (counts + grid_counts)) * np.sqrt(levels)[:, None]
        residual = np.where(np.isfinite(error) & (error > 0), residual, np.nan)
        offset = Emulator.fit(
            params,
            residual,
            np.where(np.isfinite(residual), error, np.nan),
            names=list(base.names),
            parameter_names=list(base.parameter_names),
        )
        return cls(base, offset, np.asarray(box_variance, dtype=np.float64))

    @property
    def names(self):
        return self.base.names

    @property
    def parameter_names(self):
        return self.base.parameter_names

    def predict(self, params):
        """The base emulator's mean plus the offset, and the stated error: the base's and
        the offset's in quadrature, less the part from the levels' own noise (that is
        :meth:`level_variance`, which enters the likelihood's covariance)."""
        mean, sigma, _ = self.predict_with_level(params)
        return mean, sigma

    def predict_with_level(self, params):
        """:meth:`predict`'s mean and error and :meth:`level_variance` at once: the
        offset's node-error variance, which both need, is computed once (on the
        posterior's grid it is a sixth of the emulator's time)."""
        mean, sigma = self.base.predict(params)
        shift, offset_sigma = self.offset.predict(params)
        noise = self.offset.node_error_variance(params)
        sigma = np.sqrt(sigma**2 + np.maximum(offset_sigma**2 - noise, 0.0))
        return mean + shift, sigma, np.mean(noise / self.box_variance, axis=1)

    def level_variance(self, params):
        """h at each parameter point (m,): the offset's variance from the levels' own noise
        (:meth:`~bullseye.stats.emulator.Emulator.node_error_variance`) over one box's,
        averaged over components; the level's covariance is h times one box's (1 / (m + g)
        at an anchor node of one set of boxes). What the offset's misfit adds is in the
        stated error instead (:meth:`predict`)."""
        noise = self.offset.node_error_variance(params)
        return np.mean(noise / self.box_variance, axis=1)


def _nanstd(group):
    group = np.asarray(group, dtype=np.float64)
    out = np.full(group.shape[1], math.nan)
    for j in range(group.shape[1]):
        column = group[:, j][np.isfinite(group[:, j])]
        if len(column) > 1:
            out[j] = column.std(ddof=1)
    return out


#: Emulator predictions (with an anchored emulator's level variances) by emulator and
#: parameter chunk: every data set of a calibration is evaluated on the same grid, so its
#: emulator is evaluated once per grid. Keyed by the emulator object itself (weakly): a key
#: by ``id()`` would hand a new emulator that reuses a collected one's id the old one's
#: predictions.
_PREDICTIONS = weakref.WeakKeyDictionary()
#: The level variances of an emulator without ``predict_with_level``, the same way.
_LEVELS = weakref.WeakKeyDictionary()


def _cached(store, emulator, method):
    """``method`` (params -> array) remembered per parameter chunk in ``store[emulator]``."""
    cache = store.setdefault(emulator, {})

    def call(params):
        params = np.ascontiguousarray(params, dtype=np.float64)
        key = (params.shape, hashlib.sha1(params.tobytes()).hexdigest())
        if key not in cache:
            if len(cache) > 64:  # a few grids (priors, fixed b) at most; forget the oldest
                cache.pop(next(iter(cache)))
            cache[key] = method(params)
        return cache[key]

    return call


def _cached_predict(emulator):
    """``emulator.predict``, remembered; one evaluation with the level where it has one."""
    if not hasattr(emulator, "predict_with_level"):
        return _cached(_PREDICTIONS, emulator, emulator.predict)
    evaluate = _cached(_PREDICTIONS, emulator, emulator.predict_with_level)
    return lambda params: evaluate(params)[:2]


def _cached_level(emulator):
    """``emulator.level_variance``, remembered; from the prediction's evaluation where the
    emulator has ``predict_with_level``."""
    if not hasattr(emulator, "predict_with_level"):
        return _cached(_LEVELS, emulator, emulator.level_variance)
    evaluate = _cached(_PREDICTIONS, emulator, emulator.predict_with_level)
    return lambda params: evaluate(params)[2]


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
        With an anchored model the covariance is C (1 / m + h), h the level's
        (:meth:`AnchoredEmulator.level_variance` at each grid point).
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
    axes = model.axes(priors, points)
    level = getattr(model.emulator, "level_variance", None)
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
        level=None if level is None else _cached_level(model.emulator),
    )
    grid = {name: posterior.mesh(name) for name in PARAMETERS}
    # f of the Omega_m axis, spread over the grid as the axis is (the same values)
    others = tuple(i for i, name in enumerate(posterior.axes) if name != "omega_m")
    f_axis = growth_rate(posterior.axes["omega_m"], model.background)
    f = np.broadcast_to(np.expand_dims(f_axis, others), posterior.log_post.shape)
    values = {"f": f, "f_sigma8": f * grid["sigma8"], **grid}
    summary = {q: posterior.summarize(values[q]) for q in QUANTITIES}
    return (summary, posterior, values) if full else summary
