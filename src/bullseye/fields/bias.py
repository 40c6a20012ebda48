"""The measured bias of a tagged field, and the nu of a target bias.

The tags themselves (Thomas et al. 2003, sec. 2: the particles whose CIC-smoothed
initial density lies nu sigma above the mean) are the ``lagrangian`` tracer kind,
:mod:`bullseye.tracers.lagrangian` (tracers come before fields in the data flow);
their names are re-exported here, where the tag files and the bias live.

The bias is measured on the final real-space meshes: b = sigma8(tagged) /
sigma8(all), sigma8 from the window-deconvolved power with the tagged set's
Poisson noise removed, and b = sqrt(P_tagged / P_all) over the modes below a
k_max (default :func:`bias_k_max`: 0.1 h/Mpc, or the lowest shells of a small
box). The full particle set is not noise-subtracted: it started on a lattice,
and its noise is far below Poisson at low k.

The one definition of b for the estimators (issue 25) is the cross power,
b = P_tm / P_mm over the same modes (:func:`cross_bias`): the tracers' noise does
not correlate with the matter, so it needs no noise model, where the auto-power
b_power does (and b_sigma8, on the nonlinear field, differs from it by 5-12%).
It is recorded beside b_sigma8 as ``b_cross``.
"""

import h5py
import numpy as np
import scipy.optimize

from .._errors import BullseyeError
from .._io import HDF5_WRITE, atomic_path, create_checked, open_hdf5, read_dataset
from ..sim.cosmology import tophat_window
from ..tracers.lagrangian import (  # noqa: F401  (re-exported: the names users know)
    PAPER_TAGGING_RADIUS,
    TAGGING_KERNELS,
    _cic_window,
    _lagrangian_cells,
    tag_particles,
    tagging_field,
)
from ..tracers.registry import make_tracers


def sigma8_of_mesh(delta, box_size, n_particles=None, window="cic"):
    """sigma8 of a periodic density mesh: the rms in top-hat spheres of 8 Mpc/h.

    sigma8^2 = (1/V) sum_k P(k) W(8k)^2 over the modes up to the Nyquist
    frequency (W the top-hat transform), P window-deconvolved and, when
    ``n_particles`` is given, with the Poisson noise of that many particles removed.

    Parameters
    ----------
    delta : (n, n, n) array
        Density contrast.
    box_size : float
        Mpc/h.
    n_particles : int, optional
        Particles painted into ``delta``, to remove their shot noise.
    window : {"cic", None}
        Mass-assignment window to divide out.

    Returns
    -------
    float
        sigma8 (dimensionless).
    """
    from .multipoles import mode_power

    modes = mode_power(
        delta,
        box_size,
        n_particles=n_particles,
        subtract_shot_noise=n_particles is not None,
        window=window,
    )
    return float(_sigma8_from_modes(modes, box_size))


def _sigma8_from_modes(modes, box_size):
    w = tophat_window(8.0 * modes["k"])
    # each stored weight-1 mode stands for itself and its conjugate partner
    variance = np.sum(2 * modes["weight"] * modes["power"] * w**2) / float(box_size) ** 3
    return np.sqrt(max(variance, 0.0))


def bias_k_max(box_size):
    """The default upper end of the low-k power ratio b = sqrt(P_tagged / P_all), h/Mpc.

    k_max = max(0.1 h/Mpc, 1.5 k_f), k_f = 2 pi / L the fundamental mode. 0.1
    h/Mpc keeps the ratio on linear scales, where a Lagrangian bias is scale
    independent. A box under 30 pi = 94.2 Mpc/h (the tiny preset's 64 Mpc/h)
    has fewer modes below 0.1 h/Mpc than its lowest shell, and one under
    2 pi / 0.1 = 62.8 Mpc/h none at all, so it takes that shell instead: the
    modes up to 1.5 k_f, those of |k| = k_f and sqrt(2) k_f (18 modes, 9
    independent). The one rule of ``bullseye bias`` and ``bullseye run``.

    Parameters
    ----------
    box_size : float
        Box side, Mpc/h.

    Returns
    -------
    float
        k_max in h/Mpc.
    """
    box = float(box_size)
    if not box > 0:
        raise BullseyeError(f"box size must be positive Mpc/h, got {box_size}")
    return max(0.1, 1.5 * 2 * np.pi / box)


def _low_k_power(modes, k_max):
    low = modes["k"] <= k_max
    if not low.any():
        raise BullseyeError(f"no Fourier mode below k_max = {k_max} h/Mpc in this box")
    return np.sum(modes["weight"][low] * modes["power"][low])


