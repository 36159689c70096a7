"""Declarative sweep specs (TOML) and their validation.

A spec describes a study; :func:`load_spec` reads and checks it before anything runs. Layout
(every key optional except at least one of ``[grid]`` or ``[montecarlo]``)::

    name = "mass_drag_mc"          # default: the file's stem
    description = "..."
    vehicle = "paper"              # preset (jaxquad vehicles): plant, model, rotor limits and
                                   #   gains; gains_file, [fixed], [grid], [montecarlo] apply
                                   #   after it
    controller = "st-equivalent"   # Settings fields: controller (or law = "equivalent"),
    reference = "attitude"         #   reference, T, dt, dt_ctrl, aero_moment, x64
    outer = "pid"                  # position references: the outer loop (pid, pd, st;
                                   #   jaxquad.references.outer_loop)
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
    "settings.outer" = ["pd", "pid", "st"]               # outer loops (position references)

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
    position_tolerance = 0.5       # position references: and every final |p_ref - p| below
    recovery_band = 0.1            # hold: the band [m] of the recovery time after a gust

``relative = true`` multiplies the sampled factor by the field's base value (after
``[fixed]``), so "m and k1..k3 +/-30 %" is ``uniform 0.7..1.3, relative``. Perturbing
``plant.*`` leaves the controller's ``model.*`` nominal: "designed for the nominal vehicle,
flown on a perturbed one".
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jaxquad.physics.param_keys import changed_leaves
from jaxquad.physics.params import Params
from jaxquad.references.angles import STEP_REFERENCES
from jaxquad.references.gust_rejection import GUST_REFERENCES
from jaxquad.references.registry import POSITION_REFERENCES
from jaxquad.sim.settings import Settings
from jaxquad.spec.checks import check_keys_read, check_totals_over_ranges
from jaxquad.spec.report_options import ReportOptions, parse_report
from jaxquad.spec.sections import (
    TOP_KEYS,
    parse_box,
    parse_fixed,
    parse_gains_file,
    parse_grid,
    parse_montecarlo,
    parse_seed_and_chunk,
    parse_settings,
    parse_vehicle,
    run_dtype,
    with_realism,
)
from jaxquad.spec.values import (
    STATIC_AXES,
    check_name,
    jsonable,
    public_key,
    read_toml,
    section,
    spec_error,
    static_value,
)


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
    vehicle: str = "paper"  # the preset ``base`` starts from (jaxquad.physics.presets)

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
                self.path,
                f"{where} {public_key(k)}",
                message(self._runs(), "allow_inert = true", k),
            )
        return inert

    def _runs(self) -> list:
        controllers = self.grid.get("settings.controller", [self.settings.controller])
        return [dataclasses.replace(self.settings, controller=str(c)) for c in controllers]

    def digest(self) -> str:
        """sha256 of the spec's canonical content and of the resolved base parameters' leaves
        that differ from the defaults (so an edited ``gains_file`` or another vehicle counts
        as another spec, and a leaf added to the tree at a neutral default does not), and for
        a position reference of its outer loop: what a resume must match."""
        base = repr(changed_leaves(self.base))
        # the outer loop that flies a position reference, given or by default (a spec
        # written when the default was another loop is another study)
        outer = f"outer={self.settings.outer}" if self.settings.position else ""
        return hashlib.sha256((self.source + base + outer).encode()).hexdigest()


def load_spec(path: str) -> SweepSpec:
    """Read and validate a spec file; raise :class:`ConfigError` naming the offending key."""
    return parse_spec(read_toml(path), path)


def _parse_report(raw: dict, varied: list, settings: Settings, path: str):
    """``([report] options, settings)``: for position references the settings carry the
    report's position tolerance and recovery band (the loop records when each axis left the
    tolerance the report judges by)."""
    position = settings.reference in POSITION_REFERENCES
    report = parse_report(
        section(raw, "report", path),
        varied,
        path,
        settings.stability,
        position,
        settings.reference in STEP_REFERENCES,
        settings.reference in GUST_REFERENCES,
    )
    if position:
        settings = dataclasses.replace(
            settings,
            position_tolerance=report.position_tolerance,
            recovery_band=report.recovery_band,
        )
    return report, settings


def _name_and_description(raw: dict, path: str) -> tuple[str, str]:
    """The spec's ``name`` (default: the file's stem) and ``description``, checked."""
    # an absent name is the file's stem; a given one, even "", is checked as given
    name = raw["name"] if "name" in raw else os.path.splitext(os.path.basename(path))[0]
    check_name(name, path)
    description = raw.get("description", "")
    if not isinstance(description, str) or len(description) > 2000:
        raise spec_error(path, "description", "must be a string of at most 2000 characters")
    return name, description


def parse_spec(raw: dict, path: str = "spec.toml") -> SweepSpec:
    """Validate a spec given as a mapping (the parsed TOML).

    The sections are checked in a fixed order (top-level keys, settings, ``vehicle``,
    ``gains_file``, ``[fixed]``, ``[grid]``, ``[montecarlo]``, seed and chunk, ``[report]``,
    ``stability_box``, name), so a spec with several mistakes always names the same one.
    """
    unknown = set(raw) - TOP_KEYS
    if unknown:
        k = sorted(unknown)[0]
        raise spec_error(path, k, f"unknown key; allowed: {', '.join(sorted(TOP_KEYS))}")
    settings = parse_settings(raw, path)
    dtype = run_dtype(settings)
    vehicle, base = parse_vehicle(raw, path)
    base, file_gains = parse_gains_file(raw, path, base)
    fixed, base = parse_fixed(raw, base, path, dtype)
    grid = parse_grid(section(raw, "grid", path), settings, base, path)
    mc, samples, sampler, sensitivity = parse_montecarlo(raw, grid, base, path, dtype)
    if not grid and not mc:
        raise spec_error(
            path, "[grid]", "nothing varies: give a [grid] axis or [montecarlo.fields]"
        )
    check_totals_over_ranges(base, grid, mc, path)
    check_keys_read(fixed, grid, mc, settings, path, file_gains)
    settings = with_realism(settings, base, fixed, grid, mc, path)
    allow_inert = raw.get("allow_inert", False)
    if not isinstance(allow_inert, bool):
        raise spec_error(path, "allow_inert", f"value {allow_inert!r} is not a boolean")
    seed, chunk = parse_seed_and_chunk(raw, path)
    report, settings = _parse_report(raw, list(grid) + [d.key for d in mc], settings, path)
    box = parse_box(section(raw, "stability_box", path), path)
    name, description = _name_and_description(raw, path)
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
        vehicle=vehicle,
    )
