"""The statistic sets a galaxy calibration is fitted on (:mod:`.galaxy_bundle`): their
components by kind, how the joint set is compressed, their descriptions, and the kind of a
summary component by its name. Apart from the bundle, so that a report can name the sets
without importing the calibrations' machinery (the GPs, scipy)."""

import numpy as np

from .._errors import BullseyeError

#: Component kinds of each statistic set (a component's kind: the part of its name before
#: ``_phi`` or ``_k``).
STATISTIC_SETS = {
    "paths": ("void_ratio", "structure_ratio"),
    "delta_phi": ("delta_phi",),
    "bullseye": ("void_ratio", "structure_ratio", "delta_phi"),
    "multipoles": ("p0", "p2"),
    "joint": ("void_ratio", "structure_ratio", "delta_phi", "p0", "p2"),
}
#: The blocks of a set compressed one by one, and each block's most components.
BLOCKS = {"joint": (("bullseye", 6), ("multipoles", 4))}
#: Each set in words (the report's titles).
SET_DESCRIPTIONS = {
    "paths": "median void and structure path ratios at the design's filling factors",
    "delta_phi": "median delta_phi = phi_L - phi_T",
    "bullseye": "paths and delta_phi",
    "multipoles": "P0 and P2 in two k bands, the tracer model marginalised",
    "joint": "paths, delta_phi and P0, P2 (each set compressed on its own)",
}


def component_kind(name):
    """The kind of a summary component: ``void_ratio``, ``delta_phi``, ``p0``, ..."""
    if name == "delta_phi":
        return name
    for sep in ("_phi", "_k"):
        if sep in name:
            return name.split(sep)[0]
    return name


def set_columns(names, statistic_set):
    """Indices into ``names`` of the components of ``statistic_set``."""
    if statistic_set not in STATISTIC_SETS:
        raise BullseyeError(f"statistic set {statistic_set!r}: one of {', '.join(STATISTIC_SETS)}")
    wanted = STATISTIC_SETS[statistic_set]
    columns = [i for i, n in enumerate(names) if component_kind(n) in wanted]
    if not columns:
        raise BullseyeError(f"statistic set {statistic_set!r}: no such component in the data")
    return np.array(columns, dtype=int)
