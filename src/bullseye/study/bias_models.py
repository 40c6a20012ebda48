"""A study's models as the bias-sensitivity analysis sees them (:mod:`bullseye.study.bias_study`).

The analysis works on plain descriptors, not on the config: a :class:`Variant` per model (a
tagged model names its unbiased parent: the untagged model of the same particles and the same
slicing), a :class:`Reference` per slicing setting (the highest and the lowest Omega_m among the
untagged models sliced that way: the lever arm that turns a ratio shift into an Omega_m shift),
and the measured b of each tagged model's realizations. This module reads them off a
:class:`~bullseye.study.config.RunConfig` and the bias tasks' records.
"""

from .bias_shifts import Reference, Variant, slicing_key


def _slicing(config, model):
    """(smoothing fraction, thickness in cells) of a model's slices."""
    settings = config.slices_of(model.name)
    return slicing_key(settings.smoothing_fraction, settings.thickness)


def _tag(model):
    """The tag a model's slices carry: its own, or that of the model it views (or None)."""
    return model.root.tag


def variants(config, nu_of=None):
    """One :class:`Variant` per model of the study.

    A tagged model (or a view of one) gets as ``parent`` the untagged model of the same
    particles and slicing; without one it is left out (it has nothing to be compared with).

    Parameters
    ----------
    config : RunConfig
    nu_of : dict, optional
        model name -> the nu its tags were drawn at (for ``target_bias`` tags, whose nu is
        found per realization); default the tag's own ``nu``.
    """
    nu_of = nu_of or {}
    untagged = {}
    for m in config.models:
        if _tag(m) is None:
            untagged.setdefault((m.particles.name, _slicing(config, m)), m.name)
    out = []
    for m in config.models:
        tag, slicing = _tag(m), _slicing(config, m)
        if tag is None:
            out.append(Variant(m.name, None, None, None, *slicing))
            continue
        parent = untagged.get((m.particles.name, slicing))
        if parent is not None:
            nu = nu_of.get(m.root.name, tag.nu)
            out.append(Variant(m.name, parent, tag.kernel, float(nu), *slicing))
    return out


def omega_m(model):
    """Omega_m today of a model's particles: its cosmology when simulated, the ``omega_m``
    attribute of its first snapshot file otherwise (None when that cannot be read)."""
    own = model.particles
    if own.source == "simulate":
        return own.omega_m
    import h5py

    try:
        with h5py.File(own.snapshots[0], "r") as f:
            return float(f.attrs["omega_m"])
    except (OSError, KeyError, IndexError):
        return None


def references(config):
    """One :class:`Reference` per slicing setting with two Omega_m values.

    The high model is the untagged model (or view of one) of the largest Omega_m at that
    setting (:func:`omega_m`), the low one that of the smallest; the first of the config's
    order wins a tie. ``paired`` follows provenance (:func:`bullseye.study.models.paired`).
    """
    from .models import paired

    by_slicing = {}
    for m in config.models:
        omega = omega_m(m) if _tag(m) is None else None
        if omega is not None:
            by_slicing.setdefault(_slicing(config, m), []).append((omega, m))
    out = []
    for slicing, models in by_slicing.items():
        (o_high, high), (o_low, low) = max(models, key=_first), min(models, key=_first)
        if o_high != o_low:
            out.append(Reference(high.name, low.name, o_high, o_low, *slicing, paired(high, low)))
    return out


def _first(pair):
    return pair[0]


def b_values(config, tasks, records):
    """model -> {realization: measured b_sigma8} of every tagged model and view of one.

    Read from the bias tasks' records (:func:`bullseye.study.stages.bias`).
    """
    measured = {}
    for name, task in tasks.items():
        if task.kind == "bias" and name in records:
            model = name.split("/")[1]
            result = records[name]["result"]
            measured.setdefault(model, {})[task.params["realization"]] = result["b_sigma8"]
    return {
        m.name: measured[m.root.name]
        for m in config.models
        if _tag(m) is not None and m.root.name in measured
    }


def nu_values(tasks, records):
    """tagged model -> the mean over realizations of the nu its tags were drawn at."""
    found = {}
    for name, task in tasks.items():
        if task.kind == "bias" and name in records:
            nu = records[name]["result"].get("nu")
            if nu is not None:
                found.setdefault(name.split("/")[1], []).append(float(nu))
    return {model: sum(v) / len(v) for model, v in found.items()}


def bias_study_inputs(config, tasks, records):
    """``(variants, b_values, references, default_slicing)`` of a study, or None when it has
    no tagged model with a parent or no Omega_m lever arm (then there is nothing to judge)."""
    found = variants(config, nu_values(tasks, records))
    refs = references(config)
    if not refs or not any(v.parent is not None for v in found):
        return None
    default = slicing_key(config.slices.smoothing_fraction, config.slices.thickness)
    return found, b_values(config, tasks, records), refs, default
