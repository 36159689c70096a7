"""Value checks that every section of a spec shares: the error that names the offending key,
reading TOML, tables, dotted keys, grid axes and the spec's name.

Each check raises :class:`~jaxquad.errors.ConfigError` as ``"<file>: <where>: <message>"``, where
``<where>`` is the section and key as the user wrote them (``[grid] plant.m``).
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from typing import Any

import numpy as np

from jaxquad.errors import ConfigError
from jaxquad.physics.params import Params, canonical_key, validate, with_values

#: Static settings that a grid axis may vary; each value compiles its own function.
STATIC_AXES = ("settings.dt_ctrl",)

_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,100}$")


def spec_error(path: str, where: str, message: str) -> ConfigError:
    """The error for a bad value at ``where`` (section and key) of the spec file ``path``."""
    return ConfigError(f"{os.path.basename(path) or 'spec'}: {where}", message)


def reason(exc: ConfigError) -> str:
    """The message of a :class:`ConfigError` without its ``field: `` prefix (to re-raise it
    under the spec's own ``where``)."""
    return str(exc).split(": ", 1)[1]


def read_toml(path: str) -> dict:
    """Parse a TOML file; unreadable or invalid files raise :class:`ConfigError`."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise ConfigError(path, f"cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, f"not valid TOML: {exc}") from None


def public_key(key: str) -> str:
    """Column name of a canonical key (``gains.z.lam`` -> ``gains.z.lambda``)."""
    parts = key.split(".")
    return ".".join("lambda" if p == "lam" else p for p in parts)


def check_name(name: Any, path: str = "spec.toml") -> None:
    """A spec name is a plain file name (it names the default OUT): letters, digits, ``-``,
    ``_`` and ``.``, at most 100 characters, not ``.`` or ``..``."""
    if not isinstance(name, str) or not _NAME.match(name) or name in (".", ".."):
        shown = repr(name) if len(repr(name)) < 60 else repr(name)[:57] + "..."
        raise spec_error(
            path,
            "name",
            f"value {shown} is not a plain file name; allowed: 1-100 "
            "letters, digits, '-', '_', '.' (not '.' or '..')",
        )


def section(raw: dict, name: str, path: str, label: str | None = None) -> dict:
    """The table ``raw[name]`` (empty when absent); anything but a table is refused, named
    ``label`` (default ``[name]``)."""
    value = raw.get(name, {})
    if not isinstance(value, dict):
        raise spec_error(path, label or f"[{name}]", "must be a table")
    return value


def leaf_key(key: str, path: str, where: str) -> str:
    """The canonical key of a dotted parameter key (``gains.z.lambda`` -> ``gains.z.lam``)."""
    try:
        return canonical_key(key)
    except ConfigError as exc:
        raise spec_error(path, f"{where} {key}", reason(exc)) from None


def axis_values(axis: Any, where: str, path: str) -> np.ndarray:
    """The values of a grid axis: a list, ``{values = [...]}``, ``{linspace = [a, b, n]}`` or
    ``{logspace = [a, b, n]}`` (10^a .. 10^b); (num,) float64, never empty."""
    if isinstance(axis, list):
        values = axis
    elif isinstance(axis, dict) and len(axis) == 1:
        ((kind, args),) = axis.items()
        if kind == "values":
            values = args
        elif kind in ("linspace", "logspace"):
            if not (isinstance(args, list) and len(args) == 3 and isinstance(args[2], int)):
                raise spec_error(
                    path, where, f"{kind} needs [start, stop, num] with an integer num"
                )
            if args[2] < 1:
                raise spec_error(path, where, f"empty range: num = {args[2]}; allowed: num >= 1")
            fn = np.linspace if kind == "linspace" else np.logspace
            values = list(fn(float(args[0]), float(args[1]), args[2]))
        else:
            raise spec_error(
                path, where, f"unknown axis kind {kind!r}; allowed: linspace, logspace, values"
            )
    else:
        raise spec_error(
            path,
            where,
            "an axis is a list of values or one of {linspace = [a, b, n]}, "
            "{logspace = [a, b, n]}, {values = [...]}",
        )
    if not values:
        raise spec_error(path, where, "empty range: no values")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise spec_error(path, where, "values must be numbers")
    return np.asarray(values, dtype=float)


def check_leaf_values(base: Params, key: str, values: np.ndarray, where: str, path: str) -> None:
    """Refuse values (any shape) of the leaf ``key`` that the parameter tree does not allow."""
    try:
        validate(with_values(base, {key: values}))
    except ConfigError as exc:
        raise spec_error(path, where, reason(exc)) from None


def jsonable(x):
    """``x`` with non-finite floats as their repr (``inf``), so that it dumps as strict JSON."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, list):
        return [jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    return x
