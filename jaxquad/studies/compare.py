"""Which controller? Every controller tuned alike, then all flown on one held-out population.

A comparison spec (``sweeps/compare_controllers.toml``) is a sweep spec's population (its
settings, ``[fixed]`` and ``[montecarlo]``, no grid) plus a ``[compare]`` table::

    [compare]
    controllers = ["st-equivalent", "smc", "pid", ...]   # names of the controller registry
    dt_ctrl = [1e-3, 2e-3, 5e-3]                         # controller sample times [s]
    tune = "compare_tune.toml"                           # the tuning every controller gets
    table_one = ["st-equivalent", "st-paper"]            # also flown with Table I gains

:func:`run_compare` tunes each controller with the tuning spec (its ``controller`` set,
the controller's default gains tuned: same plants, objective, optimiser and budget for all),
writing ``OUT/tuned/<controller>/`` as ``jaxquad tune`` does; then flies every tuned
controller (and the ``table_one`` ones with Table I gains) on the population at every sample
time, each flight a sweep in ``OUT/flights/<label>/`` (resumable chunk by chunk), and merges
the flights into ``OUT/results.parquet`` with the columns ``flight``, ``controller``,
``gains`` (``tuned`` or ``Table I``) and ``settings.dt_ctrl`` beside every index. A killed
run resumes: finished tunings are reused and the flights continue from their parts.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

import pandas as pd

from jaxquad.control.registry import CONTROLLERS
from jaxquad.errors import ConfigError
from jaxquad.studies.spec import SweepSpec, parse_spec, read_toml
from jaxquad.studies.spec_values import names, positive, spec_error, string
from jaxquad.studies.store_io import write_parquet

COMPARE_KEYS = ("controllers", "dt_ctrl", "tune", "table_one")


@dataclass(frozen=True)
class Flight:
    """One gain set flown on the population: ``label`` names its folder and table rows."""

    label: str
    controller: str
    tuned: bool


@dataclass(frozen=True)
class CompareSpec:
    """A parsed, validated comparison spec (see the module docstring)."""

    name: str
    path: str
    population: SweepSpec  # the held-out population (no grid)
    raw: dict  # the population's raw table, to build each flight's sweep from
    controllers: tuple[str, ...]
    dt_ctrl: tuple[float, ...]
    tune_path: str
    table_one: tuple[str, ...]

    @property
    def flights(self) -> list[Flight]:
        """Every tuned controller, then the Table I flights."""
        tuned = [Flight(f"{c}-tuned", c, True) for c in self.controllers]
        return tuned + [Flight(f"{c}-table1", c, False) for c in self.table_one]


def _fail(path: str, key: str, message: str) -> ConfigError:
    return ConfigError(f"{os.path.basename(path)}: [compare] {key}", message)


def load_compare_spec(path: str) -> CompareSpec:
    """Read and validate a comparison spec; errors name the offending key."""
    return parse_compare_spec(read_toml(path), path)


def parse_compare_spec(raw: dict, path: str = "compare.toml") -> CompareSpec:
    """Validate a comparison spec given as a mapping (the parsed TOML)."""
    raw = dict(raw)
    table = raw.pop("compare", None)
    if not isinstance(table, dict):
        raise _fail(path, "", "a comparison spec needs a [compare] table")
    for key in set(table) - set(COMPARE_KEYS):
        raise _fail(path, key, f"unknown key; allowed: {', '.join(COMPARE_KEYS)}")
    for key in ("controller", "law", "grid", "gains_file"):
        if key in raw:
            raise ConfigError(
                f"{os.path.basename(path)}: {key}",
                "set per flight by jaxquad compare; allowed: the population's settings, "
                "[fixed] and [montecarlo]",
            )
    population = parse_spec(raw, path)
    if not population.mc:
        raise ConfigError(f"{os.path.basename(path)}: [montecarlo]", "the population is missing")
    controllers = _names(table.get("controllers"), "controllers", path)
    table_one = _names(table.get("table_one", []), "table_one", path, empty=True)
    for name in table_one:
        if name not in controllers:
            raise _fail(path, "table_one", f"{name!r} is not one of controllers")
    dt_ctrl = _sample_times(table.get("dt_ctrl"), population, path)
    tune = string(
        table.get("tune"),
        path,
        "[compare] tune",
        "the tuning spec's file name (relative to this spec)",
    )
    tune_path = os.path.join(os.path.dirname(path), tune)
    for name in controllers:  # every tuning is valid before anything runs
        tuning_spec(tune_path, name)
    return CompareSpec(
        name=population.name,
        path=path,
        population=population,
        raw=raw,
        controllers=controllers,
        dt_ctrl=dt_ctrl,
        tune_path=tune_path,
        table_one=table_one,
    )


def _names(value, key: str, path: str, empty: bool = False) -> tuple[str, ...]:
    return names(value, CONTROLLERS, path, f"[compare] {key}", "controller", empty)


def _sample_times(value, population: SweepSpec, path: str) -> tuple[float, ...]:
    if not isinstance(value, list) or not value:
        raise _fail(path, "dt_ctrl", "a non-empty list of sample times [s]")
    for i, v in enumerate(value):
        positive(v, path, "[compare] dt_ctrl")
        if v in value[:i]:
            raise spec_error(
                path, "[compare] dt_ctrl", f"{v!r} is listed twice; allowed: distinct sample times"
            )
    for v in value:
        try:
            dataclasses.replace(population.settings, dt_ctrl=float(v))
        except ConfigError as exc:
            raise _fail(path, "dt_ctrl", str(exc).split(": ", 1)[1]) from None
    return tuple(float(v) for v in value)


def tuning_spec(tune_path: str, controller: str):
    """The tuning spec of one controller: the common tuning with its ``controller`` set."""
    from jaxquad.studies.tune_spec import parse_tune_spec

    raw = read_toml(tune_path)
    for key in ("controller", "law"):
        if key in raw:
            raise ConfigError(
                f"{os.path.basename(tune_path)}: {key}", "set per controller by jaxquad compare"
            )
    return parse_tune_spec({**raw, "controller": controller}, tune_path)


def _tuned_gains(spec: CompareSpec, controller: str, out: str, progress) -> str:
    """``OUT/tuned/<controller>/gains.toml``: tuned now, or reused from a finished run of the
    same tuning spec and controller."""
    from jaxquad.studies.tuning import run_tuning

    folder = os.path.join(out, "tuned", controller)
    path = os.path.join(folder, "gains.toml")
    if os.path.exists(path):
        done = read_toml(path).get("tuned_for", {})
        if done.get("controller") == controller and done.get("spec") == spec.tune_path:
            progress(f"{controller}: tuned gains of a finished run reused ({path})")
            return path
    progress(f"{controller}: tuning ({spec.tune_path})")
    # no CMA-ES/TPE baselines here: the controllers are compared, not the tuner
    run_tuning(
        tuning_spec(spec.tune_path, controller), out=folder, progress=progress, baselines=False
    )
    return path


def _fly(spec: CompareSpec, flight: Flight, gains_file: str | None, out: str, progress):
    """One flight: the population at every sample time under one gain set (a sweep)."""
    from jaxquad.studies.sweep import run_sweep

    raw = {
        **spec.raw,
        "name": flight.label,
        "controller": flight.controller,
        "grid": {"settings.dt_ctrl": list(spec.dt_ctrl)},
    }
    if gains_file:
        raw["gains_file"] = os.path.abspath(gains_file)
    sweep = parse_spec(raw, spec.path)
    folder = os.path.join(out, "flights", flight.label)
    progress(f"{flight.label}: flying {sweep.n_variants:_} variants")
    df = run_sweep(
        sweep,
        out=folder,
        resume=os.path.exists(os.path.join(folder, "manifest.json")),
        devices=None,
        progress=False,
        report=False,
    )
    df.insert(0, "gains", "tuned" if flight.tuned else "Table I")
    df.insert(0, "controller", flight.controller)
    df.insert(0, "flight", flight.label)
    return df


def run_compare(spec: CompareSpec, out: str | None = None, progress=print) -> pd.DataFrame:
    """Tune, fly and report (module docstring); returns the merged table."""
    from jaxquad.reports.compare import write_report

    out = out or os.path.join("reports", "compare")
    os.makedirs(out, exist_ok=True)
    gains = {c: _tuned_gains(spec, c, out, progress) for c in spec.controllers}
    tables = [
        _fly(spec, f, gains[f.controller] if f.tuned else None, out, progress) for f in spec.flights
    ]
    df = pd.concat(tables, ignore_index=True)
    write_parquet(df, os.path.join(out, "results.parquet"))
    write_report(spec, df, out)
    return df
