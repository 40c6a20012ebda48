import warnings

import numpy as np
import pytest

from bullseye.fields.slices import smooth
from bullseye.stats import measure, registry


def hand_columns():
    """Measurement columns with known ratios, a slice without structure paths, and NaNs."""
    return {
        "void_mean_los_cells": np.array([12.0, 8.0, 6.0, np.nan]),
        "void_mean_transverse_cells": np.array([10.0, 8.0, 4.0, 5.0]),
        "structure_mean_los_cells": np.array([3.0, np.nan, 2.0, 1.0]),
        "structure_mean_transverse_cells": np.array([2.0, 4.0, np.nan, 4.0]),
        "spanning_phi_los": np.array([0.5, 0.45, np.nan, 0.3]),
        "spanning_phi_transverse": np.array([0.4, 0.45, 0.4, 0.35]),
    }


def test_the_built_in_statistics_against_their_definitions():
    columns = hand_columns()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # missing paths give NaN quietly, not a warning
        void = registry.void_ratio(columns)
        structure = registry.structure_ratio(columns)
        delta = registry.delta_phi(columns)
    # ratio = line of sight / transverse (paper eq. 2); exact in float64 for these values.
    np.testing.assert_array_equal(void[:3], [1.2, 1.0, 1.5])
    np.testing.assert_array_equal(structure[[0, 3]], [1.5, 0.25])
    # delta_phi = phi_L - phi_T, signed: negative where the transverse spans later.
    assert delta[0] == 0.5 - 0.4 and delta[1] == 0.0 and delta[3] == 0.3 - 0.35 < 0
    # NaN exactly where a direction has no path (or no spanning value), nowhere else.
    np.testing.assert_array_equal(np.isnan(void), [False, False, False, True])
    np.testing.assert_array_equal(np.isnan(structure), [False, True, True, False])
    np.testing.assert_array_equal(np.isnan(delta), [False, False, True, False])


def test_derive_gives_one_column_per_statistic_in_order():
    columns = hand_columns()
    derived = registry.derive(columns)
    assert list(derived) == ["void_ratio", "structure_ratio", "delta_phi"]
    assert list(registry.STATISTICS)[:3] == list(derived)
    for name, values in derived.items():
        assert values.shape == (4,)
        np.testing.assert_array_equal(values, registry.get(name).compute(columns))
    assert [s.name for s in registry.per_filling_factor()] == ["void_ratio", "structure_ratio"]
    assert [s.name for s in registry.per_slice()] == ["delta_phi"]


def test_registry_matches_the_per_slice_functions_on_measured_slices():
    rng = np.random.default_rng(5)
    slices = np.array([smooth(rng.normal(size=(32, 32)), 2.0) for _ in range(3)])
    phis = [0.05, 0.1, 0.3]
    table = measure.measure_slices(slices, 0, phis, stride=4, threads=1)
    derived = registry.derive(table)
    for kind in ("void", "structure"):
        _, ratios, _ = measure.path_length_ratios(table, kind)
        np.testing.assert_array_equal(derived[f"{kind}_ratio"], ratios.ravel())
    # delta_phi is one value per slice, repeated on each of its filling factors' rows.
    per_slice = derived["delta_phi"].reshape(3, len(phis))
    assert (per_slice == per_slice[:, :1]).all()
    np.testing.assert_array_equal(per_slice[:, 0], measure.spanning_difference(table))


def test_entries_state_units_and_the_papers_name():
    for statistic in registry.STATISTICS.values():
        assert "dimensionless" in statistic.unit
        assert "paper" in statistic.description and "sec. 2." in statistic.description
    assert registry.get("void_ratio").kind == "void"
    assert "line of sight / transverse" in registry.get("void_ratio").unit


def test_register_refuses_a_taken_name_and_get_names_the_known_ones(monkeypatch):
    monkeypatch.setattr(registry, "STATISTICS", dict(registry.STATISTICS))
    with pytest.raises(ValueError, match="void_ratio"):
        registry.register(registry.get("void_ratio"))
    extra = registry.Statistic(
        "void_difference",
        lambda c: c["void_mean_los_cells"] - c["void_mean_transverse_cells"],
        per_filling_factor=True,
        unit="cells, line of sight minus transverse mean void path",
        description="a test statistic (not the paper's)",
    )
    assert registry.register(extra) is extra
    assert extra.label == extra.symbol == extra.kind == "void_difference"  # defaults: the name
    assert registry.per_filling_factor()[-1] is extra
    np.testing.assert_array_equal(registry.derive(hand_columns())["void_difference"][:3], [2, 0, 2])
    with pytest.raises(KeyError, match="known: void_ratio, structure_ratio, delta_phi"):
        registry.get("nonesuch")
