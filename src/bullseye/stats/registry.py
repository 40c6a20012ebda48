"""The per-slice statistics a study tests, tabulates and plots, by name.

Each :class:`Statistic` is one function of the per-slice measurement columns
(those of :func:`bullseye.stats.measure.measure_slices`) and says whether its
value depends on the filling factor (the path ratios of Thomas et al. 2003,
sec. 2.1) or is one value per slice (delta_phi, sec. 2.2). The per-slice table
(``slice_results.csv``) gets one column per entry, named after it; the tables,
figures and report iterate the entries, so adding a statistic is one function
and one :func:`register` call.
"""

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Statistic:
    """One per-slice statistic.

    Attributes
    ----------
    name : str
        Its column in the per-slice table, and its name in comparisons.
    compute : callable
        ``compute(columns) -> values``: ``columns`` maps the column names of
        :func:`~bullseye.stats.measure.measure_slices` to arrays of one row per
        slice and filling factor; ``values`` has one entry per row, NaN where
        the slice has no value (a per-slice statistic repeats its value on the
        rows of one slice).
    per_filling_factor : bool
        True when the value depends on the filling factor (one per row), False
        when it is one value per slice.
    unit : str
        Unit of its column, in words ("dimensionless ratio of ...").
    description : str
        What it is, with the paper's name for it and where the paper uses it.
    label : str
        Short name for titles and captions ("void paths"); default ``name``.
    symbol : str
        The quantity and its unit on an axis ("ratio L / T (dimensionless)");
        default ``name``.
    kind : str
        Its value in the ``kind`` column of ``tables/path_ratio_medians.csv``
        (per-filling-factor statistics); default ``name``.
    """

    name: str
    compute: Callable[[Mapping[str, np.ndarray]], np.ndarray]
    per_filling_factor: bool
    unit: str
    description: str
    label: str = ""
    symbol: str = ""
    kind: str = ""

    def __post_init__(self):
        for field in ("label", "symbol", "kind"):
            if not getattr(self, field):
                object.__setattr__(self, field, self.name)


def _ratio(los, transverse):
    # A slice with no path in one direction has NaN there (measure_slices); the
    # ratio is then NaN and that slice is left out at that filling factor.
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(los, dtype=np.float64) / np.asarray(transverse, dtype=np.float64)


def void_ratio(columns):
    """Void path ratio r_j = mean void path along the line of sight / transverse.

    Thomas et al. (2003) sec. 2.1 (eq. 2): per slice and filling factor,
    dimensionless; NaN where a direction has no void path.
    """
    return _ratio(columns["void_mean_los_cells"], columns["void_mean_transverse_cells"])


def structure_ratio(columns):
    """Structure path ratio: mean structure path along the line of sight / transverse.

    Thomas et al. (2003) sec. 2.1: per slice and filling factor, dimensionless;
    NaN where a direction has no structure path (the slice is left out and counted).
    """
    return _ratio(columns["structure_mean_los_cells"], columns["structure_mean_transverse_cells"])


def delta_phi(columns):
    """delta_phi = phi_L - phi_T: spanning filling factor along the line of sight minus across.

    Thomas et al. (2003) sec. 2.2: one value per slice (repeated on its rows),
    a dimensionless difference of filling factors; NaN where either is missing.
    """
    los = np.asarray(columns["spanning_phi_los"], dtype=np.float64)
    return los - np.asarray(columns["spanning_phi_transverse"], dtype=np.float64)


#: The statistics by name, in the order of their columns, tables and figures.
STATISTICS: dict[str, Statistic] = {}


def register(statistic, replace=False):
    """Add ``statistic`` to :data:`STATISTICS` (last); return it.

    Raises
    ------
    ValueError
        When its name is taken and ``replace`` is false (a programming error,
        not a user's).
    """
    if statistic.name in STATISTICS and not replace:
        raise ValueError(f"a statistic named {statistic.name!r} is registered already")
    STATISTICS[statistic.name] = statistic
    return statistic


def get(name):
    """The registered statistic ``name``; ``KeyError`` names the known ones."""
    try:
        return STATISTICS[name]
    except KeyError:
        raise KeyError(f"unknown statistic {name!r}; known: {', '.join(STATISTICS)}") from None


def per_filling_factor():
    """The registered statistics measured at each filling factor, in order."""
    return [s for s in STATISTICS.values() if s.per_filling_factor]


def per_slice():
    """The registered statistics with one value per slice, in order."""
    return [s for s in STATISTICS.values() if not s.per_filling_factor]


def derive(columns):
    """Every registered statistic of a table of measurement columns.

    Parameters
    ----------
    columns : mapping of str to array
        Columns of :func:`~bullseye.stats.measure.measure_slices` (more may be present).

    Returns
    -------
    dict of numpy.ndarray
        Statistic name -> one value per row, in registry order.
    """
    return {name: np.asarray(s.compute(columns)) for name, s in STATISTICS.items()}


register(
    Statistic(
        "void_ratio",
        void_ratio,
        per_filling_factor=True,
        unit="dimensionless ratio of mean void path lengths, line of sight / transverse",
        description="the paper's void path ratio r_j (sec. 2.1, eq. 2; Table 1, Fig. 5)",
        label="void paths",
        symbol="ratio L / T (dimensionless)",
        kind="void",
    )
)
register(
    Statistic(
        "structure_ratio",
        structure_ratio,
        per_filling_factor=True,
        unit="dimensionless ratio of mean structure path lengths, line of sight / transverse",
        description="the paper's structure path ratio (sec. 2.1, Fig. 5)",
        label="structure paths",
        symbol="ratio L / T (dimensionless)",
        kind="structure",
    )
)
register(
    Statistic(
        "delta_phi",
        delta_phi,
        per_filling_factor=False,
        unit="dimensionless difference of spanning filling factors, line of sight - transverse",
        description=(
            "the paper's delta_phi = phi_L - phi_T, filling factors at which the largest "
            "cluster first spans the slice (sec. 2.2; Tables 2-3)"
        ),
        label="delta_phi = phi_L - phi_T",
        symbol="delta_phi = phi_L - phi_T (filling factor)",
    )
)
