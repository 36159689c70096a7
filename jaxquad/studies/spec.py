"""Declarative sweep specs (TOML) and their validation.

A spec describes a study; :func:`load_spec` reads and checks it before anything runs. Layout
(every key optional except at least one of ``[grid]`` or ``[montecarlo]``)::

    name = "mass_drag_mc"          # default: the file's stem
    description = "..."
    controller = "st-equivalent"   # Settings fields: controller (or law = "equivalent"),
    reference = "attitude"         #   reference, T, dt, dt_ctrl, aero_moment, x64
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
    "settings.controller" = ["st-equivalent", "smc"]     # controllers (static, names)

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
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jaxquad.control.registry import check_gain_keys
from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import canonical_key, gains_from_mapping, get, with_values
from jaxquad.physics.params import Params, validate
from jaxquad.references.angles import STEP_REFERENCES
from jaxquad.references.registry import POSITION_REFERENCES, check_reference_keys
from jaxquad.sim.features import check_horizon, features_for_keys, with_features
from jaxquad.sim.settings import Settings
from jaxquad.studies.distributions import Distribution, parse_distribution
from jaxquad.studies.report_options import ReportOptions, parse_report
from jaxquad.studies.spec_values import (  # noqa: F401 (read_toml: tuning.py imports it here)
    NAMED_AXES,
    STATIC_AXES,
    axis_values,
    boolean,
    check_leaf_values,
    check_name,
    choice,
    integer,
    jsonable,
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
)
#: Leaves that take whole numbers only: a grid axis or [fixed], never a Monte Carlo field.
WHOLE_NUMBER_KEYS = ("latency", "period", "rotor")
TOP_KEYS = {
    "name",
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


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, validated sweep spec (see the module docstring for the file layout)."""

    name: str
    settings: Settings
    base: Params
    fixed: dict = field(default_factory=dict)  # canonical key -> float
    grid: dict = field(default_factory=dict)  # key -> np.ndarray of values
    mc: tuple = ()  # Distribution, ...
    samples: int = 0
    sampler: str = "random"
    sensitivity: bool = False
    seed: int = 0
    chunk: int = 1024
    report: ReportOptions = field(default_factory=ReportOptions)
    box: Any = None  # bounds.Box of the a-priori columns
    description: str = ""
    source: str = ""  # canonical JSON of the spec
    path: str = ""
    allow_inert: bool = False  # run keys that change no recorded output (listed)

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
            self.settings,
            **{k.split(".", 1)[1]: static_value(k, v) for k, v in static_values.items()},
        )

    @property
    def n_cells(self) -> int:
        """Grid cells: the product of the axes' lengths (1 without a grid)."""
        return int(np.prod([len(v) for v in self.grid.values()])) if self.grid else 1

    @property
    def n_variants(self) -> int:
        """Variants: cells x Monte Carlo plants per cell (samples, or samples x (fields + 2)
        for a Saltelli design)."""
        per_cell = self.samples * (len(self.mc) + 2 if self.sensitivity else 1) if self.mc else 1
        return self.n_cells * per_cell

    def inert_keys(self) -> tuple:
        """The keys of ``[fixed]``, ``[grid]`` and ``[montecarlo.fields]`` that change no
        recorded output of any of the study's runs (:mod:`jaxquad.sim.inert`: one trace of
        the loop per controller of the study; this starts jax's backend)."""
        from jaxquad.sim.inert import inert_keys

        keys = [*self.fixed, *(k for k in self.grid if k not in STATIC_AXES)]
        keys += [d.key for d in self.mc]
        return tuple(inert_keys(keys, self._runs()))

    def check_inert(self) -> tuple:
        """Refuse an inert key (:meth:`inert_keys`), naming its section and why, unless the
        spec says ``allow_inert = true``; returns the inert keys then. Called by every
        runner before anything is written (after ``jax.distributed`` has started)."""
        from jaxquad.sim.inert import message

        inert = self.inert_keys()
        if inert and not self.allow_inert:
            k = inert[0]
            where = (
                "[fixed]"
                if k in self.fixed
                else "[grid]"
                if k in self.grid
                else ("[montecarlo.fields]")
            )
            raise spec_error(
                self.path, f"{where} {public_key(k)}", message(self._runs(), "allow_inert = true")
            )
        return inert

    def _runs(self) -> list:
        controllers = self.grid.get("settings.controller", [self.settings.controller])
        return [dataclasses.replace(self.settings, controller=str(c)) for c in controllers]

    def digest(self) -> str:
        """sha256 of the spec's canonical content and of the resolved base parameters (so an
        edited ``gains_file`` counts as another spec): what a resume must match."""
        return hashlib.sha256((self.source + repr(self.base)).encode()).hexdigest()


def load_spec(path: str) -> SweepSpec:
    """Read and validate a spec file; raise :class:`ConfigError` naming the offending key."""
    return parse_spec(read_toml(path), path)


