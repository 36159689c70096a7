"""Value checks that every section of a spec shares: the error that names the offending key,
reading TOML, tables, dotted keys, grid axes and the spec's name.

Each check raises :class:`~jaxquad.errors.ConfigError` as ``"<file>: <where>: <message>"``, where
``<where>`` is the section and key as the user wrote them (``[grid] plant.m``).
"""

from __future__ import annotations

import math
import os
import re
import stat
import tomllib
from typing import Any

import numpy as np

from jaxquad import portable
from jaxquad.errors import ConfigError
from jaxquad.physics.param_base import public_name
from jaxquad.physics.param_keys import canonical_key, with_values
from jaxquad.physics.params import Params, validate

#: Static settings that a grid axis may vary; each value compiles its own function.
STATIC_AXES = ("settings.dt_ctrl", "settings.controller", "settings.outer")
#: Static axes whose values are names (strings), not numbers.
NAMED_AXES = ("settings.controller", "settings.outer")


def static_value(key: str, value):
    """A static axis value as :class:`~jaxquad.sim.settings.Settings` takes it: a name for
    :data:`NAMED_AXES`, else a float."""
    return str(value) if key in NAMED_AXES else float(value)


def named_axis_values(axis: Any, where: str, path: str) -> np.ndarray:
    """The values of a named static axis: a non-empty list of distinct strings, (num,) object."""
    if (
        not isinstance(axis, list)
        or not axis
        or not all(isinstance(v, str) for v in axis)
        or len(set(axis)) != len(axis)
    ):
        raise spec_error(path, where, "an axis of names is a non-empty list of distinct strings")
    return np.asarray(axis, dtype=object)


_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,100}$")


def spec_error(path: str, where: str, message: str) -> ConfigError:
    """The error for a bad value at ``where`` (section and key) of the spec file ``path``."""
    return ConfigError(f"{os.path.basename(path) or 'spec'}: {where}", message)


def reason(exc: ConfigError) -> str:
    """The message of a :class:`ConfigError` without its ``field: `` prefix (to re-raise it
    under the spec's own ``where``)."""
    return str(exc).split(": ", 1)[1]


#: Largest spec or gains file read: a spec is a few KB, so anything near this is a mistake
#: (``/dev/zero``, a data file) that would otherwise be read until memory runs out.
MAX_TOML_BYTES = 16 * 2**20
#: Deepest nesting of arrays and tables a spec may have (a spec needs 3 or 4 levels; the
#: parser itself would recurse past Python's limit at ~1000).
MAX_TOML_DEPTH = 32


def read_toml(path: str) -> dict:
    """Parse a TOML file; unreadable or invalid files raise :class:`ConfigError`: only a
    regular file (a FIFO would block for ever, a device never end), at most
    :data:`MAX_TOML_BYTES`, UTF-8, nested at most :data:`MAX_TOML_DEPTH` levels."""
    try:
        # O_NONBLOCK: opening a FIFO with no writer returns at once instead of blocking, and
        # fstat on the open file tells what it is (no race with a stat of the name)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as exc:
        raise ConfigError(path, f"cannot read: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(
                path, "not a regular file (a folder, FIFO or device); allowed: a file"
            )
        if st.st_size > MAX_TOML_BYTES:
            raise ConfigError(
                path, f"{st.st_size:_} bytes; allowed: at most {MAX_TOML_BYTES // 2**20} MiB"
            )
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb") as fh:
            fd = None
            data = fh.read(MAX_TOML_BYTES + 1)
    except OSError as exc:
        raise ConfigError(path, f"cannot read: {exc.strerror}") from None
    finally:
        if fd is not None:
            os.close(fd)
    if len(data) > MAX_TOML_BYTES:  # grew since fstat
        raise ConfigError(path, f"allowed: at most {MAX_TOML_BYTES // 2**20} MiB")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError(
            path, f"not UTF-8 text: byte 0x{data[exc.start]:02x} at line {line}"
        ) from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, f"not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(
            path, f"nested too deeply; allowed: at most {MAX_TOML_DEPTH} levels"
        ) from None
    if _depth(table) > MAX_TOML_DEPTH:
        raise ConfigError(path, f"nested too deeply; allowed: at most {MAX_TOML_DEPTH} levels")
    return table


