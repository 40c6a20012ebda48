"""The shipped camb Planck 2018 transfer table and the ``camb_planck18`` spectrum."""

import importlib.util
import math
import sys
from importlib import resources
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from bullseye._errors import BullseyeError
from bullseye.sim import camb_table
from bullseye.sim.cosmology import Cosmology, bbks_transfer, planck18

TOOLS = Path(__file__).resolve().parents[2] / "tools"


def _stored_checks():
    with resources.as_file(resources.files("bullseye") / "data" / camb_table.TABLE) as path:
        with h5py.File(path, "r") as f:
            return f["k"][()], f["check_omega_m"][()], f["check_transfer"][()]


def test_table_matches_camb_at_its_midpoints_to_its_stated_error():
    # camb's own T at the Omega_m midpoints of the grid (stored beside the table, not used
    # by the interpolation): the bicubic spline's worst case. Stated error below 1e-3, so
    # that the spectrum's error (2x T's) stays under the 0.5% that moves sigma8-normalised
    # P by less than the 128^3 boxes' cosmic variance at k < 0.2 h/Mpc.
    k, omegas, camb_values = _stored_checks()
    stated = camb_table.max_interpolation_error()
    assert stated < 1e-3
    worst = max(
        np.max(np.abs(camb_table.camb_transfer(om, k) / t - 1))
        for om, t in zip(omegas, camb_values, strict=True)
    )
    assert worst <= stated * (1 + 1e-6)  # the same numbers: only rounding apart
    assert worst > 0  # the midpoints are not nodes: the check compares something


@pytest.mark.slow  # one camb run, 6-10 s on 2 cores
@pytest.mark.skipif(importlib.util.find_spec("camb") is None, reason="camb not installed")
def test_table_matches_a_fresh_camb_run_off_its_grid():
    # A point neither a node nor a midpoint; a cubic spline's error between nodes is at
    # most about its midpoint error, so 2x the stated error bounds it with room.
    sys.path.insert(0, str(TOOLS))
    try:
        import make_camb_transfer
    finally:
        sys.path.remove(str(TOOLS))
    omega_m = 0.2718
    fresh = make_camb_transfer.camb_transfer(omega_m)
    table = camb_table.camb_transfer(omega_m, make_camb_transfer.K)
    assert np.max(np.abs(table / fresh - 1)) < 2 * camb_table.max_interpolation_error()


def test_planck_shape_against_bbks_at_the_issues_level():
    # Issue 26: df/dGamma = +0.67 and "BBKS Gamma = 0.225 moves f by 0.01-0.04 against a
    # Planck-like shape". The camb table's best BBKS fit over 0.02-0.3 h/Mpc at Planck's
    # Omega_m = 0.31 is Gamma = 0.158, a shift of 0.67 x 0.067 = 0.045 in f: the issue's
    # upper end (docs/cosmology.md); 0.03-0.05 is asserted, 0 (BBKS itself) fails. It lies
    # near Sugiyama's (1995) Gamma = Omega_m h exp(-Omega_b (1 + sqrt(2h) / Omega_m)) (5%
    # here, 10% asserted: the fit's k range moves it), and BBKS with it follows camb to
    # 10% (baryon wiggles and suppression are not in BBKS; 6% measured).
    k = np.geomspace(0.02, 0.3, 40)
    transfer = planck18(0.31, 0.81).transfer(k)

    def misfit(gamma):
        return np.sum(np.log(transfer / bbks_transfer(k / gamma)) ** 2)

    gamma = minimize_scalar(misfit, bounds=(0.05, 1.0), method="bounded").x
    assert 0.03 <= 0.67 * (0.225 - gamma) <= 0.05
    h, omega_b = camb_table.PLANCK18_H, 0.02242 / camb_table.PLANCK18_H**2
    sugiyama = 0.31 * h * math.exp(-omega_b * (1 + math.sqrt(2 * h) / 0.31))
    assert gamma == pytest.approx(sugiyama, rel=0.1)
    assert np.max(np.abs(transfer / bbks_transfer(k / gamma) - 1)) < 0.1


def test_planck18_normalises_to_sigma8_and_rises_to_one_at_low_k():
    cosmology = planck18(0.4, 0.9)
    assert cosmology.sigma_r(8.0) == pytest.approx(0.9, rel=1e-9)
    assert cosmology.transfer(1e-5) == pytest.approx(1.0, abs=1e-4)
    t = cosmology.transfer(np.geomspace(1e-3, 100.0, 50))
    assert np.all(np.diff(t) < 0)  # monotone, also on the power-law tail past 20 h/Mpc
    # higher Omega_m h^2: the turnover moves to larger k, T at 0.1 h/Mpc rises
    assert planck18(0.6, 0.9).transfer(0.1) > cosmology.transfer(0.1)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"omega_m": 0.3, "omega_lambda": 0.7}, "h = 0.6766"),
        ({"omega_m": 0.3, "omega_lambda": 0.7, "h": 0.6766}, "n_s = 0.9665"),
        ({"omega_m": 0.3, "omega_lambda": 0.0, "h": 0.6766, "n_s": 0.9665}, "flat"),
        ({"omega_m": 0.05, "omega_lambda": 0.95, "h": 0.6766, "n_s": 0.9665}, "covers"),
    ],
)
def test_camb_spectrum_refuses_what_its_table_does_not_hold(kwargs, words):
    with pytest.raises(BullseyeError, match=words):
        Cosmology(**kwargs, spectrum="camb_planck18")


def test_unknown_spectrum_is_one_line():
    with pytest.raises(BullseyeError, match="spectrum must be one of"):
        Cosmology(spectrum="eisenstein_hu")


def test_bbks_default_is_untouched():
    assert Cosmology().spectrum == "bbks"
    assert Cosmology().transfer(0.1) == pytest.approx(bbks_transfer(0.1 / 0.225))


def test_a_simulated_snapshot_remembers_its_camb_spectrum():
    from bullseye.sim.pm import SimulationConfig, simulate

    cosmology = planck18(0.3, 0.8)
    snapshot = simulate(cosmology, SimulationConfig(n_side=8, box_size=32.0, steps=2))
    assert snapshot.attrs["spectrum"] == "camb_planck18"
    again = snapshot.cosmology()
    assert again.spectrum == "camb_planck18" and again.sigma8 == 0.8
    assert again.linear_power(0.1) == pytest.approx(cosmology.linear_power(0.1), rel=1e-12)
    # a BBKS run keeps the attributes it always had
    bbks = simulate(Cosmology(), SimulationConfig(n_side=8, box_size=32.0, steps=2))
    assert "spectrum" not in bbks.attrs
