"""Bias by Lagrangian tagging, and the measured bias of the tagged field.

Thomas et al. (2003, sec. 2) tag the particles whose initial density "on a
scale of R = 1 Mpc (Cloud in Cell smoothing)" lies 1 sigma above the mean, and
use only those for the final (biased) density field. R = 1 Mpc is the
half-width of a CIC cloud on the paper's 2 Mpc mesh, so the default tagging
field is the linear density as a PM code sees it at the start. The tagging
kernels (``kernel``, :data:`TAGGING_KERNELS`; docs/fields.md):

- ``"cic"`` (default): ``ic/delta_linear`` times the CIC assignment window of
  one Lagrangian cell, W(k) = prod_i sinc^2(k_i dx / 2), dx = L / n. The stored
  delta_linear is a point sample with full power up to the Nyquist frequency,
  not a cell average, so the window is what makes it "CIC-smoothed".
- ``"painted"``: the 2LPT particles at ``a_start`` painted exactly as the PM's
  first force evaluation paints them (:class:`bullseye.sim.pm._MeshForce`,
  mesh factor 1), read back by CIC at each particle's own ``a_start``
  position, divided by D1(a_start). Only for bullseye's own runs.
- ``"gaussian"``: delta_linear smoothed by exp(-r^2 / 2 R^2), R in Mpc/h
  (default :data:`PAPER_TAGGING_RADIUS`, the paper's 1 Mpc at h = 2/3).
- ``"grid"``: delta_linear as stored (the point samples).

Each field is given on the Lagrangian grid, sigma is its rms (over the grid,
which is over the particles), and a particle is tagged where the field exceeds
mean + nu sigma. A particle with id i*n^2 + j*n + k reads cell (i, j, k).

The bias is measured on the final real-space meshes: b = sigma8(tagged) /
sigma8(all), sigma8 from the window-deconvolved power with the tagged set's
Poisson noise removed, and b = sqrt(P_tagged / P_all) over the modes below a
k_max (default :func:`bias_k_max`: 0.1 h/Mpc, or the lowest shells of a small
box). The full particle set is not noise-subtracted: it started on a lattice,
and its noise is far below Poisson at low k.
"""

import h5py
import numpy as np
import scipy.optimize

from .._errors import BullseyeError
from .._fft import irfftn, rfftn, wavenumbers
from .._io import HDF5_WRITE, atomic_path, create_checked, read_dataset
from ..sim.cosmology import tophat_window

#: The tagging kernels of :func:`tagging_field`; the first is the default.
TAGGING_KERNELS = ("cic", "painted", "gaussian", "grid")

#: Default radius of the ``"gaussian"`` tagging kernel, Mpc/h: the paper's R = 1 Mpc at h = 2/3.
PAPER_TAGGING_RADIUS = 2.0 / 3.0


def tagging_field(snapshot, kernel="cic", smoothing_radius=None):
    """The initial density the tags are drawn from, on the Lagrangian grid.

    Parameters
    ----------
    snapshot : Snapshot
        Must carry ``delta_linear`` (linear density contrast at a = 1 on the
        Lagrangian grid); ``"painted"`` also needs the run attributes
        ``a_start`` and ``lpt_order`` and the snapshot's cosmology.
    kernel : {"cic", "painted", "gaussian", "grid"}
        How delta_linear is smoothed (module docstring): the CIC window of one
        Lagrangian cell (default), the PM's own paint at a_start, a Gaussian of
        radius ``smoothing_radius``, or not at all.
    smoothing_radius : float, optional
        Radius R of the ``"gaussian"`` kernel exp(-r^2 / 2 R^2), Mpc/h
        (periodic, in Fourier space); default :data:`PAPER_TAGGING_RADIUS`.
        Refused with any other kernel.

    Returns
    -------
    (n, n, n) float64
        The tagging field (dimensionless density contrast, linear theory at a = 1).
    """
    if kernel not in TAGGING_KERNELS:
        raise BullseyeError(
            f"unknown tagging kernel {kernel!r}: choose one of {', '.join(TAGGING_KERNELS)}"
        )
    if smoothing_radius is not None and kernel != "gaussian":
        raise BullseyeError(
            f"a smoothing radius belongs to the gaussian tagging kernel, not to {kernel!r}"
        )
    if snapshot.delta_linear is None:
        raise BullseyeError(
            "the snapshot has no initial conditions (ic/delta_linear): give tags from a file"
        )
    field = np.asarray(snapshot.delta_linear, dtype=np.float64)
    if kernel == "grid":
        return field
    if kernel == "painted":
        return _painted_field(snapshot)
    n = field.shape[0]
    if kernel == "cic":
        window = _cic_window(n, snapshot.box_size)
    else:
        radius = PAPER_TAGGING_RADIUS if smoothing_radius is None else float(smoothing_radius)
        if not radius >= 0:
            raise BullseyeError(f"smoothing radius must be >= 0 Mpc/h, got {smoothing_radius}")
        k = wavenumbers(n, snapshot.box_size)
        kh = wavenumbers(n, snapshot.box_size, real=True)
        k2 = k[:, None, None] ** 2 + k[None, :, None] ** 2 + kh[None, None, :] ** 2
        window = np.exp(-0.5 * k2 * radius**2)
    return irfftn(rfftn(field) * window, field.shape)