def _depth(value, limit: int = MAX_TOML_DEPTH + 1) -> int:
    """Nesting depth of arrays and tables (1 for a scalar), counted up to ``limit``."""
    depth, level = 1, [value]
    while level and depth <= limit:
        children = []
        for v in level:
            if isinstance(v, dict):
                children.extend(v.values())
            elif isinstance(v, list):
                children.extend(v)
        if not children:
            break
        depth, level = depth + 1, children
    return depth


def public_key(key: str) -> str:
    """Column name of a canonical key (``gains.z.lam`` -> ``gains.z.lambda``)."""
    return public_name(key)


def check_name(name: Any, path: str = "spec.toml") -> None:
    """A spec name is a plain file name (it names the default OUT): letters, digits, ``-``,
    ``_`` and ``.``, at most 100 characters, not ``.`` or ``..``."""
    if not isinstance(name, str) or not _NAME.match(name) or name in (".", ".."):
        raise spec_error(
            path,
            "name",
            f"value {shown(name)} is not a plain file name; allowed: 1-100 "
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


#: Most values one grid axis may take (the grid is their product: sizes beyond this are a
#: typo, not a study).
MAX_AXIS = 100_000


def is_number(v) -> bool:
    """True for an int or float that is not a bool (TOML's true is not 1)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def shown(value: Any) -> str:
    """``repr(value)``, cut to 60 characters (a long list in an error stays one short line)."""
    text = repr(value)
    return text if len(text) < 60 else text[:57] + "..."


def integer(value: Any, path: str, where: str, low: int = 1, high: int | None = None) -> int:
    """An integer in ``[low, high]`` (``high`` None: no upper bound). A bool (TOML's true) or
    a float (1.5, 1e9) is refused: a count is written as an integer."""
    ok = isinstance(value, int) and not isinstance(value, bool)
    if not ok or value < low or (high is not None and value > high):
        allowed = f"integer >= {low}" if high is None else f"integer {low:_} .. {high:_}"
        raise spec_error(path, where, f"value {shown(value)} is out of range; allowed: {allowed}")
    return value


def real(
    value: Any,
    path: str,
    where: str,
    low: float | None = None,
    high: float | None = None,
    open_low: bool = False,
    open_high: bool = False,
):
    """A finite number (int or float, not a bool, not nan or inf) in the interval from
    ``low`` to ``high`` (each None: unbounded; ``open_*``: that end excluded). Returned as
    given (an int stays an int)."""
    ok = is_number(value)
    if ok:
        try:
            v = float(value)
        except OverflowError:  # an integer beyond any float
            ok = False
        else:
            ok = (
                math.isfinite(v)
                and (low is None or (v > low if open_low else v >= low))
                and (high is None or (v < high if open_high else v <= high))
            )
    if not ok:
        raise spec_error(
            path,
            where,
            f"value {shown(value)} is out of range; allowed: "
            + _interval(low, high, open_low, open_high),
        )
    return value


def _interval(low, high, open_low: bool, open_high: bool) -> str:
    """The allowed range of :func:`real` as text: ``finite, > 0``, ``in [0, 1)``."""
    if low is not None and high is not None:
        return f"in {'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
    if low is not None:
        return f"finite, {'>' if open_low else '>='} {low:g}"
    if high is not None:
        return f"finite, {'<' if open_high else '<='} {high:g}"
    return "finite"


def positive(value: Any, path: str, where: str):
    """A finite number > 0."""
    return real(value, path, where, low=0, open_low=True)


def non_negative(value: Any, path: str, where: str):
    """A finite number >= 0."""
    return real(value, path, where, low=0)


def boolean(value: Any, path: str, where: str) -> bool:
    """true or false (not the string "true", not 1)."""
    if not isinstance(value, bool):
        raise spec_error(
            path, where, f"value {shown(value)} is not a boolean; allowed: true, false"
        )
    return value


def choice(value: Any, allowed, path: str, where: str) -> str:
    """One of the strings ``allowed``."""
    allowed = [str(a) for a in allowed]
    if not isinstance(value, str) or value not in allowed:
        raise spec_error(
            path, where, f"unknown value {shown(value)}; allowed: {', '.join(allowed)}"
        )
    return value


def string(value: Any, path: str, where: str, what: str) -> str:
    """A non-empty string; ``what`` says what it names (the error: ``<what>; got 5``)."""
    if not isinstance(value, str) or not value:
        raise spec_error(path, where, f"{what}; got {shown(value)}")
    return value


def names(
    value: Any, allowed, path: str, where: str, what: str = "name", empty: bool = False
) -> tuple[str, ...]:
    """A list of distinct strings, each one of ``allowed`` (``what`` names one in errors),
    never empty unless ``empty``; as a tuple. A single string is refused, not read as its
    letters."""
    problem = names_problem(value, allowed, what, empty)
    if problem:
        raise spec_error(path, where, problem)
    return tuple(value)


def names_problem(value: Any, allowed, what: str = "name", empty: bool = False) -> str | None:
    """What is wrong with ``value`` as :func:`names` takes it (None: nothing), for callers
    whose errors are not a spec's (a command-line flag)."""
    allowed = [str(a) for a in allowed]
    listing = f"a list of distinct {what}s from {', '.join(allowed)}"
    # a tuple is the Python API's list (TuneOptions' defaults)
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
        return f"value {shown(value)} is not a list; allowed: {listing}"
    if not value and not empty:
        return f"empty list; allowed: {listing} (at least one)"
    for i, v in enumerate(value):
        if v not in allowed:
            return f"unknown {what} {shown(v)}; allowed: {', '.join(allowed)}"
        if v in value[:i]:
            return f"{what} {v!r} is listed twice; allowed: {listing}"
    return None


def axis_values(axis: Any, where: str, path: str) -> np.ndarray:
    """The values of a grid axis: a list, ``{values = [...]}``, ``{linspace = [a, b, n]}`` or
    ``{logspace = [a, b, n]}`` (10^a .. 10^b); (num,) float64, never empty."""
    if isinstance(axis, list):
        values = axis
    elif isinstance(axis, dict) and len(axis) == 1:
        ((kind, args),) = axis.items()
        if kind == "values":
            if not isinstance(args, list):
                raise spec_error(path, where, f"values = {args!r} is not a list of numbers")
            values = args
        elif kind in ("linspace", "logspace"):
            if not (
                isinstance(args, list)
                and len(args) == 3
                and is_number(args[0])
                and is_number(args[1])
                and isinstance(args[2], int)
                and not isinstance(args[2], bool)
            ):
                raise spec_error(
                    path, where, f"{kind} needs [start, stop, num]: two numbers, an integer num"
                )
            if not (math.isfinite(args[0]) and math.isfinite(args[1])):
                raise spec_error(path, where, f"{kind} start and stop must be finite")
            if not 1 <= args[2] <= MAX_AXIS:
                what = "empty range: " if args[2] < 1 else ""
                raise spec_error(
                    path, where, f"{what}num = {args[2]}; allowed: 1 <= num <= {MAX_AXIS}"
                )
            fn = np.linspace if kind == "linspace" else portable.logspace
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
    if not all(is_number(v) for v in values):
        raise spec_error(path, where, "values must be numbers")
    if len(values) > MAX_AXIS:
        raise spec_error(path, where, f"{len(values)} values; allowed: at most {MAX_AXIS}")
    with np.errstate(over="ignore"):
        values = np.asarray(values, dtype=float)
    return values


def check_leaf_values(
    base: Params, key: str, values: np.ndarray, where: str, path: str, dtype=np.float64
) -> None:
    """Refuse values (any shape) of the leaf ``key`` that the parameter tree does not allow,
    as the run sees them in ``dtype``."""
    try:
        validate(with_values(base, {key: values}), dtype)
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
