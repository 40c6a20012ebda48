"""The estimate that ``bullseye run`` puts into its report, as a task with a key.

Like the study's tasks (:mod:`bullseye.study.tasks`), the estimate of a run directory with
the shipped calibration has a key: the sha256 of the key of the run's collected outputs
(``report.html.done``, which chains through every task's key), the calibration file's bytes
and the bullseye version. Its record, ``estimate/estimate.done``, written after the report's
estimate section, holds the key, the sha256 of the report it left and the files it wrote; a
rerun whose key matches, whose report is that report and whose files all exist skips the
estimate (its figures alone take seconds). A report rewritten by the study (its section
then empty) has another sha256, so the estimate is put back into it.
"""

import hashlib
import json
import pickle
from pathlib import Path

from .._io import atomic_path, temporary_name
from .._version import __version__
from ..study._schema import file_hash
from ..study.collect import COLLECT_RECORD
from ..study.executor import start_guarded_python
from ..study.rundir import read_record

#: The estimate's record, in the run directory.
ESTIMATE_RECORD = Path("estimate") / "estimate.done"


def _sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def calibration_files(calibration=None):
    """The calibration files an estimate reads: the one given, or every shipped bundle."""
    # lazy, as the report's import below: a rerun whose estimate is up to date skips it
    # without importing the estimator (about a second; issue 24's rerun target)
    from .galaxy_run import shipped_bundles

    if calibration is not None:
        return [Path(calibration)]
    return sorted(shipped_bundles().values())


def estimate_key(run_dir, calibration=None):
    """sha256 (hex) of what the run's estimate is made from, or None without a record of
    the run's collected outputs (nothing to key it by: the estimate is then always made).
    ``calibration``: a bundle file, or None for the shipped ones."""
    collected = read_record(Path(run_dir) / COLLECT_RECORD)
    if collected is None or "key" not in collected:
        return None
    text = json.dumps(
        {
            "collected": collected["key"],
            "calibration_sha256": [file_hash(p) for p in calibration_files(calibration)],
            "bullseye_version": __version__,
        },
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _up_to_date(run_dir, key):
    """The record of an estimate with ``key`` that is still in the report, or None."""
    record = read_record(run_dir / ESTIMATE_RECORD)
    report = run_dir / "report.html"
    if key is None or record is None or record.get("key") != key or not report.exists():
        return None
    if not all((run_dir / p).exists() for p in record.get("files", [])):
        return None
    return record if record.get("report_sha256") == _sha256(report) else None


class EstimateAhead:
    """The run's estimate and its report section
    (:func:`bullseye.inference.report.estimate_section`) made in a process of its own,
    beside the study's tables and figures: on two cores the estimate then costs the run
    little more than drawing its figures. (A thread does not: the figures hold the GIL,
    and both ran slower than one after the other.)

    The process (:func:`_section_into`, with the pool workers' guard: it ends with this
    process) writes the section to a temporary in the run directory, which :meth:`result`
    reads and removes. Whatever goes wrong there (a crash, a kill, an error) gives None,
    and the caller makes the section as it would have without it."""

    def __init__(self, run_dir, calibration=None):
        self.run_dir = Path(run_dir)
        # a temporary of this process: a run killed before reading it leaves a stale one,
        # which the next run removes (bullseye.study.rundir.remove_stale_temporaries)
        self.path = self.run_dir / temporary_name("estimate-section.pickle")
        arguments = (str(self.run_dir), None if calibration is None else str(calibration))
        self._process = start_guarded_python(
            "from bullseye.inference.run_estimate import _section_into; "
            f"_section_into({arguments[0]!r}, {arguments[1]!r}, {str(self.path)!r})"
        )

    def wait(self):
        """Wait for the process, whatever it made; its file is removed."""
        self._process.wait()
        self.path.unlink(missing_ok=True)

    def result(self):
        """(section, refusal or None) as :func:`~bullseye.inference.report.
        estimate_section` returns them, or None when nothing usable came back."""
        self._process.wait()
        try:
            with open(self.path, "rb") as f:
                return pickle.load(f)
        except (OSError, EOFError, pickle.UnpicklingError):
            return None
        finally:
            self.path.unlink(missing_ok=True)


def _section_into(run_dir, calibration, path):
    """:class:`EstimateAhead`'s process: the section and refusal of
    :func:`~bullseye.inference.report.estimate_section`, pickled to ``path`` (written, then
    renamed)."""
    from .report import estimate_section

    made = estimate_section(Path(run_dir), calibration)
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        pickle.dump(made, f)


def start_estimate(run_dir, calibration=None):
    """Start the estimate beside the study's figures (:func:`bullseye.study.pipeline.run`'s
    ``ahead``): an :class:`EstimateAhead`, or None when the estimate of the outputs the run
    has is up to date (a rerun with nothing to do starts no process; should its tables
    change after all, :func:`estimate_run` makes the estimate itself)."""
    run_dir = Path(run_dir)
    if _up_to_date(run_dir, estimate_key(run_dir, calibration)) is not None:
        return None
    return EstimateAhead(run_dir, calibration)


def estimate_run(run_dir, calibration=None, executor=None, ahead=None):
    """The calibration's estimate of a finished run, into its report, unless up to date.

    Parameters
    ----------
    run_dir : path
        A run directory whose ``report.html`` has been written.
    calibration : path or None
        A galaxy calibration bundle (default: the shipped ones).
    executor : Executor or None
        Where the summaries of the run's boxes are measured.
    ahead : EstimateAhead or None
        The sampling, started beside the study's figures (:func:`start_estimate`).

    Returns
    -------
    refused : str or None
        The one line saying why the calibration does not apply, or None when estimated.
    made : bool
        False when an earlier run's estimate was up to date and kept.
    """
    from .report import estimate_into_report  # lazy: see calibration_files

    run_dir = Path(run_dir)
    key = estimate_key(run_dir, calibration)
    if (record := _up_to_date(run_dir, key)) is not None:
        if ahead is not None:
            ahead.wait()
        return record.get("refused"), False
    (run_dir / ESTIMATE_RECORD).unlink(missing_ok=True)
    refused = estimate_into_report(run_dir, calibration, executor, ahead)
    if key is not None and (run_dir / "report.html").exists():
        directory = run_dir / ESTIMATE_RECORD.parent
        files = sorted(
            str(p.relative_to(run_dir))
            for p in directory.glob("*")
            if p.is_file() and p.name != ESTIMATE_RECORD.name and ".tmp" not in p.name
        )
        record = {
            "key": key,
            "report_sha256": _sha256(run_dir / "report.html"),
            "refused": refused,
            "files": files,
            "bullseye_version": __version__,
        }
        directory.mkdir(parents=True, exist_ok=True)
        with atomic_path(run_dir / ESTIMATE_RECORD) as tmp:
            Path(tmp).write_text(json.dumps(record, indent=1, sort_keys=True))
    return refused, True
