"""Lagrangian tags: particles whose initial density exceeds a threshold (the ``lagrangian`` kind).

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

The tags are a tracer kind (:mod:`bullseye.tracers.registry`): :data:`KIND` selects
the tagged particles, which the registry subsamples to a number density. Measuring
the tags' bias, and the nu of a target bias, needs the final meshes and their power
(:mod:`bullseye.fields.bias`, a later stage).
"""

import numpy as np

from .._errors import BullseyeError
from .._fft import irfftn, rfftn, wavenumbers
from ..sim._cic_reference import readout
from ..sim.ic import lpt_displacements
from ..sim.pm import _lpt_state, _MeshForce, lattice_positions
from .kind import TracerKind
from .tagging import PAPER_TAGGING_RADIUS, TAGGING_KERNELS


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


def _select(snapshot, nu, kernel, radius):
    """The ``lagrangian`` kind's selection: :func:`tag_particles` (radius in Mpc/h)."""
    return tag_particles(snapshot, nu=nu, kernel=kernel, smoothing_radius=radius)


#: The ``lagrangian`` tracer kind (:mod:`bullseye.tracers.registry`).
KIND = TracerKind(
    "lagrangian",
    _select,
    {"nu": 1.0, "kernel": "cic", "radius": None},
    units={"nu": "sigma of the tagging field", "kernel": "", "radius": "Mpc/h"},
    description="Lagrangian tags: initial density above nu sigma (Thomas et al. 2003)",
)
