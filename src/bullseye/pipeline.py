"""Stable import path of the study runner: ``bullseye.pipeline.run(config, out_dir)``.

The runner lives in :mod:`bullseye.study.pipeline`; this module re-exports its
public functions so that scripts written against earlier versions keep working.
"""

from .study.pipeline import check_out_dir, collect_outputs, plan, run

__all__ = ["check_out_dir", "collect_outputs", "plan", "run"]
