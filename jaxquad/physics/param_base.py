"""What every parameter module builds on: the pytree registration of a parameter class, the
allowed range of a leaf (:class:`Range` and its predicates), the :class:`Part` an optional
part of the tree (a plug-in's parameters) declares, and the dotted names of the leaves.

The tree itself is assembled in :mod:`jaxquad.physics.params`; each plug-in's parameters live
beside the plug-in (``environment/disturbance_params.py``, ``environment/wind_params.py``,
``sensing/sensor_params.py``, ``physics/actuation_params.py``) and import only this module.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import jax
import numpy as np


def pytree(cls):
    """Register a frozen dataclass as a pytree whose fields are all leaves (or subtrees)."""
    names = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])


# ----------------------------------------------------------------------------- ranges
def positive(v):
    return v > 0


def non_negative(v):
    return v >= 0


def whole(v):
    return v == np.round(v)


def finite(v):
    return np.ones_like(v, bool)


class Range(NamedTuple):
    """The allowed values of a leaf: ``pred`` (on finite values, elementwise), the text users
    read (``"> 0"``), and whether ``inf`` is allowed too (every other non-finite is not)."""

    pred: Callable
    text: str
    inf_ok: bool = False


POSITIVE = Range(positive, "> 0")
NON_NEGATIVE = Range(non_negative, ">= 0")
FINITE = Range(finite, "finite")


def differs(tree, default) -> bool:
    """True when any leaf of ``tree`` differs from the same leaf of ``default`` (concrete)."""
    return any(
        np.any(np.asarray(a) != np.asarray(b))
        for a, b in zip(jax.tree.leaves(tree), jax.tree.leaves(default))
    )


# ----------------------------------------------------------------------------- optional parts
class Feature(NamedTuple):
    """A static :class:`~jaxquad.sim.settings.Settings` flag that turns a part of the loop on.

    Attributes:
        flag: the Settings field (``"wind"``).
        uses: ``uses(params) -> bool``: do these (concrete) parameters need it on.
        prefixes: the dotted keys whose variation (by a tuner or falsifier) needs it on.
    """

    flag: str
    uses: Callable[[Any], bool]
    prefixes: tuple[str, ...]


class Part(NamedTuple):
    """An optional part of the parameter tree: a plug-in's parameters, declared in the
    plug-in's own parameter module and listed once in :data:`jaxquad.physics.params.PARTS`.

    Attributes:
        field: its field of :class:`~jaxquad.physics.params.Params` (``"wind"``).
        cls: its class (the field's default is ``cls()``).
        ranges: the allowed range of each leaf, by its key below ``field``
            (``"turbulence.altitude"``); a leaf not named is only required to be finite.
        features: the Settings flags it turns on, in the order they are listed to users.
        describe: ``describe(names) -> (unit, meaning)`` of a key given as the list of its
            names below ``field`` (``["turbulence", "w20"]``): what ``jaxquad keys`` prints.
        check: ``check(params, dtype)``: a check of several leaves together (raise
            :class:`~jaxquad.errors.ConfigError`), after every leaf's range; None if none.
    """

    field: str
    cls: type
    ranges: Mapping[str, Range]
    features: tuple[Feature, ...]
    describe: Callable[[list[str]], tuple[str, str]]
    check: Callable[[Any, Any], None] | None = None


# ----------------------------------------------------------------------------- leaf names
ALIASES = {"lambda": "lam"}
#: The names users write for fields whose Python name differs (``lambda`` is a keyword).
PUBLIC = {v: k for k, v in ALIASES.items()}


def public_name(key: str) -> str:
    """The dotted key as users write it (``gains.z.lam`` -> ``gains.z.lambda``)."""
    return ".".join(PUBLIC.get(p, p) for p in key.split("."))


def dotted(path) -> str:
    """The dotted name of a leaf from its path in ``jax.tree_util.tree_flatten_with_path``."""
    return ".".join(_key_name(k) for k in path)


def leaf_paths(params) -> list[str]:
    """All dotted leaf names of a parameter tree, e.g. ``['plant.m', ..., 'eps']``."""
    return [dotted(path) for path, _ in jax.tree_util.tree_flatten_with_path(params)[0]]


def _key_name(k) -> str:
    return str(getattr(k, "name", getattr(k, "key", getattr(k, "idx", k))))
