"""Dotted keys on the parameter tree: check one (:func:`canonical_key`), read the leaf at one
(:func:`get`), replace leaves (:func:`with_values`), parse ``KEY=VALUE`` overrides and a
``gains.toml`` table.

Keys address leaves the same way everywhere (CLI ``--set``, sweep, tuning and falsify
specs): ``plant.m``, ``gains.z.lambda`` (alias of ``gains.z.lam``), ``wind.gust.x.amp``. The
leaves' dotted names and the public spelling of aliases are
:func:`jaxquad.physics.param_base.leaf_paths` and
:func:`~jaxquad.physics.param_base.public_name`; their ranges,
:func:`jaxquad.physics.params.validate`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from jaxquad.errors import ConfigError
from jaxquad.physics.frame import frame_value, is_frame_key
from jaxquad.physics.param_base import ALIASES, PUBLIC, public_name
from jaxquad.physics.params import Gains, Params
from jaxquad.physics.state import CHANNELS


def _resolve(obj, parts: list[str], full: str):
    """Walk ``parts`` into ``obj``; return the list of (container, field name) visited."""
    chain = []
    for part in parts:
        name = ALIASES.get(part, part)
        fields = _fields_of(obj)
        if fields is None or name not in fields:
            allowed = (
                ", ".join(PUBLIC.get(f, f) for f in fields)
                if fields
                else "(a leaf has no sub-fields)"
            )
            raise ConfigError(full, f"unknown key {part!r}; allowed here: {allowed}")
        chain.append((obj, name))
        obj = getattr(obj, name)
    return chain, obj


def _fields_of(obj):
    if dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj)]
    if hasattr(obj, "_fields"):
        return list(obj._fields)
    return None


def _replace(obj, name, value):
    if dataclasses.is_dataclass(obj):
        return dataclasses.replace(obj, **{name: value})
    return obj._replace(**{name: value})


def canonical_key(key: str, params: Params | None = None) -> str:
    """Validate a dotted key against the tree and return it with aliases resolved.

    ``gains.z.lambda`` -> ``gains.z.lam``. Raises :class:`ConfigError` for unknown keys and
    for keys that name a subtree rather than a leaf.
    """
    params = Params() if params is None else params
    chain, leaf = _resolve(params, key.split("."), key)
    if _fields_of(leaf) is not None:
        raise ConfigError(
            key, f"names a group, not a value; add one of: {', '.join(_fields_of(leaf))}"
        )
    return ".".join(name for _, name in chain)


def get(params: Params, key: str):
    """The leaf at a dotted key."""
    return _resolve(params, key.split("."), key)[1]


def with_values(params: Params, values: dict[str, Any]) -> Params:
    """Return ``params`` with the leaves at the given dotted keys replaced.

    Works with traced values too, so ``jax.vmap(lambda v: run(with_values(base, v)))`` sweeps
    any leaf. Keys are checked (``ConfigError`` on an unknown one); ranges are not; call
    :func:`~jaxquad.physics.params.validate` on the result for that.
    """
    for key, value in values.items():
        chain, leaf = _resolve(params, key.split("."), key)
        if _fields_of(leaf) is not None:
            raise ConfigError(
                key, f"names a group, not a value; add one of: {', '.join(_fields_of(leaf))}"
            )
        new = value
        for obj, name in reversed(chain):
            new = _replace(obj, name, new)
        params = new
    return params


def parse_value(key: str, text: str) -> float:
    """Parse the VALUE of a ``KEY=VALUE`` override: a float, or ``inf``; for a rotor layout
    (``plant.frame``, ``model.frame``) also its name, ``+`` or ``x``."""
    try:
        return float(text)
    except ValueError:
        if is_frame_key(key):
            return frame_value(key, text)
        raise ConfigError(key, f"value {text!r} is not a number") from None


def parse_assignments(items: list[str], params: Params | None = None) -> dict[str, float]:
    """Parse ``["plant.m=0.6", "gains.z.lambda=40"]`` into ``{"plant.m": 0.6, ...}``."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(item, "expected KEY=VALUE, e.g. plant.m=0.6")
        key, text = item.split("=", 1)
        key = canonical_key(key.strip(), params)
        out[key] = parse_value(key, text.strip())
    return out


def gains_from_mapping(table: dict, base: Gains | None = None) -> Gains:
    """Build :class:`Gains` from a nested mapping ``{"z": {"lambda": 40, ...}, ...}``.

    This is the layout of a ``gains.toml`` file (written by the tuner, read by
    ``jaxquad simulate --gains FILE``). Unknown channels or gain names raise ConfigError.
    """
    params = Params(gains=base or Gains())
    table = table.get("gains", table)
    flat = {}
    for channel, entries in table.items():
        # provenance written by the tuner, and the outer loop's gains (outer_from_mapping)
        if channel in ("tuned_for", "outer"):
            continue
        if channel not in CHANNELS or not isinstance(entries, dict):
            raise ConfigError(
                f"gains.{channel}", f"unknown channel; allowed: {', '.join(CHANNELS)}"
            )
        for name, value in entries.items():
            key = canonical_key(f"gains.{channel}.{name}", params)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ConfigError(public_name(key), f"value {value!r} is not a number")
            flat[key] = float(value)
    return with_values(params, flat).gains


def outer_keys_of_mapping(table: dict) -> list[str]:
    """Canonical ``outer.*`` keys of a gains file's ``[outer]`` table (``kp_xy = 4.0``: the
    outer loop's gains, written when ``jaxquad tune`` tuned the x, y channels)."""
    entries = table.get("gains", table).get("outer", {})
    if not isinstance(entries, dict):
        raise ConfigError("outer", "must be a table of outer-loop gains, e.g. kp_xy = 4.0")
    keys = []
    for name, value in entries.items():
        key = canonical_key(f"outer.{name}")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(public_name(key), f"value {value!r} is not a number")
        keys.append(key)
    return keys


def with_gains_table(table: dict, base: Params) -> Params:
    """``base`` with a gains file's channel gains (:func:`gains_from_mapping`) and its
    ``[outer]`` gains (:func:`outer_keys_of_mapping`) applied."""
    import dataclasses

    out = dataclasses.replace(base, gains=gains_from_mapping(table, base.gains))
    entries = table.get("gains", table).get("outer", {})
    keys = outer_keys_of_mapping(table)
    return with_values(out, {k: float(entries[k.split(".", 1)[1]]) for k in keys})


def changed_leaves(params: Params) -> list[tuple[str, Any]]:
    """``[(dotted key, value)]`` of every leaf of ``params`` that differs from ``Params()``'s,
    in the tree's order: the parameters' identity independent of leaves a run leaves at
    their defaults (so a leaf added to the tree later, default off, keeps every earlier
    study's identity). Values as given (a float, or an array's list)."""
    import jax
    import numpy as np

    from jaxquad.physics.param_base import dotted

    defaults = dict(
        (dotted(path), leaf) for path, leaf in jax.tree_util.tree_flatten_with_path(Params())[0]
    )
    out = []
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        key = dotted(path)
        value = np.asarray(leaf)
        if key not in defaults or not np.array_equal(value, np.asarray(defaults[key])):
            out.append((key, value.tolist()))
    return out
