"""Stage 6, inference: Omega_0 and the growth rate from the Bull's Eye statistics.

A calibration grid of simulated studies (:mod:`.grid`), the per-realization summary
vectors of a study (:mod:`.summaries`), the calibration file (:mod:`.calibration`), the
posterior of a data set (:mod:`.estimate`) and the held-out validation (:mod:`.validate`).
"""