def bias_from_meshes(delta_all, delta_tagged, box_size, n_tagged=None, k_max=None, window="cic"):
    """b = sigma8(tagged) / sigma8(all) and sqrt(P_tagged / P_all) below ``k_max``.

    Parameters
    ----------
    delta_all, delta_tagged : (n, n, n) arrays
        Density contrast of all and of the tagged particles.
    box_size : float
        Mpc/h.
    n_tagged : int, optional
        Tagged particles painted, to remove their Poisson noise.
    k_max : float, optional
        Upper end of the low-k power ratio, h/Mpc (modes with |k| <= k_max);
        default :func:`bias_k_max` of the box.
    window : {"cic", None}
        Mass-assignment window to divide out.

    Returns
    -------
    b_sigma8, b_power : float
    """
    from .multipoles import mode_power

    all_modes = mode_power(delta_all, box_size, window=window)
    tagged = mode_power(
        delta_tagged,
        box_size,
        n_particles=n_tagged,
        subtract_shot_noise=n_tagged is not None,
        window=window,
    )
    k_max = bias_k_max(box_size) if k_max is None else float(k_max)
    b_sigma8 = _sigma8_from_modes(tagged, box_size) / _sigma8_from_modes(all_modes, box_size)
    ratio = _low_k_power(tagged, k_max) / _low_k_power(all_modes, k_max)
    return float(b_sigma8), float(np.sqrt(max(ratio, 0.0)))


def cross_bias_from_modes(matter, tracer, k_max):
    """b = P_tm / P_mm over the modes with |k| <= ``k_max`` (h/Mpc), and its error.

    ``matter`` and ``tracer`` are :func:`bullseye.fields.multipoles.mode_power` dicts of
    the same mesh geometry (window-deconvolved ``delta_k``). The sums run over the stored
    rfft modes, each weighted by its share of an independent mode, so that
    b = sum w Re(t m*) / sum w |m|^2 (Mpc/h)^3 / (Mpc/h)^3. The tracer's noise
    (stochasticity and shot noise) is uncorrelated with the matter field, so it averages
    out of the cross power: no noise model is subtracted.

    The error holds the matter modes fixed (b is defined on the box's own modes, so their
    sample variance cancels): with the residual r = t - b m of power N per mode,
    var(b) = N / (2 sum w |m|^2), N estimated as sum w |r|^2 / sum w.
    """
    low = matter["k"] <= k_max
    if not low.any():
        raise BullseyeError(f"no Fourier mode below k_max = {k_max} h/Mpc in this box")
    m, t, w = matter["delta_k"][low], tracer["delta_k"][low], matter["weight"][low]
    auto = np.sum(w * (m.real**2 + m.imag**2))
    b = np.sum(w * (t.real * m.real + t.imag * m.imag)) / auto
    r = t - b * m
    noise = np.sum(w * (r.real**2 + r.imag**2)) / np.sum(w)
    return float(b), float(np.sqrt(noise / (2 * auto)))


def cross_bias(delta_matter, delta_tracer, box_size, k_max=None, window="cic"):
    """The one definition of the tracers' linear bias: b = P_tm / P_mm at k <= k_max.

    The cross power of tracers and matter is free of the tracers' shot noise, which
    the auto-power ratio sqrt(P_tt / P_mm) needs subtracted (and which, for sparse
    tracers such as galaxies at 1e-4 to 1e-3 (h/Mpc)^3, dominates it). It is the
    large-scale bias of the standard estimator (e.g. Seljak 2009, PRL 102, 021302;
    Baldauf et al. 2010, PRD 81, 063531), reported beside b_sigma8.

    Parameters
    ----------
    delta_matter, delta_tracer : (n, n, n) arrays
        Density contrast of the matter (all particles) and of the tracers, on the same
        mesh, in the same space.
    box_size : float
        Mpc/h.
    k_max : float, optional
        Upper end, h/Mpc (modes with |k| <= k_max); default :func:`bias_k_max` of the box.
    window : {"cic", None}
        Mass-assignment window to divide out (the same for both meshes).

    Returns
    -------
    b_cross, b_cross_error : float
        Dimensionless; the error holds the matter modes fixed (:func:`cross_bias_from_modes`).
    """
    from .multipoles import mode_power

    k_max = bias_k_max(box_size) if k_max is None else float(k_max)
    matter = mode_power(delta_matter, box_size, window=window, k_max=k_max)
    tracer = mode_power(delta_tracer, box_size, window=window, k_max=k_max)
    return cross_bias_from_modes(matter, tracer, k_max)


