"""A full disk during a run (issue 11): one line naming the file, exit status 2, no temporary
file left, and a rerun once there is space that resumes and ends with the uninterrupted run's
bytes. ENOSPC is injected into the writers (inside the worker for the process and Dask
executors), and met for real on a small tmpfs where this user may mount one."""

import errno
import json
import logging
import os
import re
import shutil
import subprocess
from pathlib import Path
from unittest import mock

import numpy as np
import pytest

from bullseye import BullseyeError
from bullseye._io import atomic_path
from bullseye.cli import main
from bullseye.study import config as cfg
from bullseye.study import pipeline
from bullseye.study.executor import make_executor

TINY = cfg.preset("tiny")

#: Environment variable naming the stage from which the fake tasks find the disk full. Read in
#: the process that runs the task, so it reaches local and Dask workers (spawned after it is set).
DISK_FULL = "BULLSEYE_TEST_DISK_FULL"

NO_SPACE = "No space left on device"


def _no_space(*args, **kwargs):
    # As numpy's writer meets a full disk: errno 28 and no file name (the file is a zip member).
    raise OSError(errno.ENOSPC, NO_SPACE)


def _write(task, out):
    seed = int.from_bytes(bytes.fromhex(task.key[:8]), "little")
    data = np.random.default_rng(seed).normal(size=4096)
    if isinstance(out, dict):  # a task with several files writes each atomically
        for part, path in out.items():
            with atomic_path(path) as tmp:
                pipeline.savez(tmp, data=data, part=np.array(part))
    else:
        pipeline.savez(out, data=data)
    return {"first": float(data[0])}


def fake_task(task, inputs, out):
    """Deterministic fake output; from the stage named in $BULLSEYE_TEST_DISK_FULL on, the
    array writer fails with ENOSPC after the zip header is written (a half-written file)."""
    full_from = os.environ.get(DISK_FULL)
    if full_from and pipeline.STAGES.index(task.kind) >= pipeline.STAGES.index(full_from):
        with mock.patch.object(np.lib.format, "write_array", _no_space):
            return _write(task, out)
    return _write(task, out)


FAKE = dict.fromkeys(pipeline.STAGES, fake_task)


def task_outputs(out):
    """name -> bytes of every task output (not records, logs or manifest)."""
    out = Path(out)
    return {
        str(p.relative_to(out)): p.read_bytes()
        for p in out.rglob("*")
        if p.is_file() and p.suffix in (".h5", ".npz")
    }


def temporaries(out):
    return list(Path(out).rglob(".*.tmp"))


@pytest.mark.parametrize("workers", [1, 2], ids=["inline", "processes"])
def test_full_disk_in_a_task_is_one_line_and_the_rerun_resumes(tmp_path, monkeypatch, workers):
    reference = tmp_path / "reference"
    pipeline.run(TINY, reference, quiet=True, functions=FAKE, collect=False)
    out = tmp_path / "run"
    monkeypatch.setenv(DISK_FULL, "slices")
    with make_executor(workers) as executor, pytest.raises(BullseyeError) as full:
        pipeline.run(TINY, out, executor=executor, quiet=True, functions=FAKE, collect=False)
    # The slices task's first file, named by atomic_path since numpy's error names none.
    message = str(full.value)
    pattern = rf"task slices/(\w+)/r0: {re.escape(str(out))}/slices/\1_real_x_r0\.h5: {NO_SPACE}"
    assert re.fullmatch(pattern, message), message
    assert message in (out / "run.log").read_text()
    assert not temporaries(out) and not list((out / "slices").iterdir())  # nothing half-written
    monkeypatch.delenv(DISK_FULL)
    manifest = pipeline.run(TINY, out, quiet=True, functions=FAKE, collect=False)
    ran = {stage: manifest["stages"][stage]["ran"] for stage in pipeline.STAGES}
    assert ran == {"simulate": 0, "bias": 0, "points": 0, "slices": 3, "statistics": 18}
    assert task_outputs(out) == task_outputs(reference)