def _cic_window(n, box_size):
    """prod_i sinc^2(k_i dx / 2) on the half (rfft) grid of n^3 cells of side dx = L / n.

    The transform of one CIC cloud (a top hat of one cell convolved with itself,
    Hockney & Eastwood 1981, sec. 5-3): exactly 1 at k = 0, (2 / pi)^2 per axis at
    the Nyquist frequency.
    """
    dx = float(box_size) / n
    # numpy's sinc is sin(pi x) / (pi x): sinc(k dx / 2 pi) = sin(k dx / 2) / (k dx / 2)
    k = wavenumbers(n, box_size) * (dx / (2 * np.pi))
    kh = wavenumbers(n, box_size, real=True) * (dx / (2 * np.pi))
    w, wh = np.sinc(k) ** 2, np.sinc(kh) ** 2
    return w[:, None, None] * w[None, :, None] * wh[None, None, :]


def _painted_field(snapshot):
    """The ``"painted"`` tagging field (module docstring), (n, n, n) float64 in id order.

    The 2LPT displacements are rebuilt from the stored delta_linear, so they match
    the run's own to float32 rounding; from there the steps are the PM's: the
    float64 combination D1 psi1 + D2 psi2 stored in float32 (``_lpt_state``), the
    lattice paint on the mesh of :class:`_MeshForce` (half-cell shift for mesh
    factor 1), and the CIC read of that mesh at each particle's own position on the
    same shifted mesh (the reference readout, float64 weights).
    """
    from ..sim._cic_reference import readout
    from ..sim.ic import lpt_displacements
    from ..sim.pm import _lpt_state, _MeshForce, lattice_positions

    missing = [key for key in ("a_start", "lpt_order") if key not in snapshot.attrs]
    if missing:
        raise BullseyeError(
            f"tagging kernel 'painted' needs the run attribute(s) {', '.join(missing)} of a "
            f"bullseye simulation, which this {snapshot.source} snapshot lacks: use 'cic'"
        )
    a_start, lpt_order = float(snapshot.attrs["a_start"]), int(snapshot.attrs["lpt_order"])
    cosmology = snapshot.cosmology()
    n, box = snapshot.delta_linear.shape[0], float(snapshot.box_size)
    psi1, psi2 = lpt_displacements(snapshot.delta_linear, box, lpt_order)
    d1 = float(cosmology.growth(a_start))
    d2 = float(cosmology.growth2(a_start)) if lpt_order == 2 else 0.0
    # psi1 becomes the displacement at a_start as simulate() forms it (momentum unused).
    _lpt_state(psi1, psi2, d1, d2, 0.0, 0.0)
    force = _MeshForce(n, n, box, cosmology.omega_m)
    counts = force.density(psi1)  # one particle per cell on average
    # The lattice paint puts a particle at q + psi + shift on the mesh (_cic._lattice_geometry).
    positions = lattice_positions(psi1, n, box).astype(np.float64) + force.shift
    values = readout(counts.astype(np.float64), positions, box)
    return ((values - 1.0) / d1).reshape(n, n, n)


def _lagrangian_cells(snapshot, n):
    """Lagrangian grid index of each particle: its id less the snapshot's
    ``lagrangian_id_offset`` (imported Gadget runs usually count ids from 1)."""
    offset = int(snapshot.attrs.get("lagrangian_id_offset", 0))
    cells = np.asarray(snapshot.id).astype(np.int64) - offset
    if len(cells) and (cells.min() < 0 or cells.max() >= n**3):
        raise BullseyeError(
            f"particle ids less their offset {offset} span {cells.min()}..{cells.max()}, "
            f"outside the {n}^3 Lagrangian grid of ic/delta_linear"
        )
    return cells


def tag_particles(snapshot, nu=1.0, kernel="cic", smoothing_radius=None):
    """Tag the particles whose initial density exceeds ``nu`` standard deviations.

    Parameters
    ----------
    snapshot : Snapshot
        With ``delta_linear``.
    nu : float
        Threshold in units of the tagging field's standard deviation (about
        its mean); 1 tags 15.9% of a Gaussian field.
    kernel : {"cic", "painted", "gaussian", "grid"}
        The tagging field (:func:`tagging_field`); default the CIC window of one cell.
    smoothing_radius : float, optional
        Radius of the ``"gaussian"`` kernel, Mpc/h (:func:`tagging_field`).

    Returns
    -------
    (N,) bool
        True for tagged particles, in the snapshot's particle order.
    """
    nu = float(nu)
    if not np.isfinite(nu):
        raise BullseyeError(f"nu must be finite, got {nu}")
    field = tagging_field(snapshot, kernel, smoothing_radius)
    above = (field > field.mean() + nu * field.std()).ravel()
    return above[_lagrangian_cells(snapshot, field.shape[0])]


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

    def __call__(self, tags):
        from .mesh import snapshot_mesh
        from .multipoles import mode_power

        n_tagged = int(np.count_nonzero(tags))
        mesh, _ = snapshot_mesh(self.snapshot, "real", "z", tags=tags, cell_size=self.cell_size)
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
        (sqrt of the power ratio below ``k_max``), ``k_max`` (h/Mpc),
        ``n_tagged``.
    """
    meter = _BiasMeter(snapshot, cell_size, k_max, subtract_shot_noise)
    b_sigma8, b_power, n_tagged = meter(tags)
    return {
        "tagged_fraction": n_tagged / snapshot.n_particles,
        "nu": np.nan if nu is None else float(nu),
        "b_sigma8": b_sigma8,
        "b_power": b_power,
        "k_max": meter.k_max,
        "n_tagged": n_tagged,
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
    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise BullseyeError(f"{path}: no such file") from None
    except OSError as exc:
        raise BullseyeError(f"{path}: not an HDF5 tag file ({exc})") from None
    with f:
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
