"""The sections of a sweep spec, one parser each (:func:`jaxquad.spec.sweep.parse_spec` calls
them in a fixed order): the top-level settings, ``vehicle``, ``gains_file``, ``[fixed]``, ``[grid]``,
``[montecarlo]`` and the realism features they switch on, seed and chunk, ``stability_box``."""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import numpy as np

from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import (
    canonical_key,
    outer_keys_of_mapping,
    with_gains_table,
    with_values,
)
from jaxquad.physics.params import Params, validate
from jaxquad.sim.features import check_horizon, features_for_keys, with_features
from jaxquad.sim.settings import Settings
from jaxquad.spec.checks import support_ends
from jaxquad.spec.distributions import Distribution, parse_distribution
from jaxquad.spec.values import (
    NAMED_AXES,
    STATIC_AXES,
    axis_values,
    boolean,
    check_leaf_values,
    choice,
    integer,
    leaf_key,
    named_axis_values,
    public_key,
    read_toml,
    reason,
    section,
    spec_error,
    static_value,
    string,
)

SETTINGS_KEYS = (
    "controller",
    "law",
    "reference",
    "T",
    "dt",
    "dt_ctrl",
    "aero_moment",
    "x64",
    "checkpoint_every",
    "truncate_gradient",
    "stability",
    "stability_q",
    "rates",
    "latency_buffer",
    "outer",
)


#: Leaves that take whole numbers only: a grid axis or [fixed], never a Monte Carlo field.
WHOLE_NUMBER_KEYS = ("latency", "period", "rotor", "frame")


TOP_KEYS = {
    "name",
    "vehicle",
    "allow_inert",
    "description",
    "seed",
    "chunk",
    "gains_file",
    "fixed",
    "grid",
    "montecarlo",
    "report",
    "stability_box",
    *SETTINGS_KEYS,
}


#: Most Monte Carlo samples (per grid cell) a spec may ask for: the variant table alone
#: holds 8 bytes per sample and field, and 10^7 plants are beyond any study on one host.
MAX_SAMPLES = 10**7


MC_KEYS = {"samples", "sampler", "sensitivity", "fields"}


SAMPLERS = ("random", "sobol", "lhs")


def run_dtype(settings: Settings):
    """The numpy dtype the runs compute in: float64 with ``x64``, else float32."""
    return np.float64 if settings.x64 else np.float32


def parse_settings(raw: dict, path: str) -> Settings:
    """The top-level :data:`SETTINGS_KEYS` as :class:`Settings` (validated there)."""
    kwargs = {k: raw[k] for k in SETTINGS_KEYS if k in raw}
    if "controller" in kwargs and "law" in kwargs:
        raise spec_error(path, "law", "give controller or law (its older name), not both")
    _check_outer_given(
        kwargs.get("reference", Settings.reference), "outer" in kwargs, path, "outer"
    )
    try:
        return Settings(**kwargs)
    except ConfigError as exc:
        raise spec_error(path, exc.field.replace("settings.", ""), reason(exc)) from None
    except TypeError as exc:
        raise spec_error(path, "settings", str(exc)) from None


def _check_outer_given(reference: str, given: bool, path: str, where: str) -> None:
    """Refuse an outer loop (``outer`` or a ``settings.outer`` axis) for an angle reference,
    which no outer loop flies."""
    from jaxquad.references.registry import POSITION_REFERENCES

    if given and reference not in POSITION_REFERENCES:
        raise spec_error(
            path,
            where,
            f"not read by reference {reference!r}: the outer loop flies only position "
            f"references ({', '.join(POSITION_REFERENCES)})",
        )


def parse_vehicle(raw: dict, path: str) -> tuple[str, Params]:
    """``vehicle`` (default ``"paper"``) and its preset's parameters
    (:mod:`jaxquad.physics.presets`): the base every other section applies to."""
    from jaxquad.physics.presets import DEFAULT_VEHICLE, VEHICLES, vehicle_params

    name = raw.get("vehicle", DEFAULT_VEHICLE)
    choice(name, VEHICLES, path, "vehicle")
    return name, vehicle_params(name)


