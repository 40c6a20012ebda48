"""The settings of the Lagrangian tagging (:mod:`.lagrangian`) that a config names, in a module
of their own so that reading a study's config does not import the tagging's kernels (numba,
the PM's force: half a second a command that never tags)."""

#: The tagging kernels of :func:`bullseye.tracers.lagrangian.tagging_field`; the first is the
#: default.
TAGGING_KERNELS = ("cic", "painted", "gaussian", "grid")

#: Default radius of the ``"gaussian"`` tagging kernel, Mpc/h: the paper's R = 1 Mpc at h = 2/3.
PAPER_TAGGING_RADIUS = 2.0 / 3.0
