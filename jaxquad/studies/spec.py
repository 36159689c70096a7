"""Declarative sweep specs (TOML) and their validation.

A spec describes a study; :func:`load_spec` reads and checks it before anything runs. Layout
(every key optional except at least one of ``[grid]`` or ``[montecarlo]``)::

    name = "mass_drag_mc"          # default: the file's stem
    description = "..."
    law = "equivalent"             # Settings fields: law, reference, T, dt, dt_ctrl,
    reference = "attitude"         #   aero_moment, x64
    T = 10.0
    dt = 1e-3
    seed = 0                       # Monte Carlo sampling and measurement-noise seed
    chunk = 1024                   # variants per compiled call (memory ~ chunk, not N)
    stability = true               # add condition (3.4) columns: a posteriori z.cond_holds, z.C,
                                   #   z.lambda_margin, ...; a priori z.apriori.cond_holds, ...
    stability_q = 0.5              # q where U_M = inf
    stability_box = { angle = 0.25, rate = 1.0, dz = 2.0, Wr = 50.0, param_spread = 0.0 }
                                   # a-priori box of states, and +/- relative plant range
    gains_file = "tuned.toml"      # optional, relative to the spec file

    [fixed]                        # overrides for every variant (dotted keys, as --set)
    "plant.w_max" = 900.0

    [grid]                         # axes, combined as a Cartesian product
    "gains.z.lambda" = { linspace = [5.0, 80.0, 8] }     # start, stop, num
    "gains.z.alpha"  = { logspace = [-1.0, 1.5, 8] }     # 10^start .. 10^stop, num
    "plant.m"        = [0.4, 0.5, 0.6]                   # explicit values
    "settings.dt_ctrl" = [1e-3, 2e-3, 5e-3]              # controller sample time [s] (static:
                                                         #   one compiled function per value)

    [montecarlo]                   # M plants (per grid cell, when there is a grid)
    samples = 64
    sampler = "random"             # random | sobol | lhs
    sensitivity = false            # Saltelli design + Sobol indices (samples: power of 2)
    [montecarlo.fields]
    "plant.m"  = { dist = "uniform", low = 0.7, high = 1.3, relative = true }
    "plant.k1" = { dist = "truncnormal", mean = 1.0, std = 0.15, low = 0.5, high = 1.5, relative = true }
    "plant.k2" = { dist = "lognormal", median = 0.3729, sigma = 0.2 }
    "model.k3" = { dist = "normal", mean = 0.37, std = 0.05 }   # rejected: can go negative

    [report]
    index = "z.ISE"                # ranks best/worst variants
    heatmaps = ["z.ISE", "phi.ISE"]
    axes = ["gains.z.lambda", "gains.z.alpha"]            # default: the first two varied
    statistic = "mean"             # per-cell statistic: mean | median | p95 | max
    tolerance = 0.05               # "converged": not diverged and all |final error| below

``relative = true`` multiplies the sampled factor by the field's base value (after
``[fixed]``), so "m and k1..k3 +/-30 %" is ``uniform 0.7..1.3, relative``. Perturbing
``plant.*`` leaves the controller's ``model.*`` nominal: "designed for the nominal vehicle,
flown on a perturbed one".
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jaxquad.errors import ConfigError
from jaxquad.physics.params import Params, canonical_key, gains_from_mapping, validate, with_values
from jaxquad.sim.settings import Settings

SETTINGS_KEYS = (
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
)
TOP_KEYS = {
    "name",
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
MC_KEYS = {"samples", "sampler", "sensitivity", "fields"}
REPORT_KEYS = {"index", "heatmaps", "axes", "statistic", "tolerance"}
SAMPLERS = ("random", "sobol", "lhs")
#: Static settings that a grid axis may vary; each value compiles its own function.
STATIC_AXES = ("settings.dt_ctrl",)
STATISTICS = ("mean", "median", "p95", "max")
DISTRIBUTIONS = {  # name -> required parameters
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "lognormal": ("median", "sigma"),
    "truncnormal": ("mean", "std", "low", "high"),
}


@dataclass(frozen=True)
class Distribution:
    """One Monte Carlo field: a distribution, its parameters, and whether it is relative."""

    key: str
    dist: str
    args: dict
    relative: bool = False

    def support(self) -> tuple[float, float]:
        """Smallest interval holding every value the distribution can produce (in factors)."""
        a = self.args
        if self.dist in ("uniform", "truncnormal"):
            return float(a["low"]), float(a["high"])
        if self.dist == "lognormal":
            return 0.0, math.inf  # exclusive at 0
        return -math.inf, math.inf

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Map uniform samples u in (0, 1) to this distribution (inverse CDF)."""
        from scipy import stats

        a = self.args
        if self.dist == "uniform":
            return a["low"] + u * (a["high"] - a["low"])
        if self.dist == "normal":
            return stats.norm.ppf(u, loc=a["mean"], scale=a["std"])
        if self.dist == "lognormal":
            return a["median"] * np.exp(a["sigma"] * stats.norm.ppf(u))
        lo, hi = (a["low"] - a["mean"]) / a["std"], (a["high"] - a["mean"]) / a["std"]
        return stats.truncnorm.ppf(u, lo, hi, loc=a["mean"], scale=a["std"])


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, validated sweep spec (see the module docstring for the file layout)."""

    name: str
    settings: Settings
    base: Params
    fixed: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)  # key -> np.ndarray of values
    mc: tuple = ()  # Distribution, ...
    samples: int = 0
    sampler: str = "random"
    sensitivity: bool = False
    seed: int = 0
    chunk: int = 1024
    report: dict = field(default_factory=dict)
    box: Any = None  # bounds.Box of the a-priori columns
    description: str = ""
    source: str = ""  # canonical JSON of the spec
    path: str = ""

    @property
    def varied(self) -> list[str]:
        """Varied keys: grid axes first, then Monte Carlo fields."""
        return list(self.grid) + [d.key for d in self.mc]

    @property
    def varied_leaves(self) -> list[str]:
        """Varied parameter leaves (what ``simulate_batch`` receives)."""
        return [k for k in self.varied if k not in STATIC_AXES]

    @property
    def varied_static(self) -> list[str]:
        """Varied static settings (``settings.dt_ctrl``): one compiled group per value."""
        return [k for k in self.grid if k in STATIC_AXES]

    def settings_for(self, static_values: dict) -> Settings:
        """The spec's settings with the static axes set (``{"settings.dt_ctrl": 2e-3}``)."""
        return dataclasses.replace(
            self.settings, **{k.split(".", 1)[1]: float(v) for k, v in static_values.items()}
        )

    @property
    def n_cells(self) -> int:
        return int(np.prod([len(v) for v in self.grid.values()])) if self.grid else 1

    @property
    def n_variants(self) -> int:
        per_cell = self.samples * (len(self.mc) + 2 if self.sensitivity else 1) if self.mc else 1
        return self.n_cells * per_cell

    def digest(self) -> str:
        """sha256 of the spec's canonical content and of the resolved base parameters (so an
        edited ``gains_file`` counts as another spec): what a resume must match."""
        return hashlib.sha256((self.source + repr(self.base)).encode()).hexdigest()