def parse_gains_file(raw: dict, path: str, base: Params | None = None) -> tuple[Params, list[str]]:
    """``base`` (default :class:`Params()`; a vehicle preset's), with the gains of
    ``gains_file`` (relative to the spec) if given over its gains, and the canonical keys
    that file sets (each must be read by a controller of the study)."""
    base = Params() if base is None else base
    if "gains_file" not in raw:
        return base, []
    name = string(raw["gains_file"], path, "gains_file", "a file name (relative to the spec)")
    gpath = os.path.join(os.path.dirname(path), name)
    try:
        table = read_toml(gpath)
        params = with_gains_table(table, base)
        outer = outer_keys_of_mapping(table)
    except ConfigError as exc:
        raise spec_error(path, "gains_file", str(exc)) from None
    keys = [
        canonical_key(f"gains.{ch}.{name}", base)
        for ch, names in table.get("gains", table).items()
        if ch not in ("tuned_for", "outer") and isinstance(names, dict)
        for name in names
    ]
    return params, keys + outer


def parse_fixed(raw: dict, base: Params, path: str, dtype) -> tuple[dict, Params]:
    """``[fixed]`` as {canonical key: float}, and ``base`` with those values (validated as
    the runs see them, in ``dtype``)."""
    fixed = {}
    for key, value in section(raw, "fixed", path).items():
        ckey = leaf_key(key, path, "[fixed]")
        value = _frame_names(ckey, value, path, f"[fixed] {key}")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise spec_error(path, f"[fixed] {key}", f"value {value!r} is not a number")
        fixed[ckey] = float(value)
    base = with_values(base, fixed)
    try:
        validate(base, dtype)
    except ConfigError as exc:
        raise spec_error(path, f"[fixed] {public_key(exc.field)}", reason(exc)) from None
    return fixed, base


def _frame_names(key: str, value, path: str, where: str):
    """A rotor layout's value, or a list of them, with the names ``"+"``, ``"x"`` as their
    leaf values (:func:`jaxquad.physics.frame.frame_value`); any other key's as given."""
    from jaxquad.physics.frame import frame_value, is_frame_key

    if not is_frame_key(key):
        return value
    try:
        if isinstance(value, list):
            return [frame_value(key, v) for v in value]
        if isinstance(value, dict) and isinstance(value.get("values"), list):
            return {**value, "values": [frame_value(key, v) for v in value["values"]]}
        return frame_value(key, value)
    except ConfigError as exc:
        raise spec_error(path, where, reason(exc)) from None


def parse_grid(axes: dict, settings: Settings, base: Params, path: str) -> dict:
    """``[grid]`` as {canonical key: (num,) values}; a static setting (:data:`STATIC_AXES`)
    keeps its ``settings.`` key and each of its values must make valid settings."""
    grid = {}
    for key, axis in axes.items():
        where = f"[grid] {key}"
        if key.startswith("settings."):
            if key not in STATIC_AXES:
                raise spec_error(
                    path, where, f"not a sweepable setting; allowed: {', '.join(STATIC_AXES)}"
                )
            named = key in NAMED_AXES
            grid[key] = (named_axis_values if named else axis_values)(axis, where, path)
            for v in grid[key]:
                try:
                    dataclasses.replace(settings, **{key.split(".", 1)[1]: static_value(key, v)})
                except ConfigError as exc:
                    raise spec_error(path, where, reason(exc)) from None
            continue
        ckey = leaf_key(key, path, "[grid]")
        axis = _frame_names(ckey, axis, path, where)
        grid[ckey] = axis_values(axis, where, path)
        check_leaf_values(base, ckey, grid[ckey], where, path, run_dtype(settings))
    return grid


