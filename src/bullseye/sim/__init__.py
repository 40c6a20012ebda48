"""Stage 1, simulation: cosmology and linear spectrum, 2LPT initial conditions, the
particle-mesh N-body engine and its cloud-in-cell kernels, and the particle state
(:class:`~bullseye.sim.snapshot.Snapshot`) they produce."""
