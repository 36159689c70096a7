"""Which controller? Every controller tuned alike, then all flown on one held-out population.

A comparison spec (``sweeps/compare_controllers.toml``) is a sweep spec's population (its
settings, ``[fixed]`` and ``[montecarlo]``, no grid) plus a ``[compare]`` table::

    [compare]
    controllers = ["st-equivalent", "smc", "pid", ...]   # names of the controller registry
    dt_ctrl = [1e-3, 2e-3, 5e-3]                         # controller sample times [s]
    tune = "compare_tune.toml"                           # the tuning every controller gets
    table_one = ["st-equivalent", "st-paper"]            # also flown with Table I gains

The tuning spec says only how to tune (:data:`TUNING_KEYS`: ``[tune]``, ``[objective]``,
``[heldout]``, the number of training plants and their sampler, the seed); what it tunes on is
the population's (:func:`tuning_spec`): its vehicle, reference, horizon, plant step,
``[fixed]`` values (motor lag, noise, disturbances), ``[montecarlo.fields]`` and ``[report]``,
at the first of ``[compare] dt_ctrl`` (flown at every one). Its training, validation and
held-out plants are other draws of the same distributions: their seeds must differ from the
population's (:func:`check_seeds`), so no controller is judged on a plant it was tuned on.

:func:`jaxquad.runs.compare.run_compare` tunes each controller with its tuning spec (its
``controller`` set, the controller's default gains tuned: same plants, objective, optimiser and
budget for all), writing ``OUT/tuned/<controller>/`` as ``jaxquad tune`` does; then flies
every tuned controller, every ``table_one`` one with Table I gains and every other controller
with its default gains (:attr:`CompareSpec.flights`: each controller's untuned flight, what
its tuning is judged against) on the population at every sample time, each flight a sweep in
``OUT/flights/<label>/`` (resumable chunk by chunk), and merges the flights into
``OUT/results.parquet`` with the columns ``flight``, ``controller``, ``gains`` (``tuned``,
``Table I`` or ``default``) and ``settings.dt_ctrl`` beside every index.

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
from jaxquad.physics.state import CHANNELS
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
#: The keys a comparison's tuning spec may give: how to tune, never what on (the
#: population's, :func:`tuning_spec`). ``[montecarlo]`` takes only :data:`TUNING_MC_KEYS`.
TUNING_KEYS = (
    "name",
    "description",
    "seed",
    "chunk",
    "x64",
    "checkpoint_every",
    "truncate_gradient",
    "stability",
    "stability_q",
    "tune",
    "objective",
    "heldout",
    "montecarlo",
)
#: The training plants' number and sampler; their fields are the population's.
TUNING_MC_KEYS = ("samples", "sampler")
#: What the flights' ``gains`` column holds, per kind of flight.
GAINS = ("tuned", "Table I", "default")


@dataclass(frozen=True)
class Flight:
    """One gain set flown on the population: ``label`` names its folder and table rows;
    ``gains`` one of :data:`GAINS` (``Table I`` and ``default`` both fly the controller's
    default gains, Table I being the parameter tree's)."""

    label: str
    controller: str
    gains: str

    @property
    def tuned(self) -> bool:
        return self.gains == "tuned"


@dataclass(frozen=True)
class Tuning:
    """What every controller's tuning shares, as the report states and re-scores it.

    Attributes:
        channels: the tuned channels (``[tune] channels``, in :data:`CHANNELS` order): the
            channels every verdict sums.
        weights: ``{channel: {index: weight}}``, the tuning's ``[objective]``.
        statistic: ``"mean"`` or ``"cvar"``; cvar_level: its level.
        stability_weight: ``[tune] stability_weight`` (its (3.4) penalty is not in the
            flights' table).
        samples, seed: the training plants per batch and their seed; heldout_samples,
            heldout_seed: the tuning's own held-out plants.
        dt_ctrl: the controller sample time the tunings fly [s]; T: their horizon [s].
    """

    channels: tuple[str, ...]
    weights: dict
    statistic: str
    cvar_level: float
    stability_weight: float
    samples: int
    seed: int
    heldout_samples: int
    heldout_seed: int
    dt_ctrl: float
    T: float

    @classmethod
    def of(cls, tune) -> Tuning:
        """The shared part of a :class:`~jaxquad.spec.tune.TuneSpec`."""
        o = tune.options
        return cls(
            channels=tuple(ch for ch in CHANNELS if ch in o.channels),
            weights=tune.weights,
            statistic=str(o.statistic),
            cvar_level=float(o.cvar_level),
            stability_weight=float(o.stability_weight),
            samples=tune.sweep.samples,
            seed=tune.sweep.seed,
            heldout_samples=tune.heldout_samples,
            heldout_seed=tune.heldout_seed,
            dt_ctrl=float(tune.sweep.settings.dt_ctrl),
            T=float(tune.sweep.settings.T),
        )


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
    tuning: Tuning | None = None  # what the tunings share (parse_compare_spec sets it)

    @property
    def flights(self) -> list[Flight]:
        """Every tuned controller, then the Table I flights, then every other controller
        with its default gains: each controller has one untuned flight
        (:meth:`untuned`)."""
        tuned = [Flight(f"{c}-tuned", c, "tuned") for c in self.controllers]
        table = [Flight(f"{c}-table1", c, "Table I") for c in self.table_one]
        default = [
            Flight(f"{c}-default", c, "default")
            for c in self.controllers
            if c not in self.table_one
        ]
        return tuned + table + default

    def untuned(self, controller: str) -> str:
        """The label of ``controller``'s flight with its default gains (its Table I flight
        where it has one)."""
        return f"{controller}-{'table1' if controller in self.table_one else 'default'}"


def _fail(path: str, key: str, message: str) -> ConfigError:
    return ConfigError(f"{os.path.basename(path)}: [compare] {key}", message)


def load_compare_spec(path: str) -> CompareSpec:
    """Read and validate a comparison spec; errors name the offending key."""
    return parse_compare_spec(read_toml(path), path)


def parse_compare_spec(raw: dict, path: str = "compare.toml") -> CompareSpec:
    """Validate a comparison spec given as a mapping (the parsed TOML), and every
    controller's tuning spec (:func:`tuning_spec`, :func:`check_seeds`) with it."""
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
    spec = CompareSpec(
        name=population.name,
        path=path,
        population=population,
        raw=raw,
        controllers=controllers,
        dt_ctrl=dt_ctrl,
        tune_path=os.path.join(os.path.dirname(path), tune),
        table_one=table_one,
    )
    # every tuning is valid, and tunes on other plants than the population's, before
    # anything runs
    tunings = [tuning_spec(spec, name) for name in controllers]
    for t in tunings:
        check_seeds(t, population, spec.tune_path, path)
    return dataclasses.replace(spec, tuning=Tuning.of(tunings[0]))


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


def tuning_raw(spec: CompareSpec, controller: str) -> dict:
    """The tuning spec of one controller as its TOML mapping: the population's settings,
    vehicle, ``[fixed]``, ``[montecarlo.fields]`` and ``[report]`` at the first of
    ``[compare] dt_ctrl``, with the tuning spec's :data:`TUNING_KEYS` (its number of
    training plants, sampler (default: the population's) and seed) and ``controller``."""
    name = os.path.basename(spec.tune_path)
    raw = read_toml(spec.tune_path)
    for key in raw:
        if key not in TUNING_KEYS:
            raise ConfigError(
                f"{name}: {key}",
                f"set by the comparison's population ({os.path.basename(spec.path)}) for "
                f"every tuning; allowed here: {', '.join(TUNING_KEYS)}",
            )
    mc = raw.get("montecarlo", {})
    if not isinstance(mc, dict):
        raise spec_error(name, "[montecarlo]", "must be a table (samples, sampler)")
    for key in mc:
        if key not in TUNING_MC_KEYS:
            raise ConfigError(
                f"{name}: [montecarlo] {key}",
                f"the training plants' {key} is the population's "
                f"({os.path.basename(spec.path)}); allowed here: {', '.join(TUNING_MC_KEYS)}",
            )
    population = {k: v for k, v in spec.raw.items() if k not in ("name", "description", "seed")}
    pop_mc = spec.raw["montecarlo"]
    training = {
        "fields": pop_mc["fields"],
        "sampler": mc.get("sampler", pop_mc.get("sampler", "random")),
        **({"samples": mc["samples"]} if "samples" in mc else {}),
    }
    return {
        **population,
        "dt_ctrl": spec.dt_ctrl[0],
        **raw,
        "montecarlo": training,
        "controller": controller,
    }


def tuning_spec(spec: CompareSpec, controller: str):
    """The tuning spec of one controller (:func:`tuning_raw`), parsed: its training and
    held-out plants drawn from the population's distributions."""
    from jaxquad.spec.tune import parse_tune_spec

    return parse_tune_spec(tuning_raw(spec, controller), spec.tune_path)


def tuning_seeds(tune) -> dict[int, tuple[str, str]]:
    """Every seed a tuning draws plants with: ``{seed: (the key that sets it, what it
    draws)}``, the training plants', (with ``resample``) each step's (the training seed +
    1000 + k, :mod:`jaxquad.tuning.loop`), the validation plants' where the spec has them,
    and the held-out plants'."""
    seeds = {tune.sweep.seed: ("seed", "the training plants' seed")}
    o = tune.options
    if o.resample:
        first = tune.sweep.seed + 1000
        seeds.update(
            {first + k: ("seed", f"step {k}'s resampled training plants") for k in range(o.steps)}
        )
    validation = getattr(tune, "validation_seed", None)
    if validation is not None:
        seeds.setdefault(validation, ("[tune] validation_seed", "the validation plants' seed"))
    seeds.setdefault(tune.heldout_seed, ("[heldout] seed", "the [heldout] seed"))
    return seeds


def check_seeds(tune, population: SweepSpec, tune_path: str, path: str) -> None:
    """Refuse a tuning whose plants could be the population's (a seed of
    :func:`tuning_seeds` equal to the population's ``seed``) or whose held-out plants are
    its training plants (``[heldout] seed`` the training seed)."""
    name = os.path.basename(tune_path)
    if tune.heldout_seed == tune.sweep.seed:
        raise ConfigError(
            f"{name}: [heldout] seed",
            f"value {tune.heldout_seed} is the training plants' seed; the held-out plants "
            "must be other plants: choose another seed",
        )
    taken = tuning_seeds(tune).get(population.seed)
    if taken is not None:
        key, what = taken
        raise ConfigError(
            f"{name}: {key}",
            f"{what} would be {population.seed}, the population's seed "
            f"({os.path.basename(path)}): a controller would be judged on the plants it was "
            "tuned on; choose another seed",
        )


def compare_identity(spec: CompareSpec) -> dict:
    """What a comparison folder's run is: the population, the flights and sample times, every
    controller's tuning (:func:`~jaxquad.tuning.record.tune_identity`: the tuning spec's
    content, the population it draws from and every file it reads) and jaxquad's
    version."""
    from jaxquad.store.provenance import package_version
    from jaxquad.tuning.record import tune_identity

    tunings = {
        c: tune_identity(tuning_spec(spec, c), baselines=False)["spec_sha256"]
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
            [f.label for f in spec.flights],  # which untuned flights the code flies
            tunings,
        ),
        "jaxquad": package_version("jaxquad"),
    }
