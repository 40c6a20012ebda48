"""Synthetic fields for tests, importable from every folder (tests/conftest.py puts tests/ on
the path)."""

import numpy as np

from bullseye.fields.multipoles import DAMPING


def gaussian_field(n, box, power, axis=2, seed=0, fixed_amplitude=False):
    """A periodic field whose modes have mean |delta_k|^2 / V = power(k, mu^2) (Mpc/h)^3.

    With ``fixed_amplitude`` every mode has exactly that power (random phases only)."""
    k = 2 * np.pi * np.fft.fftfreq(n, box / n)
    kh = 2 * np.pi * np.fft.rfftfreq(n, box / n)
    components = [k[:, None, None], k[None, :, None], kh[None, None, :]]
    k2 = sum(c**2 for c in components)
    k2[0, 0, 0] = 1.0
    mu2 = components[axis] ** 2 / k2
    noise = np.fft.rfftn(np.random.default_rng(seed).normal(size=(n, n, n)))
    if fixed_amplitude:
        noise *= n**1.5 / np.abs(noise)
    modes = noise * np.sqrt(power(np.sqrt(k2), mu2) * n**3 / box**3)
    modes[0, 0, 0] = 0
    return np.fft.irfftn(modes, s=(n, n, n), axes=(0, 1, 2))


def kaiser_power(beta, sigma_p=0.0, damping="lorentzian", shape=lambda k: 3000.0 + 0 * k):
    return lambda k, mu2: (
        shape(k) * (1 + beta * mu2) ** 2 * DAMPING[damping](k * k * mu2 * sigma_p**2)
    )
