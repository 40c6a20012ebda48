"""The model keys of bullseye 0.3, as models, and the config hash of the studies they express.

Before studies were lists of models, a config named the paper's three models by
keys of its tables: ``omega_m_high``, ``omega_m_low``, ``flat_low``, ``sigma8`` and
``gamma`` under ``[simulation]``, ``share_seeds`` at the top, ``nu`` and
``target_bias`` under ``[statistics]`` (the tagging of ``high_biased``), or a
``[snapshots]`` table of labels. Those keys keep working: :func:`paper_models` and
:func:`snapshot_models` translate them into the same models list, and
:func:`old_keys` reads them back from a models list that they can express.

A study the old keys can express keeps the config hash it had under 0.3
(:func:`old_hash_dict`), so its default run directory keeps its name. 0.3 tagged on
the point-sampled linear density (the ``grid`` kernel); a study tagging with another
kernel, such as the ``cic`` default, adds its kernel to that hash.
"""

import dataclasses

from .._errors import BullseyeError
from . import _schema
from .models import Model, Tag, check_tag

#: The 0.3 model keys, by table, with their defaults (the paper's, sec. 2).
SIMULATION_KEYS = {
    "sigma8": 0.93,
    "gamma": 0.225,
    "omega_m_high": 1.0,
    "omega_m_low": 0.34,
    "flat_low": False,
}
STATISTICS_KEYS = {"nu": 1.0, "target_bias": 0.0}
TOP_KEYS = {"share_seeds": False}
KINDS = {
    "sigma8": float,
    "gamma": float,
    "omega_m_high": float,
    "omega_m_low": float,
    "flat_low": bool,
    "nu": float,
    "target_bias": float,
    "share_seeds": bool,
}
#: The keys of each settings table in 0.3; a field added since then must be at its
#: default for a study to keep its 0.3 hash.
OLD_SETTINGS = {
    "simulation": ("n_side", "box_size", "a_start", "steps", "mesh_factor", "lpt_order"),
    "slices": ("stride", "thickness", "smoothing_fraction", "cell_size", "spaces", "axes"),
    "statistics": ("filling_factors", "path_stride", "test_filling_factor"),
}


#: The tagging field of 0.3 (``ic/delta_linear`` as stored), which its hash implies.
OLD_KERNEL = "grid"


def _tag(of, nu, target_bias, kernel, radius):
    check_tag("statistics", nu, target_bias)
    # 0.3 ignored nu when target_bias was set; the tag keeps only what is used.
    if target_bias:
        return Tag(of, 1.0, target_bias, kernel, radius)
    return Tag(of, nu, 0.0, kernel, radius)


def paper_models(
    omega_m_high=1.0,
    omega_m_low=0.34,
    flat_low=False,
    sigma8=0.93,
    gamma=0.225,
    share_seeds=False,
    nu=1.0,
    target_bias=0.0,
    kernel="cic",
    radius=None,
):
    """The paper's three models (sec. 2): high, its tagged subset high_biased, low.

    Both simulated models are open (Omega_Lambda = 0) unless ``flat_low`` makes the
    low one flat; ``share_seeds`` puts both in the seed group ``shared``. high_biased
    tags with ``kernel`` (default ``"cic"``, the paper's CIC smoothing; ``radius`` in
    Mpc/h for ``"gaussian"``).
    """
    group = "shared" if share_seeds else None
    high = Model("high", omega_m_high, 0.0, sigma8=sigma8, gamma=gamma, seed_group=group)
    omega_lambda = 1.0 - omega_m_low if flat_low else 0.0
    low = Model("low", omega_m_low, omega_lambda, sigma8=sigma8, gamma=gamma, seed_group=group)
    biased = Model("high_biased", tag=_tag(high, nu, target_bias, kernel, radius))
    return (high, biased, low)


def snapshot_models(snapshots, nu=1.0, target_bias=0.0, kernel="cic", radius=None):
    """Models of snapshot files, ``((label, paths), ...)``; ``high`` also gets high_biased
    (tagged with ``kernel`` and ``radius``, as :func:`paper_models`).

    high_biased is dropped when the high files carry no ``ic/delta_linear`` to tag
    (the study's plan says so in its log).
    """
    models = []
    for label, paths in snapshots:
        if label == "high_biased":
            raise BullseyeError(f"snapshots.{label}: high_biased is made by tagging the high files")
        models.append(Model(label, snapshots=tuple(paths)))
        if label == "high":
            tag = _tag(models[-1], nu, target_bias, kernel, radius)
            models.append(Model("high_biased", tag=tag))
    return tuple(models)


