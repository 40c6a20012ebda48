"""Comparisons between ensembles: which two samples a study tests against each other.

A :class:`Comparison` names two (model, space) samples of one per-slice statistic
(an entry of the statistics registry: ``void_ratio``, ``delta_phi``, ...), at one
filling factor for the statistics that have one. The paper's Tables 1-3 are one
list of them (see :mod:`bullseye.study.paper`); a study config may list others.

Whether a comparison is *paired* is never declared by hand: it follows from the
provenance of the two models (a tagged subset of the same run, or simulations
with shared seeds; docs/science.md section 6), and the study sets it when it
resolves the config.
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Comparison:
    """One test between two samples of a per-slice statistic.

    Attributes
    ----------
    table : str
        The label the rows are grouped by: ``"1"``, ``"2"``, ``"3"`` for the paper's
        tables, or a name of the user's.
    statistic : str
        Name of a per-slice statistic of the registry (``void_ratio``, ``delta_phi``, ...).
    model_a, space_a, model_b, space_b : str
        The two samples; a space is ``real`` or ``redshift``.
    filling_factor : float or None
        The filling factor (dimensionless, in (0, 1)) for statistics measured per
        filling factor; None for per-slice ones such as delta_phi.
    paired : bool
        The samples come from the same particles or the same seeds, so they can
        also be tested pair by pair. Derived from provenance, never declared.
    """

    table: str
    statistic: str
    model_a: str
    space_a: str
    model_b: str
    space_b: str
    filling_factor: float | None = None
    paired: bool = False