class _BiasMeter:
    """Measures b for many tag sets of one snapshot, painting the full mesh once;
    ``k_max`` (h/Mpc) None is :func:`bias_k_max` of the box."""

    def __init__(self, snapshot, cell_size=None, k_max=None, subtract_shot_noise=True):
        from .mesh import snapshot_mesh
        from .multipoles import mode_power

        self.snapshot = snapshot
        self.cell_size = cell_size
        self.k_max = bias_k_max(snapshot.box_size) if k_max is None else float(k_max)
        self.subtract = subtract_shot_noise
        mesh, _ = snapshot_mesh(snapshot, "real", "z", cell_size=cell_size)
        modes = mode_power(mesh, snapshot.box_size)
        self.sigma8_all = _sigma8_from_modes(modes, snapshot.box_size)
        self.power_all = _low_k_power(modes, self.k_max)
        self.modes_all = modes

    def cross(self, tags):
        """(b_cross, its error) of the tagged particles: :func:`cross_bias` on these meshes."""
        from .mesh import snapshot_mesh
        from .multipoles import mode_power

        mesh, _ = snapshot_mesh(self.snapshot, "real", "z", tags=tags, cell_size=self.cell_size)
        tracer = mode_power(mesh, self.snapshot.box_size)
        return cross_bias_from_modes(self.modes_all, tracer, self.k_max)

    def __call__(self, tags):
        from .mesh import snapshot_mesh

        n_tagged = int(np.count_nonzero(tags))
        mesh, _ = snapshot_mesh(self.snapshot, "real", "z", tags=tags, cell_size=self.cell_size)
        return self.of_mesh(mesh, n_tagged)

    def of_positions(self, position):
        """b of points at ``position`` (Mpc/h; e.g. a tracer set) on the same mesh."""
        from .mesh import density_contrast, mesh_size

        n = mesh_size(self.snapshot, self.cell_size)
        mesh = density_contrast(position, self.snapshot.box_size, n)
        return self.of_mesh(mesh, len(position))

    def of_mesh(self, mesh, n_tagged):
        from .multipoles import mode_power

        modes = mode_power(
            mesh,
            self.snapshot.box_size,
            n_particles=n_tagged,
            subtract_shot_noise=self.subtract,
        )
        b_sigma8 = _sigma8_from_modes(modes, self.snapshot.box_size) / self.sigma8_all
        b_power = np.sqrt(max(_low_k_power(modes, self.k_max) / self.power_all, 0.0))
        return float(b_sigma8), float(b_power), n_tagged


def measure_bias(snapshot, tags, nu=None, cell_size=None, k_max=None, subtract_shot_noise=True):
    """The bias of a tagged subset on the final real-space meshes.

    Parameters
    ----------
    snapshot : Snapshot
        The particles.
    tags : (N,) bool
        The tagged subset.
    nu : float, optional
        Threshold the tags came from, reported back.
    cell_size : float, optional
        Mesh cell, Mpc/h; default the particle grid.
    k_max : float, optional
        Upper end of the power ratio, h/Mpc; default :func:`bias_k_max` of the box.
    subtract_shot_noise : bool
        Remove the tagged set's Poisson noise (default yes).

    Returns
    -------
    dict
        ``tagged_fraction``, ``nu``, ``b_sigma8`` (sigma8 ratio), ``b_power``
        (sqrt of the power ratio below ``k_max``), ``b_cross`` and ``b_cross_error``
        (P_tagged,all / P_all,all below ``k_max``, :func:`cross_bias`: free of shot noise,
        so the same whether or not it is subtracted), ``k_max`` (h/Mpc), ``n_tagged``.
    """
    meter = _BiasMeter(snapshot, cell_size, k_max, subtract_shot_noise)
    b_sigma8, b_power, n_tagged = meter(tags)
    b_cross, b_cross_error = meter.cross(tags)
    return {
        "tagged_fraction": n_tagged / snapshot.n_particles,
        "nu": np.nan if nu is None else float(nu),
        "b_sigma8": b_sigma8,
        "b_power": b_power,
        "b_cross": b_cross,
        "b_cross_error": b_cross_error,
        "k_max": meter.k_max,
        "n_tagged": n_tagged,
    }