def parse_spec(raw: dict, path: str = "spec.toml") -> SweepSpec:
    """Validate a spec given as a mapping (the parsed TOML).

    The sections are checked in a fixed order (top-level keys, settings, ``gains_file``,
    ``[fixed]``, ``[grid]``, ``[montecarlo]``, seed and chunk, ``[report]``,
    ``stability_box``, name), so a spec with several mistakes always names the same one.
    """
    unknown = set(raw) - TOP_KEYS
    if unknown:
        k = sorted(unknown)[0]
        raise spec_error(path, k, f"unknown key; allowed: {', '.join(sorted(TOP_KEYS))}")
    settings = _parse_settings(raw, path)
    dtype = run_dtype(settings)
    base, file_gains = _parse_gains_file(raw, path)
    fixed, base = _parse_fixed(raw, base, path, dtype)
    grid = _parse_grid(section(raw, "grid", path), settings, base, path)
    mc, samples, sampler, sensitivity = _parse_montecarlo(raw, grid, base, path, dtype)
    if not grid and not mc:
        raise spec_error(
            path, "[grid]", "nothing varies: give a [grid] axis or [montecarlo.fields]"
        )
    _check_totals_over_ranges(base, grid, mc, path)
    _check_keys_read(fixed, grid, mc, settings, path, file_gains)
    settings = _with_realism(settings, base, fixed, grid, mc, path)
    allow_inert = raw.get("allow_inert", False)
    if not isinstance(allow_inert, bool):
        raise spec_error(path, "allow_inert", f"value {allow_inert!r} is not a boolean")
    seed, chunk = _parse_seed_and_chunk(raw, path)
    position = settings.reference in POSITION_REFERENCES
    report = parse_report(
        section(raw, "report", path),
        list(grid) + [d.key for d in mc],
        path,
        settings.stability,
        position,
        settings.reference in STEP_REFERENCES,
    )
    if position:  # the loop records when each axis left the tolerance the report judges by
        settings = dataclasses.replace(settings, position_tolerance=report.position_tolerance)
    box = _parse_box(section(raw, "stability_box", path), path)
    name = raw.get("name") or os.path.splitext(os.path.basename(path))[0]
    check_name(name, path)
    description = raw.get("description", "")
    if not isinstance(description, str) or len(description) > 2000:
        raise spec_error(path, "description", "must be a string of at most 2000 characters")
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
        description=description,
        source=json.dumps(jsonable(raw), sort_keys=True),
        path=path,
        allow_inert=allow_inert,
    )


def run_dtype(settings: Settings):
    """The numpy dtype the runs compute in: float64 with ``x64``, else float32."""
    return np.float64 if settings.x64 else np.float32


def _parse_settings(raw: dict, path: str) -> Settings:
    """The top-level :data:`SETTINGS_KEYS` as :class:`Settings` (validated there)."""
    kwargs = {k: raw[k] for k in SETTINGS_KEYS if k in raw}
    if "controller" in kwargs and "law" in kwargs:
        raise spec_error(path, "law", "give controller or law (its older name), not both")
    try:
        return Settings(**kwargs)
    except ConfigError as exc:
        raise spec_error(path, exc.field.replace("settings.", ""), reason(exc)) from None
    except TypeError as exc:
        raise spec_error(path, "settings", str(exc)) from None


def _parse_gains_file(raw: dict, path: str) -> tuple[Params, list[str]]:
    """Default parameters, with the gains of ``gains_file`` (relative to the spec) if given,
    and the canonical keys that file sets (each must be read by a controller of the study)."""
    base = Params()
    if "gains_file" not in raw:
        return base, []
    name = string(raw["gains_file"], path, "gains_file", "a file name (relative to the spec)")
    gpath = os.path.join(os.path.dirname(path), name)
    try:
        table = read_toml(gpath)
        gains = gains_from_mapping(table)
    except ConfigError as exc:
        raise spec_error(path, "gains_file", str(exc)) from None
    keys = [
        canonical_key(f"gains.{ch}.{name}", base)
        for ch, names in table.get("gains", table).items()
        if ch != "tuned_for" and isinstance(names, dict)
        for name in names
    ]
    return dataclasses.replace(base, gains=gains), keys


def _parse_fixed(raw: dict, base: Params, path: str, dtype) -> tuple[dict, Params]:
    """``[fixed]`` as {canonical key: float}, and ``base`` with those values (validated as
    the runs see them, in ``dtype``)."""
    fixed = {}
    for key, value in section(raw, "fixed", path).items():
        ckey = leaf_key(key, path, "[fixed]")
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise spec_error(path, f"[fixed] {key}", f"value {value!r} is not a number")
        fixed[ckey] = float(value)
    base = with_values(base, fixed)
    try:
        validate(base, dtype)
    except ConfigError as exc:
        raise spec_error(path, f"[fixed] {public_key(exc.field)}", reason(exc)) from None
    return fixed, base


