"""The `bullseye slices`, `multipoles` and `bias` commands on a small Zel'dovich snapshot."""

import h5py
import numpy as np
import pytest

from bullseye.cli import main
from bullseye.fields.bias import write_tags
from bullseye.fields.multipoles import COLUMNS, read_multipoles_csv
from bullseye.fields.slices import read_slices
from bullseye.sim.cosmology import Cosmology
from bullseye.sim.pm import SimulationConfig, simulate
from bullseye.snapshots.format import write_snapshot

N, BOX = 64, 128.0


@pytest.fixture(scope="module")
def snapshot_path(tmp_path_factory):
    """A small PM run of the paper's high model: 64^3 in 128 Mpc/h (2 Mpc/h cells)."""
    snap = simulate(
        Cosmology(), SimulationConfig(n_side=N, box_size=BOX, seed=5, a_start=0.05, steps=10)
    )
    path = tmp_path_factory.mktemp("snap") / "snap.h5"
    write_snapshot(path, snap)
    return path


def _one_line_error(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err


@pytest.mark.parametrize("space, axis", [("redshift", "z"), ("real", "x")])
def test_slices_command_writes_the_contract_file(tmp_path, snapshot_path, space, axis, capsys):
    out = tmp_path / "slices.h5"
    argv = ["slices", str(snapshot_path), "--space", space, "--axis", axis, "--output", str(out)]
    assert main(argv) == 0
    assert "r0 median" in capsys.readouterr().out
    s = read_slices(out)
    assert s.slices.shape == (N // 4, N, N) and s.slices.dtype == np.float32
    assert (s.space, s.line_of_sight_axis) == (space, axis)
    assert (s.plane_axis, s.line_of_sight_array_axis) == {"z": ("x", 1), "x": ("z", 0)}[axis]
    with h5py.File(out) as f:
        assert f["correlation_length"].attrs["units"] == "Mpc/h"
        assert f.attrs["source"] == str(snapshot_path)
    # r0 of a few 2 Mpc/h cells, as the paper finds
    assert np.all((s.correlation_length > 2.0) & (s.correlation_length < 20.0))


def test_biased_slices_from_threshold_and_from_tag_file_agree(tmp_path, snapshot_path):
    from bullseye.fields.bias import tag_particles
    from bullseye.snapshots.format import read_snapshot

    snap = read_snapshot(snapshot_path)
    write_tags(tmp_path / "tags.h5", snap.id[::-1], tag_particles(snap)[::-1])
    common = ["slices", str(snapshot_path), "--space", "redshift", "--axis", "y", "--stride", "8"]
    assert main([*common, "--biased", "--output", str(tmp_path / "a.h5")]) == 0
    assert main([*common, "--tags", str(tmp_path / "tags.h5"), "-o", str(tmp_path / "b.h5")]) == 0
    a, b = read_slices(tmp_path / "a.h5"), read_slices(tmp_path / "b.h5")
    assert a.biased and b.biased and a.n_slices == N // 8
    np.testing.assert_array_equal(a.slices, b.slices)


def test_multipoles_command_writes_columns_and_prints_beta(tmp_path, snapshot_path, capsys):
    out = tmp_path / "poles.csv"
    argv = ["multipoles", str(snapshot_path), "--space", "redshift", "--axis", "z", "-o", str(out)]
    assert main([*argv, "--k-max", "0.2,0.3"]) == 0
    text = capsys.readouterr().out
    assert "beta(P2/P0)" in text and "beta(fit)" in text and "0.300" in text
    table = read_multipoles_csv(out)
    assert tuple(table) == COLUMNS and len(table["k"]) == N // 2
    k_f = 2 * np.pi / BOX
    np.testing.assert_allclose(table["k"] / k_f, np.arange(1, N // 2 + 1), atol=0.3)
    assert "(Mpc/h)^3" in out.read_text() and np.all(table["p0"][:4] > 0)


def test_bias_command_prints_fraction_nu_and_both_b(snapshot_path, tmp_path, capsys):
    assert main(["bias", str(snapshot_path), "--write-tags", str(tmp_path / "t.h5")]) == 0
    lines = capsys.readouterr().out.splitlines()
    fraction = float(lines[0].split()[2])
    assert 0.14 < fraction < 0.18
    assert lines[1] == "nu 1.0000 (tagging cic)"
    b = [float(line.split()[-1]) for line in lines[2:4]]
    assert all(1.2 < v < 3.5 for v in b)
    assert main(["bias", str(snapshot_path), "--tags", str(tmp_path / "t.h5")]) == 0
    again = capsys.readouterr().out.splitlines()
    assert again[0] == lines[0] and again[2:] == lines[2:] and "tag file" in again[1]
    assert main(["bias", str(snapshot_path), "--target-bias", "2.0"]) == 0
    out = capsys.readouterr().out
    assert "b (sigma8 ratio) 2.0" in out or "b (sigma8 ratio) 1.99" in out


def test_errors_are_one_line_exit_2_and_write_nothing(tmp_path, snapshot_path, capsys):
    out = tmp_path / "x.h5"
    base = ["--space", "real", "--axis", "z", "--output", str(out)]
    _one_line_error(capsys, ["slices", str(tmp_path / "missing.h5"), *base], "no such file")
    bad = tmp_path / "bad.h5"
    with h5py.File(snapshot_path) as src, h5py.File(bad, "w") as dst:
        for key, value in src.attrs.items():
            dst.attrs[key] = value
        position = src["particles/position"][...]
        position[3, 1] = np.nan
        dst["particles/position"] = position
        dst["particles/velocity"] = src["particles/velocity"][...]
        dst["particles/id"] = src["particles/id"][...]
    _one_line_error(capsys, ["slices", str(bad), *base], "NaN")
    _one_line_error(capsys, ["multipoles", str(bad), *base], "NaN")
    _one_line_error(capsys, ["bias", str(bad)], "NaN")
    with h5py.File(bad, "a") as f:
        del f["particles/velocity"]
    _one_line_error(capsys, ["slices", str(bad), *base], "missing dataset")
    _one_line_error(capsys, ["slices", str(snapshot_path), *base, "--stride", "0"], "stride")
    _one_line_error(
        capsys, ["slices", str(snapshot_path), *base, "--cell-size", "3.5"], "does not divide"
    )
    _one_line_error(capsys, ["multipoles", str(snapshot_path), *base, "--k-max", "a"], "--k-max")
    _one_line_error(
        capsys,
        ["slices", str(snapshot_path), "--space", "real", "--axis", "z", "-o", "/nonexistent/x"],
        "does not exist",
    )
    assert not out.exists()
    assert list(tmp_path.glob(".*tmp")) == []


# --- faults met on real files (issue 11) ---------------------------------------------


@pytest.fixture(scope="module")
def small_box_path(tmp_path_factory):
    """A PM run of 20^3 particles in 40 Mpc/h: k_f = 0.157 h/Mpc, no mode below 0.1."""
    snap = simulate(
        Cosmology(), SimulationConfig(n_side=20, box_size=40.0, seed=7, a_start=0.05, steps=5)
    )
    path = tmp_path_factory.mktemp("small") / "small.h5"
    write_snapshot(path, snap)
    return path


def test_bias_of_a_40_mpc_box_searches_and_measures_at_one_k_max(
    small_box_path, capsys, monkeypatch
):
    import bullseye.fields.bias as bias

    built = []  # the k_max of every bias meter: the search's and the measurement's

    class Recording(bias._BiasMeter):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            built.append(self.k_max)

    monkeypatch.setattr(bias, "_BiasMeter", Recording)
    k_max = bias.bias_k_max(40.0)
    assert main(["bias", str(small_box_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[3].startswith(f"b (sqrt P ratio, k <= {k_max:.4g} h/Mpc)") and built == [k_max]
    b = float(lines[2].split()[-1])
    built.clear()
    assert main(["bias", str(small_box_path), "--target-bias", f"{b:.4f}"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert built == [k_max, k_max]  # the search's meter, then the measurement's
    # b(nu) steps on a 20^3 lattice: nu comes back near 1, b to its step
    assert float(lines[1].split()[1]) == pytest.approx(1.0, abs=0.05)
    assert float(lines[2].split()[-1]) == pytest.approx(b, abs=0.02)
    built.clear()
    assert main(["bias", str(small_box_path), "--target-bias", f"{b:.4f}", "--k-max", "0.3"]) == 0
    assert built == [0.3, 0.3] and "k <= 0.3 h/Mpc" in capsys.readouterr().out


def test_multipoles_refuses_a_k_max_below_the_fundamental(tmp_path, snapshot_path, capsys):
    out = tmp_path / "poles.csv"
    argv = ["multipoles", str(snapshot_path), "--space", "redshift", "--axis", "z", "-o", str(out)]
    _one_line_error(
        capsys,
        [*argv, "--k-max", "0.2,0.01"],
        "--k-max 0.01 h/Mpc is below the box's fundamental mode 2 pi / L = 0.0491 h/Mpc",
    )
    assert not out.exists() and list(tmp_path.glob(".*tmp")) == []


def test_slices_warn_once_when_r0_is_below_one_cell(tmp_path, capsys, caplog):
    import logging

    from bullseye.sim.snapshot import Snapshot

    # Poisson particles, 0.19 per cell of a 28^3 mesh: the CIC noise correlates little
    # beyond a cell, so r0 falls inside the first bin of xi.
    box, n = 64.0, 28
    position = np.random.default_rng(21).uniform(0, box, size=(4096, 3)).astype(np.float32)
    snap = Snapshot(
        box_size=box,
        scale_factor=1.0,
        omega_m=1.0,
        omega_lambda=0.0,
        h=2 / 3,
        position=position,
        velocity=np.zeros_like(position),
        id=np.arange(4096, dtype=np.uint64),
    )
    write_snapshot(tmp_path / "poisson.h5", snap)
    caplog.set_level(logging.WARNING, logger="bullseye.fields.slices")
    out = tmp_path / "s.h5"
    argv = ["slices", str(tmp_path / "poisson.h5"), "--space", "real", "--axis", "z"]
    assert main([*argv, "--cell-size", f"{box / n}", "-o", str(out)]) == 0
    warned = [r.getMessage() for r in caplog.records if r.name == "bullseye.fields.slices"]
    s = read_slices(out)
    below = int(np.sum(s.correlation_length < s.cell_size))
    assert below > 0 and s.correlation_length_below_cell.sum() == below
    assert len(warned) == 1 and f"r0 below one cell in {below} of {s.n_slices} slices" in warned[0]
    with h5py.File(out) as f:
        assert f.attrs["n_slices_r0_below_cell"] == below


# --- the tagging kernels (issue 13) ----------------------------------------------------


def test_bias_command_tags_by_the_chosen_kernel(snapshot_path, tmp_path, capsys):
    from bullseye.fields.bias import measure_bias, read_tags, tag_particles
    from bullseye.snapshots.format import read_snapshot

    snap = read_snapshot(snapshot_path)
    b = {}
    for kernel in ("cic", "painted", "gaussian", "grid"):
        tags_file = tmp_path / f"{kernel}.h5"
        argv = ["bias", str(snapshot_path), "--tagging", kernel, "--write-tags", str(tags_file)]
        assert main(argv) == 0
        lines = capsys.readouterr().out.splitlines()
        assert lines[1] == f"nu 1.0000 (tagging {kernel})"
        want = tag_particles(snap, nu=1.0, kernel=kernel)
        np.testing.assert_array_equal(read_tags(tags_file, snap.id), want)
        b[kernel] = float(lines[2].split()[-1])
        assert b[kernel] == pytest.approx(measure_bias(snap, want)["b_sigma8"], abs=5e-5)
    assert b["cic"] > b["grid"] and b["gaussian"] > b["grid"]
    # the default is cic; a Gaussian radius reaches the library
    assert main(["bias", str(snapshot_path)]) == 0
    assert "(tagging cic)" in capsys.readouterr().out
    argv = ["bias", str(snapshot_path), "--tagging", "gaussian", "--smoothing-radius", "2.0"]
    assert main([*argv, "--write-tags", str(tmp_path / "g2.h5")]) == 0
    want = tag_particles(snap, nu=1.0, kernel="gaussian", smoothing_radius=2.0)
    np.testing.assert_array_equal(read_tags(tmp_path / "g2.h5", snap.id), want)


def test_bias_command_refuses_bad_tagging_in_one_line(snapshot_path, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_status:  # argparse's own one-line refusal
        main(["bias", str(snapshot_path), "--tagging", "tophat"])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_status.value.code == 2 and len(err) == 1
    assert "invalid choice: 'tophat' (choose from 'cic', 'painted', 'gaussian', 'grid')" in err[0]
    _one_line_error(
        capsys,
        ["bias", str(snapshot_path), "--smoothing-radius", "1.0"],
        "a smoothing radius belongs to the gaussian tagging kernel, not to 'cic'",
    )
    # an imported run has no a_start or lpt_order: painted cannot rebuild its paint
    imported = tmp_path / "imported.h5"
    with h5py.File(snapshot_path) as src, h5py.File(imported, "w") as dst:
        for key, value in src.attrs.items():
            if key not in ("a_start", "lpt_order"):
                dst.attrs[key] = value
        dst.attrs["source"] = "gadget2"
        for name in ("particles/position", "particles/velocity", "particles/id"):
            dst[name] = src[name][...]
        dst["ic/delta_linear"] = src["ic/delta_linear"][...]
    written = tmp_path / "t.h5"
    argv = ["bias", str(imported), "--tagging", "painted", "--write-tags", str(written)]
    _one_line_error(capsys, argv, "needs the run attribute(s) a_start, lpt_order")
    assert not written.exists()
    assert main(["bias", str(imported), "--tagging", "cic"]) == 0


@pytest.mark.parametrize("kernel", ["grid", "painted"])
def test_biased_slices_take_the_tagging_kernel(tmp_path, snapshot_path, kernel):
    from bullseye.fields.bias import tag_particles
    from bullseye.snapshots.format import read_snapshot

    snap = read_snapshot(snapshot_path)
    write_tags(tmp_path / "tags.h5", snap.id, tag_particles(snap, kernel=kernel))
    common = ["slices", str(snapshot_path), "--space", "real", "--axis", "x", "--stride", "16"]
    argv = [*common, "--biased", "--tagging", kernel, "-o", str(tmp_path / "a.h5")]
    assert main(argv) == 0
    assert main([*common, "--tags", str(tmp_path / "tags.h5"), "-o", str(tmp_path / "b.h5")]) == 0
    assert main([*common, "--biased", "-o", str(tmp_path / "c.h5")]) == 0
    a, b, c = (read_slices(tmp_path / f"{x}.h5") for x in "abc")
    np.testing.assert_array_equal(a.slices, b.slices)
    assert not np.array_equal(a.slices, c.slices)  # the default (cic) tags others