_NAME = re.compile(r"^[A-Za-z0-9_.-]{1,100}$")


def check_name(name: Any, path: str = "spec.toml") -> None:
    """A spec name is a plain file name (it names the default OUT): letters, digits, ``-``,
    ``_`` and ``.``, at most 100 characters, not ``.`` or ``..``."""
    if not isinstance(name, str) or not _NAME.match(name) or name in (".", ".."):
        shown = repr(name) if len(repr(name)) < 60 else repr(name)[:57] + "..."
        raise _err(
            path,
            "name",
            f"value {shown} is not a plain file name; allowed: 1-100 "
            "letters, digits, '-', '_', '.' (not '.' or '..')",
        )


def public_key(key: str) -> str:
    """Column name of a canonical key (``gains.z.lam`` -> ``gains.z.lambda``)."""
    parts = key.split(".")
    return ".".join("lambda" if p == "lam" else p for p in parts)


def _err(path: str, where: str, message: str) -> ConfigError:
    return ConfigError(f"{os.path.basename(path) or 'spec'}: {where}", message)


def read_toml(path: str) -> dict:
    """Parse a TOML file; unreadable or invalid files raise :class:`ConfigError`."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise ConfigError(path, f"cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, f"not valid TOML: {exc}") from None


def load_spec(path: str) -> SweepSpec:
    """Read and validate a spec file; raise :class:`ConfigError` naming the offending key."""
    return parse_spec(read_toml(path), path)


def parse_spec(raw: dict, path: str = "spec.toml") -> SweepSpec:
    """Validate a spec given as a mapping (the parsed TOML)."""
    unknown = set(raw) - TOP_KEYS
    if unknown:
        k = sorted(unknown)[0]
        raise _err(path, k, f"unknown key; allowed: {', '.join(sorted(TOP_KEYS))}")
    # settings
    kwargs = {k: raw[k] for k in SETTINGS_KEYS if k in raw}
    try:
        settings = Settings(**kwargs)
    except ConfigError as exc:
        raise _err(path, exc.field.replace("settings.", ""), str(exc).split(": ", 1)[1]) from None
    except TypeError as exc:
        raise _err(path, "settings", str(exc)) from None
    base = Params()
    if "gains_file" in raw:
        gpath = os.path.join(os.path.dirname(path), raw["gains_file"])
        try:
            base = dataclasses.replace(base, gains=gains_from_mapping(read_toml(gpath)))
        except ConfigError as exc:
            raise _err(path, "gains_file", str(exc)) from None
    fixed = {}
    for key, value in _table(raw, "fixed", path).items():
        ckey = _key(key, path, "[fixed]")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise _err(path, f"[fixed] {key}", f"value {value!r} is not a number")
        fixed[ckey] = float(value)
    base = with_values(base, fixed)
    try:
        validate(base)
    except ConfigError as exc:
        raise _err(path, f"[fixed] {public_key(exc.field)}", str(exc).split(": ", 1)[1]) from None
    grid = {}
    for key, axis in _table(raw, "grid", path).items():
        if key.startswith("settings."):
            if key not in STATIC_AXES:
                raise _err(
                    path,
                    f"[grid] {key}",
                    f"not a sweepable setting; allowed: {', '.join(STATIC_AXES)}",
                )
            grid[key] = _axis(axis, f"[grid] {key}", path)
            for v in grid[key]:
                try:
                    dataclasses.replace(settings, **{key.split(".", 1)[1]: float(v)})
                except ConfigError as exc:
                    raise _err(path, f"[grid] {key}", str(exc).split(": ", 1)[1]) from None
            continue
        ckey = _key(key, path, "[grid]")
        grid[ckey] = _axis(axis, f"[grid] {key}", path)
        _check_values(base, ckey, grid[ckey], f"[grid] {key}", path)
    mc_raw = _table(raw, "montecarlo", path)
    for k in set(mc_raw) - MC_KEYS:
        raise _err(path, f"[montecarlo] {k}", f"unknown key; allowed: {', '.join(sorted(MC_KEYS))}")
    mc = []
    for key, entry in _table(mc_raw, "fields", path, "[montecarlo.fields]").items():
        ckey = _key(key, path, "[montecarlo.fields]")
        if ckey in grid:
            raise _err(path, f"[montecarlo.fields] {key}", "is also a grid axis")
        mc.append(_distribution(ckey, entry, f"[montecarlo.fields] {key}", path, base))
    samples = mc_raw.get("samples", 0)
    if mc and (not isinstance(samples, int) or samples < 1):
        raise _err(
            path,
            "[montecarlo] samples",
            f"value {samples!r} is out of range; allowed: integer >= 1",
        )
    if mc_raw and not mc:
        raise _err(path, "[montecarlo] fields", "empty: name at least one field to sample")
    sampler = mc_raw.get("sampler", "random")
    if sampler not in SAMPLERS:
        raise _err(
            path,
            "[montecarlo] sampler",
            f"unknown value {sampler!r}; allowed: {', '.join(SAMPLERS)}",
        )
    sensitivity = bool(mc_raw.get("sensitivity", False))
    if sensitivity and (samples & (samples - 1)):
        raise _err(
            path,
            "[montecarlo] samples",
            f"value {samples} must be a power of 2 with sensitivity = true",
        )
    if not grid and not mc:
        raise _err(path, "[grid]", "nothing varies: give a [grid] axis or [montecarlo.fields]")
    seed = raw.get("seed", 0)
    chunk = raw.get("chunk", 1024)
    from jaxquad.sim.batch import check_seed

    try:
        check_seed(seed)
    except ConfigError as exc:
        raise _err(path, "seed", str(exc).split(": ", 1)[1]) from None
    if not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1:
        raise _err(path, "chunk", f"value {chunk!r} is out of range; allowed: integer >= 1")
    report = _report(_table(raw, "report", path), grid, mc, path)
    from jaxquad.stability.a_priori import Box

    box_raw = _table(raw, "stability_box", path)
    allowed_box = [f.name for f in dataclasses.fields(Box)]
    for k, v in box_raw.items():
        if k not in allowed_box:
            raise _err(
                path, f"stability_box {k}", f"unknown key; allowed: {', '.join(allowed_box)}"
            )
        if (
            not isinstance(v, (int, float))
            or isinstance(v, bool)
            or not (v > 0 or (k == "param_spread" and 0 <= v < 1))
        ):
            raise _err(
                path,
                f"stability_box {k}",
                f"value {v!r} is out of range; allowed: > 0"
                + (" and < 1" if k == "param_spread" else ""),
            )
    box = Box(**{k: float(v) for k, v in box_raw.items()})
    name = raw.get("name") or os.path.splitext(os.path.basename(path))[0]
    check_name(name, path)
    source = json.dumps(_jsonable(raw), sort_keys=True)
    return SweepSpec(
        name=name,
        settings=settings,
        base=base,
        fixed=fixed,
        grid=grid,
        mc=tuple(mc),
        samples=samples if mc else 0,
        sampler=sampler,
        sensitivity=sensitivity,
        seed=seed,
        chunk=chunk,
        report=report,
        box=box,
        description=raw.get("description", ""),
        source=source,
        path=path,
    )


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    return x


def _table(raw: dict, name: str, path: str, label: str | None = None) -> dict:
    value = raw.get(name, {})
    if not isinstance(value, dict):
        raise _err(path, label or f"[{name}]", "must be a table")
    return value


def _key(key: str, path: str, where: str) -> str:
    try:
        return canonical_key(key)
    except ConfigError as exc:
        raise _err(path, f"{where} {key}", str(exc).split(": ", 1)[1]) from None


def _axis(axis: Any, where: str, path: str) -> np.ndarray:
    if isinstance(axis, list):
        values = axis
    elif isinstance(axis, dict) and len(axis) == 1:
        ((kind, args),) = axis.items()
        if kind == "values":
            values = args
        elif kind in ("linspace", "logspace"):
            if not (isinstance(args, list) and len(args) == 3 and isinstance(args[2], int)):
                raise _err(path, where, f"{kind} needs [start, stop, num] with an integer num")
            if args[2] < 1:
                raise _err(path, where, f"empty range: num = {args[2]}; allowed: num >= 1")
            fn = np.linspace if kind == "linspace" else np.logspace
            values = list(fn(float(args[0]), float(args[1]), args[2]))
        else:
            raise _err(
                path, where, f"unknown axis kind {kind!r}; allowed: linspace, logspace, values"
            )
    else:
        raise _err(
            path,
            where,
            "an axis is a list of values or one of {linspace = [a, b, n]}, "
            "{logspace = [a, b, n]}, {values = [...]}",
        )
    if not values:
        raise _err(path, where, "empty range: no values")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise _err(path, where, "values must be numbers")
    return np.asarray(values, dtype=float)


def _check_values(base: Params, key: str, values: np.ndarray, where: str, path: str) -> None:
    try:
        validate(with_values(base, {key: values}))
    except ConfigError as exc:
        raise _err(path, where, str(exc).split(": ", 1)[1]) from None


def _distribution(key: str, entry: Any, where: str, path: str, base: Params) -> Distribution:
    if not isinstance(entry, dict) or "dist" not in entry:
        raise _err(path, where, "must be a table with dist = " + " | ".join(DISTRIBUTIONS))
    dist = entry["dist"]
    if dist not in DISTRIBUTIONS:
        raise _err(path, where, f"unknown dist {dist!r}; allowed: {', '.join(DISTRIBUTIONS)}")
    need = DISTRIBUTIONS[dist]
    extra = set(entry) - {"dist", "relative", *need}
    if extra:
        raise _err(
            path,
            where,
            f"unknown parameter {sorted(extra)[0]!r} for {dist}; "
            f"allowed: {', '.join(need)}, relative",
        )
    missing = [k for k in need if k not in entry]
    if missing:
        raise _err(path, where, f"{dist} needs {', '.join(need)}; missing {missing[0]}")
    args = {k: float(entry[k]) for k in need}
    if any(not math.isfinite(v) for v in args.values()):
        raise _err(path, where, "distribution parameters must be finite")
    if dist in ("uniform", "truncnormal") and not args["low"] < args["high"]:
        raise _err(path, where, f"empty range: low = {args['low']} must be < high = {args['high']}")
    for k in ("std", "sigma"):
        if k in args and args[k] <= 0:
            raise _err(path, where, f"{k} = {args[k]} must be > 0")
    if dist == "lognormal" and args["median"] <= 0:
        raise _err(path, where, f"median = {args['median']} must be > 0")
    d = Distribution(key, dist, args, bool(entry.get("relative", False)))
    # Can the distribution produce an invalid value? Check its support's ends (and, for
    # unbounded supports, a value far out): a normal on a positive field is refused.
    from jaxquad.physics.params import get

    scale = float(get(base, key)) if d.relative else 1.0
    lo, hi = d.support()
    probes = [v if math.isfinite(v) else math.copysign(1e30, v) for v in (lo, hi)]
    if dist == "lognormal":
        probes = [1e-300, 1e30]
    try:
        validate(with_values(base, {key: np.asarray(probes) * scale}))
    except ConfigError as exc:
        reason = str(exc).split("allowed: ", 1)[-1]
        raise _err(
            path,
            where,
            f"{dist} can produce values in [{lo * scale:g}, {hi * scale:g}], "
            f"outside the allowed range ({reason}); use a bounded "
            "distribution (uniform, truncnormal) or lognormal",
        ) from None
    return d


def _report(rep: dict, grid: dict, mc: list, path: str) -> dict:
    for k in set(rep) - REPORT_KEYS:
        raise _err(path, f"[report] {k}", f"unknown key; allowed: {', '.join(sorted(REPORT_KEYS))}")
    from jaxquad.physics.state import CHANNELS
    from jaxquad.sim.indices import INDEX_NAMES

    index_cols = {f"{c}.{n}" for c in CHANNELS for n in INDEX_NAMES} | {"peak_rpm"}
    out = {
        "index": rep.get("index", "z.ISE"),
        "heatmaps": rep.get("heatmaps", None),
        "statistic": rep.get("statistic", "mean"),
        "tolerance": float(rep.get("tolerance", 0.05)),
    }
    for name in [out["index"], *(out["heatmaps"] or [])]:
        if name not in index_cols:
            raise _err(
                path,
                "[report] index",
                f"unknown index {name!r}; allowed: <channel>.<index>, "
                "e.g. z.ISE, phi.ITAE, peak_rpm",
            )
    if out["statistic"] not in STATISTICS:
        raise _err(
            path,
            "[report] statistic",
            f"unknown value {out['statistic']!r}; allowed: {', '.join(STATISTICS)}",
        )
    varied = list(grid) + [d.key for d in mc]
    axes = [
        a if a in STATIC_AXES else _key(a, path, "[report] axes")
        for a in rep.get("axes", varied[:2])
    ]
    for a in axes:
        if a not in varied:
            raise _err(
                path,
                "[report] axes",
                f"{public_key(a)!r} is not varied; varied: "
                f"{', '.join(public_key(v) for v in varied)}",
            )
    out["axes"] = axes
    return out
