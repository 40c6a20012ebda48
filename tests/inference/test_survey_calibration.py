"""The survey calibration (inference/survey_calibration.py) and its estimate
(survey_estimate.py): the growth rate at z_eff against the growth ODE, a synthetic
calibration whose posterior must find a known answer (and not be the prior), the refusal of
another survey's footprint or n(r), the file, bad input."""

import numpy as np
import pytest
from astropy.table import Table

from bullseye._errors import BullseyeError
from bullseye.inference import survey_calibration as sc
from bullseye.inference import survey_challenge as sch
from bullseye.inference import survey_estimate as se
from bullseye.inference.design import HOD_PRIOR
from bullseye.sim.cosmology import Cosmology
from bullseye.study.survey_geometry import target_sha256
from bullseye.survey.catalog import catalog_from_table
from bullseye.survey.footprint import Footprint
from bullseye.survey.mocks import footprint_sha256
from bullseye.survey.sky import DistanceRedshift

Z_EFF = 0.08
N_G = 1e-3
NAMES = (
    "void_ratio_phi0.1",
    "void_ratio_phi0.2",
    "structure_ratio_phi0.1",
    "structure_ratio_phi0.2",
)
FOOTPRINT = Footprint.from_bounds(0.0, 90.0, 0.0, 60.0)


def geometry_record(footprint=FOOTPRINT):
    return {
        "footprint_sha256": footprint_sha256(footprint),
        "footprint": footprint.attributes(),
        "target_sha256": target_sha256(([30.0, 300.0], [N_G])),
        "target": {"edges_mpch": [30.0, 300.0], "density_h3_mpc3": [N_G]},
        "min_distance_mpch": 30.0,
        "max_distance_mpch": 300.0,
        "omega_m_fiducial": 0.3,
        "z_eff": Z_EFF,
        "number_density_h3_mpc3": N_G,
        "slabs": [],
        "smoothing_mpch": 17.0,
        "filling_factors": [0.1, 0.2],
        "volume_mpch3": 1.0e7,
    }


def synthetic_mean(omega_m, sigma8, hod):
    """A smooth summary of the parameters: f sigma8(z_eff), a bias of the HOD, Omega_m."""
    fs8 = sc.growth_rate_at(omega_m, Z_EFF) * sigma8
    bias = 1.0 + 0.8 * (hod["log_m1_offset"] - 1.15) + 0.5 * (hod["sigma_log_m"] - 0.4)
    return np.array(
        [
            0.6 + 0.8 * fs8,
            0.7 + 0.5 * fs8 - 0.2 * bias,
            1.0 - 0.4 * fs8 + 0.3 * bias,
            0.9 + 0.3 * omega_m + 0.2 * bias,
        ]
    )


def synthetic_rows(n_boxes=60, seed=0, noise=0.01):
    """Two mocks a box: cosmology and HOD from the priors, a box effect and mock noise."""
    rng = np.random.default_rng(seed)
    rows = []
    for b in range(n_boxes):
        omega_m, sigma8 = rng.uniform(0.15, 1.0), rng.uniform(0.6, 1.1)
        effect = rng.normal(0, noise, len(NAMES))
        for draw in range(2):
            hod = {k: float(rng.uniform(*v)) for k, v in HOD_PRIOR.items()}
            values = (
                synthetic_mean(omega_m, sigma8, hod) + effect + rng.normal(0, noise, len(NAMES))
            )
            task = {
                "name": f"b{b}_m{draw}",
                "box": f"b{b}",
                "omega_m": omega_m,
                "sigma8": sigma8,
                "hod": hod,
                "hod_seed": b,
            }
            rows.append(
                {
                    "task": task,
                    "names": list(NAMES),
                    "values": values.tolist(),
                    "b_eff": 1.0 + hod["log_m1_offset"] - 1.15,
                }
            )
    return rows


@pytest.fixture(scope="module")
def survey():
    return sc.build_survey_calibration(synthetic_rows(), geometry_record(), HOD_PRIOR, seed=0)


def test_the_growth_rate_at_z_eff_is_the_growth_odes():
    for omega_m in (0.2, 0.3, 0.7, 1.0):
        ode = float(Cosmology(omega_m=omega_m, omega_lambda=1 - omega_m).growth_rate(1 / 1.08))
        assert sc.growth_rate_at(omega_m, 0.08) == pytest.approx(ode, abs=2e-5)