def test_full_disk_in_a_task_is_one_line_and_exit_2_on_the_command_line(
    tmp_path, monkeypatch, capsys
):
    for kind in pipeline.STAGES:
        monkeypatch.setitem(pipeline.TASK_FUNCTIONS, kind, fake_task)
    monkeypatch.setenv(DISK_FULL, "statistics")
    out = tmp_path / "run"
    assert main(["run", "--preset", "tiny", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert re.fullmatch(
        rf"bullseye run: error: task statistics/\S+: {re.escape(str(out))}/statistics/\S+\.npz: "
        rf"{NO_SPACE}\n",
        err,
    ), err
    assert not temporaries(out) and not list((out / "statistics").iterdir())


def test_an_error_that_names_no_file_names_the_tasks_output(tmp_path):
    # h5py's error on closing a file: errno 28, the HDF5 error stack (several lines, naming
    # only the temporary) as its text, no file name.
    def h5py_close_fails(task, inputs, out):
        Path(out).write_bytes(b"\x89HDF\r\n\x1a\n")  # a file begun
        raise OSError(
            errno.ENOSPC,
            "Can't close file (file write failed: time = Mon Jan  1 00:00:00 2024\n, "
            f"filename = '{out}', file descriptor = 3, errno = 28, error message = "
            f"'{NO_SPACE}', buf = 0x1, total write size = 96, bytes this sub-write = 96)",
        )

    task = pipeline.plan(TINY)["statistics/low/real/x/r0"]
    with pytest.raises(BullseyeError) as full:
        pipeline.execute_task(tmp_path, task, [], functions={"statistics": h5py_close_fails})
    output = tmp_path / "statistics/low_real_x_r0.npz"
    assert str(full.value) == f"task statistics/low/real/x/r0: {output}: {NO_SPACE}"
    assert not temporaries(tmp_path) and not output.exists()
    assert not Path(f"{output}.done").exists()


class _FullDisk:
    """A file on a full disk: every write and flush fails with ENOSPC."""

    def write(self, *text):
        raise OSError(errno.ENOSPC, NO_SPACE)

    flush = close = write


def test_run_log_drops_the_lines_a_full_disk_refuses(tmp_path, capsys):
    # logging's default prints a traceback on stderr for each line it cannot write.
    handler = pipeline._RunLog(tmp_path / "run.log")
    handler.stream.close()
    handler.stream = _FullDisk()
    handler.emit(logging.makeLogRecord({"msg": "simulate: 2 of 2 tasks to run"}))
    handler.close()
    assert capsys.readouterr().err == ""
    # A programming error in a log call is still reported.
    handler = pipeline._RunLog(tmp_path / "run.log")
    handler.emit(logging.makeLogRecord({"msg": "%d tasks", "args": ("two",)}))
    handler.close()
    assert "--- Logging error ---" in capsys.readouterr().err


@pytest.fixture(scope="module")
def tiny_reference(tmp_path_factory):
    """An uninterrupted run of the tiny preset (the real science code, about 15 s)."""
    out = tmp_path_factory.mktemp("tiny") / "run"
    pipeline.run(TINY, out, quiet=True)
    return out


def csv_tables(out):
    return {p.name: p.read_bytes() for p in (Path(out) / "tables").glob("*.csv")}


def test_full_disk_while_writing_the_tables_is_one_line_and_the_rerun_completes(
    tiny_reference, tmp_path, monkeypatch, capsys
):
    # Every task done; the disk fills as the first table is renamed into place (rename(2)
    # gives ENOSPC when the directory cannot grow).
    out = tmp_path / "run"
    shutil.copytree(tiny_reference, out)
    shutil.rmtree(out / "tables")
    for name in ("report.html", "manifest.json", "slice_results.csv"):
        (out / name).unlink()
    replace = os.replace

    def replace_unless_wilcoxon(src, dst):
        if Path(dst).name == "wilcoxon.csv":
            raise OSError(errno.ENOSPC, NO_SPACE)
        replace(src, dst)

    argv = ["run", "--preset", "tiny", "--out", str(out), "--quiet"]
    with monkeypatch.context() as patch:
        patch.setattr(os, "replace", replace_unless_wilcoxon)
        assert main(argv) == 2
    assert capsys.readouterr().err == (
        f"bullseye run: error: {out}/tables/wilcoxon.csv: {NO_SPACE}\n"
    )
    # What was written before is complete (the reference's bytes); the table itself is absent.
    written = {p.name: p.read_bytes() for p in (out / "tables").iterdir()}
    assert not temporaries(out) and "wilcoxon.csv" not in written
    assert written == {name: (tiny_reference / "tables" / name).read_bytes() for name in written}
    assert not (out / "report.html").exists() and not (out / "manifest.json").exists()
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert all(stage["ran"] == 0 for stage in manifest["stages"].values() if "ran" in stage)
    assert csv_tables(out) == csv_tables(tiny_reference) and len(csv_tables(out)) == 4
    assert (out / "slice_results.csv").read_bytes() == (
        tiny_reference / "slice_results.csv"
    ).read_bytes()


@pytest.fixture
def small_disk(tmp_path):
    """A 10 MiB tmpfs (mounting needs root, or is refused in a container: then skipped)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=10m", "tmpfs", str(disk)],
        capture_output=True,
        text=True,
    )
    if mounted.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "--lazy", str(disk)], check=False)


@pytest.mark.slow
def test_a_real_full_disk_is_one_line_and_the_rerun_gives_the_same_tables(
    tiny_reference, small_disk, capsys
):
    # 10 MiB holds the two snapshots (3.9 MB each), the tags and the point maps, not the 18
    # slice sets (230 kB each): h5py meets ENOSPC in a worker process, mid-run.
    out = small_disk / "run"
    argv = ["run", "--preset", "tiny", "--out", str(out), "--quiet"]
    assert main([*argv, "--workers", "2"]) == 2
    err = capsys.readouterr().err
    assert re.fullmatch(
        rf"bullseye run: error: task \S+: {re.escape(str(out))}/\S+: {NO_SPACE}\n", err
    ), err
    assert not temporaries(out)
    # bullseye simulate on what is left (< 1 MB): a 32^3 snapshot (1.2 MB) does not fit.
    snapshot = small_disk / "extra.h5"
    assert main(["simulate", str(snapshot), "--n-side", "32", "--quiet"]) == 2
    assert capsys.readouterr().err == f"bullseye simulate: error: {snapshot}: {NO_SPACE}\n"
    assert not snapshot.exists() and not temporaries(small_disk)
    subprocess.run(["mount", "-o", "remount,size=64m", str(small_disk)], check=True)
    assert main(argv) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["stages"]["simulate"]["ran"] == 0  # resumed: the snapshots were kept
    assert csv_tables(out) == csv_tables(tiny_reference) and len(csv_tables(out)) == 4
    assert not temporaries(out)


@pytest.mark.slow
def test_full_disk_on_dask_workers_is_one_line_and_the_rerun_resumes(tmp_path, monkeypatch, capfd):
    pytest.importorskip("distributed")
    reference = tmp_path / "reference"
    pipeline.run(TINY, reference, quiet=True, functions=FAKE, collect=False)
    out = tmp_path / "run"
    monkeypatch.setenv(DISK_FULL, "slices")
    with make_executor(dask_local=2) as executor, pytest.raises(BullseyeError) as full:
        pipeline.run(TINY, out, executor=executor, quiet=True, functions=FAKE, collect=False)
    pattern = rf"task slices/(\w+)/r0: {re.escape(str(out))}/slices/\1_real_x_r0\.h5: {NO_SPACE}"
    assert re.fullmatch(pattern, str(full.value)), str(full.value)
    # The workers share this stderr: their logs must not repeat the error as a traceback.
    assert "Compute Failed" not in capfd.readouterr().err
    assert not temporaries(out) and not list((out / "slices").iterdir())
    monkeypatch.delenv(DISK_FULL)
    manifest = pipeline.run(TINY, out, quiet=True, functions=FAKE, collect=False)
    assert manifest["stages"]["simulate"]["ran"] == 0 and manifest["stages"]["slices"]["ran"] == 3
    assert task_outputs(out) == task_outputs(reference)
