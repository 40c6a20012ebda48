"""``bullseye calibrate``: run the calibration grid and write the calibration file.

The grid (:mod:`bullseye.inference.grid`) is an ordinary study, run by the resumable
pipeline on any executor (local processes or Dask), without its tables and figures.
Each node's per-realization summaries (:mod:`bullseye.inference.summaries`), the
emulator of their means (:class:`bullseye.stats.emulator.Emulator`) and the setup they
were made with (:mod:`bullseye.inference.setup`) go into one HDF5 file
(:mod:`bullseye.inference.calibration`), with the config's text and hash and the
held-out declaration, so that the validation can show its boxes were kept apart.
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np

from .._errors import BullseyeError
from ..study.pipeline import run
from . import grid as grid_module
from .calibration import (
    Calibration,
    fit_model,
    nodes_from_summaries,
    provenance_of,
    write_calibration,
)
from .robustness import precision_answer, precision_rows
from .setup import common_tracer_kind, compare, setup_of
from .summaries import study_summaries, summary_units


def _say(message, quiet):
    if not quiet:
        print(message, file=sys.stderr, flush=True)


def calibration_setup(config, summaries):
    """The setup of the grid (every node's, checked equal), with the tracer-density range."""
    setups = [setup_of(config, name) for name in summaries]
    for other in setups[1:]:
        # the kinds are checked together below: tags and all particles are one family
        if differences := compare(setups[0], other, unknown="skip", tracer_kind=False):
            raise BullseyeError(f"calibration: the nodes differ in setup: {differences[0]}")
    try:
        kind = common_tracer_kind(s.tracer_kind for s in setups)
    except BullseyeError as exc:
        raise BullseyeError(f"calibration: {exc}") from None
    densities = np.concatenate([s.tracer_density for s in summaries.values()])
    return dataclasses.replace(setups[0], tracer_kind=kind).with_tracer_density(densities)


def calibrate(
    config_path=None, out_dir=None, output=None, executor=None, quiet=False, precision=True
):
    """Run (or resume) the calibration grid and write its calibration file.

    Parameters
    ----------
    config_path : path or None
        Calibration config (default: the package's ``data/calibration.toml``).
    out_dir : path or None
        Run directory of the grid (default ``bullseye-calibration-<config hash>``).
    output : path or None
        Calibration file (default ``<out_dir>/calibration.h5``).
    executor : bullseye.study.executor.Executor or None
    quiet : bool
    precision : bool
        Also compute the precision table (:func:`~.robustness.precision_rows`, a minute
        or two) that every estimate's report shows.

    Returns
    -------
    Path
        The calibration file.
    """
    spec = grid_module.load_spec(config_path)
    config = grid_module.calibration_config(spec)
    out_dir = Path(out_dir or f"bullseye-calibration-{config.hash()[:12]}")
    run(config, out_dir, executor=executor, quiet=quiet, collect=False)
    _say("calibrate: summaries of every node", quiet)
    summaries = study_summaries(out_dir, config, executor=executor)
    names = tuple(next(iter(summaries.values())).names)
    anchor_group = spec.anchor.seed_group if spec.anchor else None
    nodes = nodes_from_summaries(config, summaries, spec.grid.background, anchor_group)
    setup = calibration_setup(config, summaries)
    for anchor_set in spec.anchor_sets:
        nodes += anchor_set_nodes(spec, anchor_set, out_dir, setup, executor, quiet)
    _say("calibrate: fitting the emulator", quiet)
    model = fit_model(names, nodes, spec.grid.background)
    table = None
    if precision:
        _say("calibrate: the precision table (noiseless data at two volumes)", quiet)
        try:
            rows = precision_rows(model, setup.box_size)
            table = {"rows": rows, "answer": precision_answer(rows)}
        except BullseyeError as exc:  # e.g. a grid with one sigma8: no posterior over it
            _say(f"calibrate: no precision table ({exc})", quiet)
    calibration = Calibration(
        provenance=provenance_of(spec, config),
        setup=setup,
        names=names,
        units=tuple(summary_units(names)),
        nodes=nodes,
        # the grid's own fit: reading the file anchors it again from the anchor's nodes
        emulator=getattr(model.emulator, "base", model.emulator).to_arrays(),
        precision=table,
    )
    output = Path(output or out_dir / "calibration.h5")
    write_calibration(output, calibration)
    _say(f"calibrate: wrote {output} ({len(nodes)} nodes, {len(names)} summaries)", quiet)
    return output


def anchor_set_nodes(spec, anchor_set, out_dir, setup, executor=None, quiet=False):
    """Run (or resume) one ``[[anchor_sets]]`` study and return its tagged subsets as
    anchor nodes (role ``anchor``, named ``<seed_group>.<model>``).

    Its snapshots and slices may have been deleted once measured (a retired held-out
    run directory): they are not remade (``remake_intermediates=False``). Its setup must
    be the grid's (``setup``), tracer density aside.
    """
    config = grid_module.anchor_set_config(spec, anchor_set)
    directory = grid_module.anchor_set_dir(out_dir, anchor_set)
    _say(f"calibrate: anchor set {anchor_set.seed_group} in {directory}", quiet)
    run(
        config,
        directory,
        executor=executor,
        quiet=quiet,
        collect=False,
        remake_intermediates=False,
    )
    tagged = [m.name for m in config.models if m.tag is not None]
    summaries = study_summaries(directory, config, models=tagged, executor=executor)
    for name in tagged:
        differences = compare(setup, setup_of(config, name), unknown="skip")
        differences = [d for d in differences if not d.startswith("tracer density")]
        if differences:
            raise BullseyeError(
                f"anchor set {anchor_set.seed_group}: its setup differs from the grid's: "
                f"{differences[0]}"
            )
    nodes = nodes_from_summaries(config, summaries, spec.grid.background)
    return tuple(
        dataclasses.replace(n, model=f"{anchor_set.seed_group}.{n.model}", role="anchor")
        for n in nodes
    )


__all__ = ["anchor_set_nodes", "calibrate", "calibration_setup"]