def parse_montecarlo(
    raw: dict, grid: dict, base: Params, path: str, dtype=np.float64
) -> tuple[list[Distribution], Any, str, bool]:
    """``[montecarlo]``: (the fields' distributions, samples, sampler, sensitivity)."""
    mc_raw = section(raw, "montecarlo", path)
    for k in set(mc_raw) - MC_KEYS:
        raise spec_error(
            path, f"[montecarlo] {k}", f"unknown key; allowed: {', '.join(sorted(MC_KEYS))}"
        )
    mc = []
    for key, entry in section(mc_raw, "fields", path, "[montecarlo.fields]").items():
        ckey = leaf_key(key, path, "[montecarlo.fields]")
        if ckey in grid:
            raise spec_error(path, f"[montecarlo.fields] {key}", "is also a grid axis")
        where = f"[montecarlo.fields] {key}"
        mc.append(parse_distribution(ckey, entry, where, path, base, dtype))
    samples = mc_raw.get("samples", 0)
    if mc:
        integer(samples, path, "[montecarlo] samples", 1, MAX_SAMPLES)
    if mc_raw and not mc:
        raise spec_error(path, "[montecarlo] fields", "empty: name at least one field to sample")
    sampler = choice(mc_raw.get("sampler", "random"), SAMPLERS, path, "[montecarlo] sampler")
    sensitivity = boolean(mc_raw.get("sensitivity", False), path, "[montecarlo] sensitivity")
    if sensitivity and len(mc) < 2:
        raise spec_error(
            path,
            "[montecarlo] sensitivity",
            "needs at least two [montecarlo.fields]: with one field its Sobol indices are 1 "
            "by definition (first-order = total)",
        )
    if sensitivity and (samples & (samples - 1)):
        raise spec_error(
            path,
            "[montecarlo] samples",
            f"value {samples} must be a power of 2 with sensitivity = true",
        )
    return mc, samples, sampler, sensitivity


def with_realism(
    settings: Settings, base: Params, fixed: dict, grid: dict, mc: list, path: str
) -> Settings:
    """The settings with every optional part of the loop on that the study's keys touch
    (wind, sensing, faults, payload, ...: one compiled loop for every chunk), the delay line
    as long as the largest latency of any value, and the horizon checks of
    :func:`jaxquad.sim.features.check_horizon` made on the fixed and grid values now."""
    for d in mc:
        if d.key.rsplit(".", 1)[-1] in WHOLE_NUMBER_KEYS:
            raise spec_error(
                path,
                f"[montecarlo.fields] {public_key(d.key)}",
                "takes whole numbers only; allowed: a [grid] axis or a [fixed] value",
            )
    keys = list(fixed) + list(grid) + [d.key for d in mc]
    # the longest total delay: the common latency plus a channel's own, each at its largest
    common = max([fixed.get("sensor.latency", 0.0), *grid.get("sensor.latency", [])])
    own = [fixed[k] for k in fixed if k.endswith(".latency") and k != "sensor.latency"]
    own += [max(v) for k, v in grid.items() if k.endswith(".latency") and k != "sensor.latency"]
    latencies = [common + max(own, default=0.0)]
    settings = with_features(base, settings)
    settings = features_for_keys(keys, settings, int(max(latencies, default=0)))
    # a Monte Carlo field's support ends stand for every value it may draw (a tuner or a
    # falsifier draws them after the output folder exists)
    probes = [(d.key, support_ends(d, base), "[montecarlo.fields]") for d in mc]
    for key, values, label in [
        (None, None, "[fixed]"),
        *[(k, v, "[grid]") for k, v in grid.items()],
        *probes,
    ]:
        if key is not None and key.startswith("settings."):
            continue
        try:
            check = base if key is None else with_values(base, {key: np.asarray(values)})
            check_horizon(check, settings)
        except ConfigError as exc:
            raise spec_error(path, f"{label} {public_key(exc.field)}", reason(exc)) from None
    return settings


def parse_seed_and_chunk(raw: dict, path: str) -> tuple[int, int]:
    """``seed`` (uint32) and ``chunk`` (variants per compiled call, >= 1)."""
    from jaxquad.sim.batch import check_seed

    seed = raw.get("seed", 0)
    chunk = raw.get("chunk", 1024)
    try:
        check_seed(seed)
    except ConfigError as exc:
        raise spec_error(path, "seed", reason(exc)) from None
    return seed, integer(chunk, path, "chunk", 1)


def parse_box(box_raw: dict, path: str):
    """``stability_box`` as a :class:`~jaxquad.stability.a_priori.Box` (fields > 0;
    ``param_spread`` in [0, 1))."""
    from jaxquad.stability.a_priori import Box

    allowed_box = [f.name for f in dataclasses.fields(Box)]
    for k, v in box_raw.items():
        where = f"stability_box {k}"
        if k not in allowed_box:
            raise spec_error(path, where, f"unknown key; allowed: {', '.join(allowed_box)}")
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        if not number or not ((0 <= v < 1) if k == "param_spread" else (0 < v < math.inf)):
            raise spec_error(
                path,
                where,
                f"value {v!r} is out of range; allowed: "
                + ("0 <= value < 1" if k == "param_spread" else "finite and > 0"),
            )
    return Box(**{k: float(v) for k, v in box_raw.items()})
