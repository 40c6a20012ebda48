"""Make the shipped Lambda-CDM transfer-function table with camb (a dev-only tool).

bullseye's ``camb_planck18`` spectrum (:mod:`bullseye.sim.cosmology`) interpolates
``src/bullseye/data/transfer_camb_planck18.h5``, which this script writes, so that camb is
not a run-time dependency: the table is about 80 kB, reading it takes milliseconds, and a camb
call takes about a second per cosmology and a Fortran build where no wheel exists.

The cosmology is Planck 2018 (TT,TE,EE+lowE+lensing+BAO; Planck Collaboration 2020, A&A
641, A6, Table 2, last column): H0 = 67.66 km/s/Mpc, omega_b h^2 = 0.02242, n_s = 0.9665,
one massive neutrino of 0.06 eV, flat, with Omega_m free (omega_c h^2 absorbs the change)
and the amplitude set by sigma8 at run time. T(k) = sqrt(P_lin(k, z=0) / k^n_s) of camb's
total-matter linear spectrum, normalised to 1 at the table's smallest k.

The table holds T on a grid of ln Omega_m (``OMEGA_M_NODES``) and ln k, and the same at the
midpoints of the Omega_m grid (``check_*``): the interpolation's error there is stored as
the attribute ``max_interpolation_error`` and checked by tests/sim/test_cosmology_camb.py.

Run: ``python tools/make_camb_transfer.py`` (about 5 minutes on 2 cores; needs
``pip install camb``).
"""

import sys
from pathlib import Path

import camb
import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from bullseye._io import atomic_path  # noqa: E402
from bullseye.sim.camb_table import interpolate_transfer  # noqa: E402

H = 0.6766
OMBH2 = 0.02242
N_S = 0.9665
MNU = 0.06
#: Omega_m nodes: geometric from 0.12 to 1.05, a margin beyond the design's [0.15, 1.0].
OMEGA_M_NODES = np.geomspace(0.12, 1.05, 24)
#: k in h/Mpc; beyond 20 h/Mpc the spectrum continues as the end segment's power law.
K = np.geomspace(1e-4, 20.0, 200)
OUT = Path(__file__).resolve().parents[1] / "src/bullseye/data/transfer_camb_planck18.h5"


def camb_transfer(omega_m):
    """T(k) at the nodes ``K`` (h/Mpc) for Planck 2018 with this Omega_m (flat)."""
    omnuh2 = MNU / 93.14
    omch2 = omega_m * H**2 - OMBH2 - omnuh2
    pars = camb.CAMBparams()
    pars.set_cosmology(H0=100 * H, ombh2=OMBH2, omch2=omch2, mnu=MNU, omk=0.0, tau=0.0561)
    pars.InitPower.set_params(ns=N_S, As=2.1e-9)
    pars.set_matter_power(redshifts=[0.0], kmax=K[-1] * H * 1.2)
    pars.NonLinear = camb.model.NonLinear_none
    results = camb.get_results(pars)
    kh, _, pk = results.get_matter_power_spectrum(minkh=K[0], maxkh=K[-1], npoints=K.size)
    transfer = np.sqrt(pk[0] / kh**N_S)
    # camb's k grid is log-spaced from minkh to maxkh as ours; interpolate to be exact.
    transfer = np.exp(np.interp(np.log(K), np.log(kh), np.log(transfer)))
    return transfer / transfer[0]


def main():
    table = np.array([camb_transfer(om) for om in OMEGA_M_NODES])
    mids = np.sqrt(OMEGA_M_NODES[1:] * OMEGA_M_NODES[:-1])
    check = np.array([camb_transfer(om) for om in mids])
    predicted = interpolate_transfer(np.log(OMEGA_M_NODES), np.log(K), np.log(table), mids, K)
    error = float(np.max(np.abs(predicted / check - 1)))
    with atomic_path(OUT) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = "bullseye-transfer-table"
        f.attrs["cosmology"] = (
            f"Planck 2018 TT,TE,EE+lowE+lensing+BAO: h = {H}, omega_b h^2 = {OMBH2}, "
            f"n_s = {N_S}, m_nu = {MNU} eV (one massive), flat; Omega_m free"
        )
        f.attrs["h"] = H
        f.attrs["n_s"] = N_S
        f.attrs["camb_version"] = camb.__version__
        f.attrs["transfer"] = "sqrt(P_lin(k, z=0) / k^n_s) of camb's total matter, T(k_min) = 1"
        f.attrs["max_interpolation_error"] = error
        f.create_dataset("omega_m", data=OMEGA_M_NODES).attrs["units"] = "dimensionless"
        f.create_dataset("k", data=K).attrs["units"] = "h/Mpc"
        f.create_dataset("transfer", data=table).attrs["units"] = "dimensionless, (omega_m, k)"
        f.create_dataset("check_omega_m", data=mids).attrs["units"] = "dimensionless"
        f.create_dataset("check_transfer", data=check).attrs["units"] = "dimensionless"
    print(f"wrote {OUT}: max relative interpolation error at the midpoints {error:.2e}")


if __name__ == "__main__":
    main()
