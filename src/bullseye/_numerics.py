"""The version of each stage's numbers: what a cached result's key holds.

A task's key (:mod:`bullseye.study.tasks`) once held the package version, so every release
reran every run directory, even one that changed no number. They hold instead the entry of their
stage here: the bullseye release in which that stage's output last changed. A change that
alters a stage's numbers (a kernel, a default, a fix) bumps its entry to the coming release;
a stage's entry never moves backwards. Every output still records the package version that
wrote it (``bullseye_version``).

The entries start at 0.5.0: no stage's numbers changed in 0.6.0 (its keys held "0.6.0",
so a run directory of 0.6.0 reruns once; those of 0.5.0, the shipped calibration's
included, resume). The ``multipoles`` stage is new in 0.8.0; it took over the Kaiser
beta's own cache (``inference/kaiser``, whose keys held "0.5.0": they are kept, for reading,
in :mod:`bullseye.inference.kaiser`), measuring the same numbers.
"""

#: Stage (task kind) -> the release whose numbers its outputs are.
STAGE_VERSIONS = {
    "simulate": "0.5.0",
    "halos": "0.9.0",
    "bias": "0.5.0",
    "tracers": "0.9.0",
    "points": "0.5.0",
    "slices": "0.5.0",
    "statistics": "0.5.0",
    "multipoles": "0.8.0",
}


def stage_version(kind):
    """The numbers' version of stage ``kind`` (a key of :data:`STAGE_VERSIONS`)."""
    return STAGE_VERSIONS[kind]
