"""Which controller? Every controller tuned alike, then all flown on one held-out population.

A comparison spec (``sweeps/compare_controllers.toml``) is a sweep spec's population (its
settings, ``[fixed]`` and ``[montecarlo]``, no grid) plus a ``[compare]`` table::

    [compare]
    controllers = ["st-equivalent", "smc", "pid", ...]   # names of the controller registry
    dt_ctrl = [1e-3, 2e-3, 5e-3]                         # controller sample times [s]
    tune = "compare_tune.toml"                           # the tuning every controller gets
    table_one = ["st-equivalent", "st-paper"]            # also flown with Table I gains

:func:`jaxquad.runs.compare.run_compare` tunes each controller with the tuning spec (its ``controller`` set,
the controller's default gains tuned: same plants, objective, optimiser and budget for all),
writing ``OUT/tuned/<controller>/`` as ``jaxquad tune`` does; then flies every tuned
controller (and the ``table_one`` ones with Table I gains) on the population at every sample
time, each flight a sweep in ``OUT/flights/<label>/`` (resumable chunk by chunk), and merges
the flights into ``OUT/results.parquet`` with the columns ``flight``, ``controller``,
``gains`` (``tuned`` or ``Table I``) and ``settings.dt_ctrl`` beside every index.

``OUT`` is a study folder (:mod:`jaxquad.store.folder`): locked, its ``results.parquet``
and report recorded in its manifest, whose identity is the comparison spec's content, the
tuning spec's content per controller (and every file they read) and jaxquad's version.
``tuned/<controller>/`` are tuning folders and ``flights/<label>/`` sweep folders under the
same rules: a ``gains.toml`` there that no manifest lists is refused, never flown. With
``resume`` a killed run continues (finished tunings reused, flights from their parts, the
table merged and the report redrawn; a finished run's table is reused as it is and only the
report redrawn); an edited spec or tuning spec is refused on resume
(its tunings would not be the ones in OUT): ``force`` tunes and flies again.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

from jaxquad.control.registry import CONTROLLERS
from jaxquad.errors import ConfigError
from jaxquad.spec.sweep import SweepSpec, parse_spec
from jaxquad.spec.values import names, positive, read_toml, spec_error, string
from jaxquad.store.manifest import digest

COMPARE_KEYS = ("controllers", "dt_ctrl", "tune", "table_one")
#: What :func:`run_compare` writes in OUT besides ``tuned/`` and ``flights/``.
COMPARE_FILES = (
    "results.parquet",
    "summary.md",
    "verdicts.json",
    "table.csv",
    "pareto_chattering.png",
    "pareto_effort.png",
    "ecdf.png",
)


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
        tuned = tuning_spec(tune_path, name).sweep.vehicle
        if tuned != population.vehicle:
            raise ConfigError(
                f"{os.path.basename(path)}: vehicle",
                f"the population flies {population.vehicle!r}, its tuning spec {tune!r} tunes "
                f"for {tuned!r}; allowed: the same vehicle in both",
            )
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
    from jaxquad.spec.tune import parse_tune_spec

    raw = read_toml(tune_path)
    for key in ("controller", "law"):
        if key in raw:
            raise ConfigError(
                f"{os.path.basename(tune_path)}: {key}", "set per controller by jaxquad compare"
            )
    return parse_tune_spec({**raw, "controller": controller}, tune_path)


def compare_identity(spec: CompareSpec) -> dict:
    """What a comparison folder's run is: the population, flights and sample times, every
    controller's tuning (:func:`~jaxquad.tuning.record.tune_identity`: the tuning spec's
    content and every file it reads) and jaxquad's version."""
    from jaxquad.store.provenance import package_version
    from jaxquad.tuning.record import tune_identity

    tunings = {
        c: tune_identity(tuning_spec(spec.tune_path, c), baselines=False)["spec_sha256"]
        for c in spec.controllers
    }
    return {
        "spec": spec.name,
        "spec_path": spec.path,
        "tune_path": spec.tune_path,
        "spec_sha256": digest(
            spec.population.digest(),
            list(spec.controllers),
            list(spec.dt_ctrl),
            list(spec.table_one),
            tunings,
        ),
        "jaxquad": package_version("jaxquad"),
    }