def read_snapshots_table(key, table, base_dir):
    """``{label: pattern or [patterns]}`` -> ``((label, (paths...)), ...)``."""
    if not isinstance(table, dict) or not table:
        raise BullseyeError(f"{key}: expected a table of label = pattern(s)")
    result = []
    for label, patterns in table.items():
        name = f"{key}.{label}"
        _schema.check_label(name, label)
        if label == "high_biased":
            raise BullseyeError(f"{name}: high_biased is made by tagging the high snapshots")
        result.append((label, _schema.resolve_patterns(name, patterns, base_dir)))
    return tuple(result)


def tag_keys(models):
    """``(nu, target_bias, kernel, radius)`` of the tagging of ``high_biased``, or the
    defaults."""
    biased = next((m for m in models if m.name == "high_biased" and m.source == "tag"), None)
    if biased is None:
        return STATISTICS_KEYS["nu"], STATISTICS_KEYS["target_bias"], "cic", None
    tag = biased.tag
    return tag.nu, tag.target_bias, tag.kernel, tag.radius


def old_keys(models):
    """The 0.3 keys that translate into ``models``, or None when none do.

    Returns a dict of every key of :data:`SIMULATION_KEYS`, :data:`STATISTICS_KEYS`,
    :data:`TOP_KEYS`, ``snapshots`` (empty for simulated studies), and the ``kernel``
    and ``radius`` of high_biased's tagging (0.3's keys had none: their kernel was
    :data:`OLD_KERNEL`).
    """
    keys = {**SIMULATION_KEYS, **STATISTICS_KEYS, **TOP_KEYS, "snapshots": ()}
    tagging = ("nu", "target_bias", "kernel", "radius")
    keys.update(zip(tagging, tag_keys(models), strict=True))
    if all(m.source == "snapshots" or m.name == "high_biased" for m in models):
        keys["snapshots"] = tuple((m.name, m.snapshots) for m in models if m.source != "tag")
        try:
            translated = snapshot_models(keys["snapshots"], *(keys[k] for k in tagging))
        except BullseyeError:
            return None
        return keys if keys["snapshots"] and translated == tuple(models) else None
    if [m.name for m in models] != ["high", "high_biased", "low"]:
        return None
    high, _, low = models
    keys.update(
        omega_m_high=high.omega_m,
        omega_m_low=low.omega_m,
        flat_low=low.omega_lambda != 0.0,
        sigma8=high.sigma8,
        gamma=high.gamma,
        share_seeds=high.seed_group == "shared",
    )
    simulation = {k: keys[k] for k in (*SIMULATION_KEYS, *TOP_KEYS, *tagging)}
    try:
        translated = paper_models(**simulation)
    except BullseyeError:
        return None
    return keys if translated == tuple(models) else None


def translate(base_models, given):
    """The models of a config that sets the 0.3 keys ``given`` over a base's models."""
    keys = old_keys(base_models)
    if keys is None:
        name = next(iter(given))
        raise BullseyeError(
            f"{name}: the base config's models are not the paper's high, high_biased and low; "
            "write the study as [[models]]"
        )
    keys.update(given)
    if keys["snapshots"]:
        tagging = (keys[k] for k in ("nu", "target_bias", "kernel", "radius"))
        return snapshot_models(keys["snapshots"], *tagging)
    del keys["snapshots"]
    return paper_models(**keys)


def old_hash_dict(config):
    """The dict that 0.3 hashed for ``config``, or None when 0.3 could not express it."""
    if config.comparisons:
        return None
    keys = old_keys(config.models)
    if keys is None or any(m.realizations is not None for m in config.models):
        return None
    d = {}
    for section, names in OLD_SETTINGS.items():
        settings = getattr(config, section)
        for f in dataclasses.fields(settings):
            if f.name not in names and f.name != "seed" and getattr(settings, f.name) != f.default:
                return None
        d[section] = {name: getattr(settings, name) for name in names}
    d["statistics"].update(nu=keys["nu"], target_bias=keys["target_bias"])
    if keys["kernel"] != OLD_KERNEL:
        d["statistics"]["kernel"] = keys["kernel"]
        if keys["radius"] is not None:
            d["statistics"]["radius"] = keys["radius"]
    d["snapshots"] = {label: list(paths) for label, paths in keys["snapshots"]}
    if keys["snapshots"]:
        del d["simulation"]
        return d
    d["simulation"].update({k: keys[k] for k in SIMULATION_KEYS})
    d.update(realizations=config.realizations, seed=config.seed, share_seeds=keys["share_seeds"])
    return d
