"""The training set: columns, file round trip, and the synthetic set's known noise model."""

import h5py
import numpy as np
import pytest

from bullseye._errors import BullseyeError
from bullseye.inference import training
from bullseye.inference.posterior import growth_rate
from bullseye.sim.cosmology import Cosmology


def test_file_round_trip_bit_for_bit(tmp_path):
    ts = training.synthetic_training_set(3, 2, seed=4)
    path = training.write_training_set(tmp_path / "t.h5", ts)
    back = training.read_training_set(path)
    for key in (*training.COLUMN_UNITS, "values"):
        assert np.array_equal(
            np.asarray(getattr(back, key)),
            np.asarray(getattr(ts, key)),
            equal_nan=key == "tracer_params",
        )
    assert back.names == ts.names and back.tracer_names == ts.tracer_names
    with h5py.File(path) as f:
        assert f["values"].fletcher32 and f.attrs["format"] == training.FORMAT
        assert "Mpc/h" in f["number_density"].attrs["units"]


def test_a_file_of_another_kind_is_one_line(tmp_path):
    path = tmp_path / "x.h5"
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "something"
    with pytest.raises(BullseyeError, match="not a bullseye training set"):
        training.read_training_set(path)
    with pytest.raises(BullseyeError, match="not a readable HDF5"):
        training.read_training_set(tmp_path / "missing.h5")


def test_bad_columns_are_refused():
    ts = training.synthetic_training_set(2, 2, seed=4)
    with pytest.raises(BullseyeError, match="unknown tracer family"):
        ts.rows(np.ones(4, bool)).__class__(**{**ts.__dict__, "family": np.array(["x"] * 4)})
    with pytest.raises(BullseyeError, match="unequal length"):
        ts.__class__(**{**ts.__dict__, "b_eff": ts.b_eff[:3]})


def test_growth_table_matches_the_ode():
    # the table's error (1e-7 stated) against the growth ODE at off-node points, inside the
    # nodes and below them (the integral itself), for arrays and a scalar
    omega_m = np.concatenate([np.random.default_rng(0).uniform(0.01, 1.0, 30), [0.005, 1.0]])
    ode = [float(Cosmology(omega_m=om, omega_lambda=1.0 - om).growth_rate(1.0)) for om in omega_m]
    assert np.allclose(training.flat_growth_rate(omega_m), ode, rtol=0, atol=1e-7)
    assert np.allclose(training.flat_growth_rate(omega_m), growth_rate(omega_m, "flat"), atol=1e-7)
    scalar = training.flat_growth_rate(0.3)
    assert np.shape(scalar) == ()
    assert float(scalar) == pytest.approx(
        Cosmology(omega_m=0.3, omega_lambda=0.7).growth_rate(1.0), abs=1e-7
    )


def test_synthetic_noise_is_a_box_effect_plus_shot_noise():
    # many draws of few boxes: residuals about the known mean split into a shared box part
    # (variance BOX^2 NOISE^2) and draw noise (DRAW_FLOOR + SHOT / n_g) NOISE^2
    ts = training.synthetic_training_set(200, 4, seed=9)
    r = ts.values - training.synthetic_mean(
        "hod", ts.parameters(training.SYNTHETIC_FAMILIES["hod"].parameters)
    )
    boxes = r.reshape(200, 4, -1)
    draw = boxes - boxes.mean(axis=1, keepdims=True)
    scale = np.sqrt(training.DRAW_FLOOR + training.SHOT / ts.number_density).reshape(200, 4)
    unit = draw / (training.NOISE * scale[..., None])
    # deviations from a 4-draw mean of heteroscedastic noise: variance near 3/4, 1600 x 8
    # values give it to +-3%; 0.1 leaves room for the unequal n_g within a box
    assert abs(unit.var() - 0.75) < 0.1
    box_var = boxes.mean(axis=1).var(axis=0) / training.NOISE**2
    expected = training.BOX**2 + np.mean(scale**2) / 4
    # 200 boxes: a variance to +-10% (1 sigma); 30% is 3 sigma
    assert np.all(np.abs(box_var / expected - 1) < 0.3)


def test_parameters_are_the_family_columns():
    ts = training.synthetic_training_set(2, 3, seed=1, family="lagrangian")
    x = ts.parameters(("nu",))
    assert x.shape == (6, 3) and np.all(np.isfinite(x))
    assert np.all(np.isnan(ts.tracer_params[:, :5]))