def _parse_grid(axes: dict, settings: Settings, base: Params, path: str) -> dict:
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
        grid[ckey] = axis_values(axis, where, path)
        check_leaf_values(base, ckey, grid[ckey], where, path, run_dtype(settings))
    return grid


def _parse_montecarlo(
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


def _with_realism(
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
    probes = [(d.key, _support_ends(d, base), "[montecarlo.fields]") for d in mc]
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


def _support_ends(d: Distribution, base: Params) -> np.ndarray:
    """The ends of a field's support in the field's units (an unbounded end as +-1e30)."""
    scale = float(np.asarray(get(base, d.key))) if d.relative else 1.0
    ends = np.clip(np.asarray(d.support(), float), -1e30, 1e30)
    return ends * scale


def _check_totals_over_ranges(base: Params, grid: dict, mc: list, path: str) -> None:
    """The payload's changes leave the true mass and inertias positive over the whole study:
    the smallest ``plant.<k>`` a grid axis or Monte Carlo field can give plus the smallest
    ``payload.<k>`` (the axes and fields combine independently, so that sum is reached, or
    approached, by some variant). Checked here for every study, whose plants a tuner or
    falsifier draws later; a sweep's drawn table is checked again before it runs."""
    fields = {d.key: d for d in mc}

    def lowest(key: str) -> tuple[float, str]:
        if key in grid:
            return float(np.min(grid[key])), "[grid]"
        if key in fields:
            d = fields[key]
            scale = float(np.asarray(get(base, key))) if d.relative else 1.0
            with np.errstate(invalid="ignore"):  # an unbounded end times a zero base
                ends = np.nan_to_num(np.asarray(d.support()) * scale, nan=0.0)
            return float(ends.min()), "[montecarlo.fields]"
        return float(np.min(np.asarray(get(base, key)))), "[fixed]"

    for k in ("m", "Ixx", "Iyy", "Izz"):
        step_key, plant_key = f"payload.{k}", f"plant.{k}"
        varied = step_key in grid or step_key in fields
        if not varied and not np.any(np.asarray(get(base, step_key)) != 0):
            continue  # no payload change: plant.<k> > 0 is the leaf's own range
        (p, p_where), (q, q_where) = lowest(plant_key), lowest(step_key)
        if not p + q > 0:
            where = f"{q_where} {step_key}" if varied else f"{p_where} {plant_key}"
            raise spec_error(
                path,
                where,
                f"the smallest {plant_key} ({p:g}) plus the smallest {step_key} ({q:g}) is "
                f"{p + q:g}: some variant would fly a true {'mass' if k == 'm' else k} <= 0 "
                f"from payload.t on; allowed: ranges with {plant_key} + {step_key} > 0",
            )


def _check_keys_read(
    fixed: dict, grid: dict, mc: list, settings: Settings, path: str, file_gains: list[str]
) -> None:
    """Refuse a key set twice ([fixed] and [grid]) or one the reference would ignore, and a
    gain (set anywhere, the ``gains_file`` included) that no controller of the study reads."""
    for key in fixed:
        if key in grid:
            raise spec_error(path, f"[fixed] {public_key(key)}", "is also a [grid] axis")
    named = [("[fixed]", k) for k in fixed] + [("[grid]", k) for k in grid]
    # a gain is refused only when no controller of the study reads it
    controllers = list(grid.get("settings.controller", [settings.controller]))
    for key in file_gains:
        try:
            _check_gain_read(key, controllers)
        except ConfigError as exc:
            raise spec_error(path, "gains_file", f"{public_key(key)}: {reason(exc)}") from None
    for where, key in named + [("[montecarlo.fields]", d.key) for d in mc]:
        try:
            check_reference_keys([key], settings)
            _check_gain_read(key, controllers)
        except ConfigError as exc:
            raise spec_error(path, f"{where} {public_key(key)}", reason(exc)) from None


def _check_gain_read(key: str, controllers: list[str]) -> None:
    """Refuse a ``gains.<ch>.<gain>`` key that none of ``controllers`` reads."""
    errors = []
    for name in controllers:
        try:
            check_gain_keys([key], name)
            return
        except ConfigError as exc:
            errors.append(exc)
    raise errors[0]


def _parse_seed_and_chunk(raw: dict, path: str) -> tuple[int, int]:
    """``seed`` (uint32) and ``chunk`` (variants per compiled call, >= 1)."""
    from jaxquad.sim.batch import check_seed

    seed = raw.get("seed", 0)
    chunk = raw.get("chunk", 1024)
    try:
        check_seed(seed)
    except ConfigError as exc:
        raise spec_error(path, "seed", reason(exc)) from None
    return seed, integer(chunk, path, "chunk", 1)


def _parse_box(box_raw: dict, path: str):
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