def test_the_posterior_finds_a_known_answer_and_is_not_the_prior(survey):
    assert set(survey.calibrations) == {"bullseye"}  # no multipoles in the rows
    truth = {"omega_m": 0.35, "sigma8": 0.85}
    hod = {k: 0.5 * (lo + hi) for k, (lo, hi) in HOD_PRIOR.items()}
    data = synthetic_mean(truth["omega_m"], truth["sigma8"], hod)
    (e,) = se.estimate_values(survey, data[None, :], seed=1)["bullseye"]
    fs8 = float(sc.growth_rate_at(0.35, Z_EFF) * 0.85)
    s = e.summary()["f_sigma8"]
    assert s["lo95"] < fs8 < s["hi95"]
    # the prior's 68% width of f sigma8(z_eff) is 0.24; the data (noise 0.01) narrow it
    prior = sch._prior_widths(survey.get("bullseye"), Z_EFF, 0)["f_sigma8"]
    assert prior > 0.2 and s["hi68"] - s["lo68"] < 0.3 * prior
    # f sigma8 is f(z_eff) sigma8 sample by sample
    assert e.samples["f_sigma8"] == pytest.approx(
        sc.growth_rate_at(e.samples["omega_m"], Z_EFF) * e.samples["sigma8"]
    )


def test_the_file_round_trip_keeps_the_posterior(survey, tmp_path):
    path = sc.write_survey_calibration(tmp_path / "cal.h5", survey)
    back = sc.read_survey_calibration(path)
    assert back.geometry == survey.geometry and back.rows == survey.rows
    data = synthetic_mean(0.5, 0.9, {k: 0.5 * (a + b) for k, (a, b) in HOD_PRIOR.items()})
    a = se.estimate_values(survey, data[None], seed=2)["bullseye"][0].samples["f_sigma8"]
    b = se.estimate_values(back, data[None], seed=2)["bullseye"][0].samples["f_sigma8"]
    assert np.array_equal(a, b)


def _catalogue(n, footprint, seed=0):
    """n galaxies uniform in volume in a footprint between 30 and 300 Mpc/h (Omega_m 0.3)."""
    rng = np.random.default_rng(seed)
    position = footprint.random_positions(n, 300.0, rng, min_distance=30.0)
    r = np.linalg.norm(position, axis=1)
    table = Table(
        {
            "RA": np.degrees(np.arctan2(position[:, 1], position[:, 0])) % 360.0,
            "DEC": np.degrees(np.arcsin(position[:, 2] / r)),
            "Z": DistanceRedshift(0.3).redshift(r),
        }
    )
    return catalog_from_table(table, omega_m=0.3)


def test_another_footprint_or_n_of_r_is_refused_in_one_line(survey):
    volume = FOOTPRINT.solid_angle() * (300.0**3 - 30.0**3) / 3
    other = Footprint.from_bounds(0.0, 80.0, 0.0, 60.0)
    with pytest.raises(BullseyeError, match="footprint .* is not the calibration's") as info:
        se.data_geometry(survey, _catalogue(1000, other), other)
    assert "\n" not in str(info.value)
    half = _catalogue(int(0.5 * N_G * volume), FOOTPRINT)
    with pytest.raises(BullseyeError, match="n\\(r\\) is not the calibration's"):
        se.data_geometry(survey, half, FOOTPRINT)
    # the calibration's own survey passes: its footprint, n(r) and z_eff (a uniform sample's
    # mean redshift, about 0.076, within 0.01 of 0.08)
    right = _catalogue(int(N_G * volume), FOOTPRINT)
    assert (
        se.data_geometry(survey, right, FOOTPRINT).record()["target_sha256"]
        == (survey.geometry["target_sha256"])
    )
    with pytest.raises(BullseyeError, match="slabs"):
        survey.check({**survey.geometry, "slabs": [{"tilt_deg": 0.0}]})


def test_a_file_that_is_not_a_survey_calibration_is_one_line(tmp_path):
    path = tmp_path / "x.h5"
    path.write_bytes(b"not hdf5")
    with pytest.raises(BullseyeError, match="not a readable HDF5 file") as info:
        sc.read_survey_calibration(path)
    assert "\n" not in str(info.value)
    with pytest.raises(BullseyeError, match="no mock was made"):
        sc.training_rows([{"task": {"name": "a"}, "failed": "too few halos"}], HOD_PRIOR)
