"""bullseye.inference.validate's refusals, without running the held-out boxes."""

from types import SimpleNamespace

import pytest

from _inference import TINY_GRID
from bullseye import BullseyeError
from bullseye.inference import grid
from bullseye.inference.validate import _check_declaration, _held_out_dict


def _frozen_with(spec):
    """A stand-in calibration frozen with ``spec``'s [held_out] declaration."""
    declared = {**_held_out_dict(spec.held_out), "grid_seed_group": spec.grid.seed_group}
    return SimpleNamespace(provenance={"held_out": declared})


def test_a_config_without_held_out_says_it_is_absent_not_that_it_differs(tmp_path):
    # Issue 23: without [held_out] the message said the section "differs" from the frozen one.
    full = tmp_path / "full.toml"
    full.write_text(TINY_GRID)
    calibration = _frozen_with(grid.load_spec(full))
    _check_declaration(grid.load_spec(full), calibration, full)  # the frozen one passes
    bare = tmp_path / "bare.toml"
    bare.write_text(TINY_GRID[: TINY_GRID.index("[held_out]")])
    with pytest.raises(BullseyeError) as refused:
        _check_declaration(grid.load_spec(bare), calibration, bare)
    assert str(refused.value).startswith(f"{bare}: no [held_out] table;")
    changed = tmp_path / "changed.toml"
    changed.write_text(TINY_GRID.replace("omega_m = [0.45]", "omega_m = [0.5]"))
    with pytest.raises(BullseyeError, match="differs from the one the calibration was frozen"):
        _check_declaration(grid.load_spec(changed), calibration, changed)
