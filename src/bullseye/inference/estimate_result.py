"""What ``bullseye estimate`` returns, with either calibration: its rows and their text table.

The 0.8 grid estimator (:mod:`.estimate`) and the galaxy calibration's
(:mod:`.galaxy_run`) both hand the command and the report an :class:`Estimate`; its rows
carry ``<quantity>_median``, ``_lo68`` and ``_hi68`` (dimensionless) of f, f sigma8 and
Omega_m, which :func:`format_rows` prints.
"""

from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Estimate:
    """The rows of ``estimate.csv``, where it went, its figures, the one-line reasons of
    the run's models no calibration applies to (estimated are the others), and the
    calibration's precision table (:attr:`bullseye.inference.calibration.Calibration.precision`,
    None without one), for the report's section."""

    rows: list
    output: Path
    figures: list = field(default_factory=list)
    refused: list = field(default_factory=list)
    precision: dict | None = None


def format_rows(rows):
    """The rows as an aligned text table: f and f sigma8 with their 68% intervals."""
    lines = [f"{'data':<22} {'statistics':<18} {'f (68%)':<24} {'f sigma8 (68%)':<24} Omega_m"]
    for r in rows:
        label = r["statistics"] + (" (b known)" if r["b_known"] else "")

        def interval(q, r=r):
            return f"{r[q + '_median']:.3f} [{r[q + '_lo68']:.3f}, {r[q + '_hi68']:.3f}]"

        lines.append(
            f"{r['data']:<22} {label:<18} {interval('f'):<24} {interval('f_sigma8'):<24} "
            f"{interval('omega_m')}"
        )
    return "\n".join(lines)
