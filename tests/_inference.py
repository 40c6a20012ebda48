"""Shared test data of tests/inference/."""

#: The tiny calibration grid of the chain and robustness tests: the tiny preset's 48^3
#: boxes, 3 Omega_m x 2 sigma8 x 3 realizations, tagged at nu = 1; one held-out node.
TINY_GRID = """
preset = "tiny"

[slices]
spaces = ["redshift"]

[statistics]
filling_factors = [0.05, 0.1, 0.15, 0.2]

[grid]
omega_m = [0.3, 0.6, 1.0]
sigma8 = [0.8, 1.0]
nu = [1.0]
realizations = 3

[held_out]
omega_m = [0.45]
sigma8 = [0.9]
b = [1.5]
realizations = 2
"""