def measure_tracer_bias(snapshot, tracers, cell_size=None, k_max=None, subtract_shot_noise=True):
    """The bias of a tracer set against all particles of its parent snapshot.

    As :func:`measure_bias`, for tracers that need not be particles of the snapshot
    (a :class:`~bullseye.tracers.tracer_set.TracerSet`, e.g. HOD galaxies): the tracers
    are painted on the snapshot's mesh and their Poisson noise 1/n is removed.

    Parameters
    ----------
    snapshot : Snapshot
        The parent particles.
    tracers : TracerSet
        Positions in Mpc/h, in the snapshot's box.
    cell_size, k_max, subtract_shot_noise
        As :func:`measure_bias` (Mpc/h, h/Mpc).

    Returns
    -------
    dict
        ``tracer_density`` ((h/Mpc)^3), ``b_sigma8``, ``b_power``, ``k_max`` (h/Mpc),
        ``n_tracers``.
    """
    if tracers.n_tracers == 0:
        raise BullseyeError("the tracer set is empty: no bias to measure")
    meter = _BiasMeter(snapshot, cell_size, k_max, subtract_shot_noise)
    b_sigma8, b_power, n = meter.of_positions(tracers.position)
    return {
        "tracer_density": tracers.number_density,
        "b_sigma8": b_sigma8,
        "b_power": b_power,
        "k_max": meter.k_max,
        "n_tracers": n,
    }


#: Lowest nu of the search when b is below that of nu = 0 (b of nu = -1.5 is near 1).
LOW_BIAS_NU = -1.5


def find_nu_for_bias(
    snapshot,
    target_bias,
    kernel="cic",
    smoothing_radius=None,
    cell_size=None,
    nu_range=(0.0, 3.0),
    k_max=None,
):
    """The threshold nu whose tags give b = sigma8(tagged)/sigma8(all) = ``target_bias``.

    b rises with nu (rarer peaks cluster more); the root is found by Brent's
    method to 1e-3 in nu, painting the tagged mesh once per trial. Each trial
    is measured as :func:`measure_bias` measures, at the same ``k_max``.

    Parameters
    ----------
    snapshot : Snapshot
        With ``delta_linear``.
    target_bias : float
        Wanted b (the paper's is 1.8).
    kernel : {"cic", "painted", "gaussian", "grid"}
        The tagging field (:func:`tagging_field`); default the CIC window of one cell.
    smoothing_radius : float, optional
        Radius of the ``"gaussian"`` kernel, Mpc/h.
    cell_size : float, optional
        Mesh cell, Mpc/h.
    nu_range : (float, float)
        Search interval for nu; at the default, a target below the b of nu = 0 is
        searched for down to :data:`LOW_BIAS_NU`.
    k_max : float, optional
        Upper end of the power ratio, h/Mpc; default :func:`bias_k_max` of the
        box. The search matches b_sigma8; a box with no mode below ``k_max``
        is refused here as in :func:`measure_bias`.

    Returns
    -------
    float
        nu.
    """
    target = float(target_bias)
    if not target > 0:
        raise BullseyeError(f"target bias must be positive, got {target_bias}")
    field = tagging_field(snapshot, kernel, smoothing_radius)
    mean, std = field.mean(), field.std()
    cells = _lagrangian_cells(snapshot, field.shape[0])
    flat = field.ravel()
    meter = _BiasMeter(snapshot, cell_size, k_max)

    def excess(nu):
        tags = (flat > mean + nu * std)[cells]
        if not tags.any():
            raise BullseyeError(f"nu = {nu:.3g} tags no particle")
        return meter(tags)[0] - target

    lo, hi = (float(v) for v in nu_range)
    f_lo, f_hi = excess(lo), excess(hi)
    if f_lo > 0 and lo == 0.0 and nu_range == (0.0, 3.0):
        # A b below that of nu = 0 (about 1.35 at the paper's cell): tag also part of the
        # underdense particles. The default interval is tried first, so every b it
        # reaches gets the nu it always did.
        lo = LOW_BIAS_NU
        f_lo = excess(lo)
    if f_lo * f_hi > 0:
        raise BullseyeError(
            f"b = {target} is outside the range {f_lo + target:.3g} to {f_hi + target:.3g} "
            f"reached for nu in [{lo}, {hi}]"
        )
    return float(scipy.optimize.brentq(excess, lo, hi, xtol=1e-3))


def draw_tracers(snapshot, kind, seed=0, number_density=None, halos=None, target_bias=0.0,
                 **params):  # fmt: skip
    """:func:`bullseye.tracers.registry.make_tracers`, with a Lagrangian target bias.

    The one entry of the CLI and the study. A ``lagrangian`` draw with ``target_bias``
    > 0 is tagged at the nu whose b_sigma8 equals it (:func:`find_nu_for_bias`, on the
    full tags; the random subsample keeps b in expectation) and records both in its
    provenance (``target_bias``, ``nu``). Measuring b needs the final meshes, which is
    why this lives here and not in the tracers stage.

    Parameters
    ----------
    snapshot, kind, seed, number_density, halos, **params
        As :func:`~bullseye.tracers.registry.make_tracers` (n_g in (h/Mpc)^3).
    target_bias : float
        Wanted b (``lagrangian`` only); 0 is off.

    Returns
    -------
    TracerSet
    """
    target = float(target_bias or 0.0)
    if target:
        if kind != "lagrangian":
            raise BullseyeError(f"a target bias is for lagrangian tracers, not {kind!r}")
        if "nu" in params:
            raise BullseyeError("give nu or a target bias, not both")
        params["nu"] = find_nu_for_bias(
            snapshot, target, kernel=params.get("kernel", "cic"),
            smoothing_radius=params.get("radius"),
        )  # fmt: skip
    tracers = make_tracers(snapshot, kind, seed, number_density, halos, **params)
    if target:
        tracers.provenance["target_bias"] = target
    return tracers


# --- tag files -------------------------------------------------------------------


def write_tags(path, ids, tags):
    """Write per-particle tags keyed by id to HDF5 (datasets ``id`` uint64, ``tagged`` bool)."""
    ids = np.asarray(ids, dtype=np.uint64)
    tags = np.asarray(tags, dtype=bool)
    if ids.shape != tags.shape or ids.ndim != 1:
        raise BullseyeError(f"ids {ids.shape} and tags {tags.shape} must be matching 1-D arrays")
    with atomic_path(path) as tmp, h5py.File(tmp, "w", **HDF5_WRITE) as f:
        create_checked(f, "id", ids)  # fletcher32 checksums, checked by read_tags
        create_checked(f, "tagged", tags)
        f.attrs["description"] = "bullseye particle tags: tagged[i] belongs to particle id[i]"


def read_tags(path, ids):
    """Tags for the particles ``ids`` from a tag file (see :func:`write_tags`).

    Every id must appear in the file exactly once; the file may hold more.

    Returns
    -------
    (len(ids),) bool
        In the order of ``ids``.
    """
    with open_hdf5(path, "an HDF5 tag file") as f:
        if "id" not in f or "tagged" not in f:
            raise BullseyeError(f"{path}: a tag file needs datasets 'id' and 'tagged'")
        file_ids = read_dataset(f, "id", path).astype(np.uint64)
        file_tags = read_dataset(f, "tagged", path)
    if file_ids.ndim != 1 or file_tags.shape != file_ids.shape:
        raise BullseyeError(
            f"{path}: id {file_ids.shape} and tagged {file_tags.shape} must be matching 1-D arrays"
        )
    if file_tags.dtype != bool:
        if not np.all(np.isin(file_tags, (0, 1))):
            raise BullseyeError(f"{path}: tagged must hold booleans (0 or 1)")
        file_tags = file_tags.astype(bool)
    order = np.argsort(file_ids, kind="stable")
    sorted_ids = file_ids[order]
    if len(sorted_ids) > 1 and np.any(sorted_ids[1:] == sorted_ids[:-1]):
        raise BullseyeError(f"{path}: some particle ids appear more than once")
    ids = np.asarray(ids, dtype=np.uint64)
    where = np.searchsorted(sorted_ids, ids)
    found = where < len(sorted_ids)
    found[found] = sorted_ids[where[found]] == ids[found]
    if not found.all():
        missing = ids[~found]
        raise BullseyeError(
            f"{path}: {len(missing)} particle id(s) have no tag, e.g. id {int(missing[0])}"
        )
    return file_tags[order][where]


def select_tags(
    snapshot, biased=False, tags_file=None, nu=1.0, kernel="cic", smoothing_radius=None
):
    """The tags a command asks for: None (all particles), from a file, or by threshold.

    A tag file (keyed by particle id) wins over thresholding, and implies the
    biased field; otherwise ``biased`` tags by :func:`tag_particles` with the
    tagging ``kernel`` (default ``"cic"``) and, for ``"gaussian"``, its
    ``smoothing_radius`` in Mpc/h.
    """
    if tags_file is not None:
        return read_tags(tags_file, snapshot.id)
    if biased:
        return tag_particles(snapshot, nu=nu, kernel=kernel, smoothing_radius=smoothing_radius)
    return None
