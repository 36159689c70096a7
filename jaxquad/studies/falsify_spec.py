"""Worst cases found, not sampled: falsification over a box of leaves.

A falsification spec (``sweeps/falsify_*.toml``) holds the run's settings (``controller``,
``reference``, ``T``, ...), ``[fixed]`` overrides, an optional ``gains_file``, the weighted
index to maximise (``[objective.<ch>]`` tables as in a tuning spec), the box::

    [box]                                   # leaves searched, uniform bounds
    "plant.m"  = { low = 0.7, high = 1.3, relative = true }   # x nominal
    "disturbance.fz.amp" = { low = 0.0, high = 1.0 }          # absolute

and ``[falsify]``: ``budget`` (rollouts each method may spend), ``screen`` (the Monte Carlo
screen that seeds the gradient method), ``starts``, ``learning_rate`` (in box units, [0, 1]
per leaf), ``eps`` (the surrogate's width for the gradient), ``diverged_penalty``, ``keep`` (the worst
variants each run keeps) and ``repeats`` (independent runs of every method, each with its
own random stream: the comparison of the methods is over these runs).

The methods and their score: :mod:`jaxquad.studies.falsify`; ``jaxquad falsify``'s folder:
:mod:`jaxquad.runs.falsify`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import get
from jaxquad.spec.sweep import SweepSpec, parse_spec
from jaxquad.spec.tune import parse_weights
from jaxquad.spec.values import integer, names_problem, positive, read_toml, section

METHODS = ("montecarlo", "gradient", "cmaes")


#: Most rollouts a method may spend: the Monte Carlo method scores its whole budget in one
#: batch, whose table (about a kilobyte a rollout) must fit in memory.
MAX_BUDGET = 1_000_000


FALSIFY_DEFAULTS = {
    "budget": 512,
    "screen": 128,
    "starts": 8,
    "learning_rate": 0.05,
    "eps": 1e-3,
    "diverged_penalty": 100.0,
    "keep": 5,
    "repeats": 5,
}


@dataclass(frozen=True)
class FalsifySpec:
    """A parsed, validated falsification spec (see the module docstring)."""

    name: str
    path: str
    sweep: SweepSpec  # settings, fixed, base gains; its Monte Carlo fields are the box
    weights: dict
    keys: tuple[str, ...]  # canonical dotted keys of the box
    low: np.ndarray  # (d,) absolute bounds
    high: np.ndarray
    budget: int
    screen: int
    starts: int
    learning_rate: float
    eps: float
    diverged_penalty: float
    keep: int
    repeats: int

    def values(self, u: np.ndarray) -> dict:
        """Box coordinates u (..., d) in [0, 1] -> {dotted key: values}."""
        return {
            k: self.low[i] + u[..., i] * (self.high[i] - self.low[i])
            for i, k in enumerate(self.keys)
        }


def _fail(name: str, key: str, message: str) -> ConfigError:
    return ConfigError(f"{name}: [falsify] {key}", message)


def load_falsify_spec(path: str) -> FalsifySpec:
    """Read and validate a falsification spec; errors name the offending key."""
    return parse_falsify_spec(read_toml(path), path)


def parse_falsify_spec(raw: dict, path: str = "falsify.toml") -> FalsifySpec:
    """Validate a falsification spec given as a mapping (the parsed TOML)."""
    raw = dict(raw)
    name = os.path.basename(path)
    table = section(raw, "falsify", name)
    objective = raw.pop("objective", {})
    box = raw.pop("box", None)
    raw.pop("falsify", None)
    for key in sorted(set(table) - set(FALSIFY_DEFAULTS)):
        raise _fail(name, key, f"unknown key; allowed: {', '.join(FALSIFY_DEFAULTS)}")
    opts = {**FALSIFY_DEFAULTS, **table}
    _check_options(opts, name)
    if not isinstance(box, dict) or not box:
        raise ConfigError(
            f"{name}: [box]",
            'the leaves to search, e.g. "plant.m" = { low = 0.7, high = 1.3, relative = true }',
        )
    for key in ("montecarlo", "grid"):
        if key in raw:
            raise ConfigError(f"{name}: [{key}]", "not in a falsification spec; the box is [box]")
    fields = {}
    for key, entry in box.items():
        if not isinstance(entry, dict) or set(entry) - {"low", "high", "relative"}:
            raise ConfigError(f"{name}: [box] {key}", "a table { low, high, relative }")
        fields[key] = {"dist": "uniform", **entry}
    named = list(fields) + list(section(raw, "fixed", name))
    if any(k.startswith("noise.") for k in named):
        raise ConfigError(
            f"{name}: noise", "measurement noise makes the worst case a property of one noise draw"
        )
    if any(k.startswith("wind.turbulence.") for k in named):
        raise ConfigError(
            f"{name}: wind.turbulence",
            "turbulence makes the worst case a property of one random draw; allowed: the mean "
            "wind and gusts (wind.mean.*, wind.gust.*)",
        )
    try:  # the box is parsed as Monte Carlo fields: its errors name the section it is
        sweep = parse_spec({**raw, "montecarlo": {"samples": 1, "fields": fields}}, path)
    except ConfigError as exc:
        if "[montecarlo" not in str(exc):
            raise
        field = exc.field.replace("[montecarlo.fields]", "[box]")
        message = str(exc)[len(exc.field) + 2 :].replace("[montecarlo.fields]", "[box]")
        raise ConfigError(field, message) from None
    weights = parse_weights(objective, raw.get("reference"), name)
    keys = tuple(d.key for d in sweep.mc)
    scale = [float(np.asarray(get(sweep.base, d.key))) if d.relative else 1.0 for d in sweep.mc]
    low = np.array([d.args["low"] * s for d, s in zip(sweep.mc, scale)])
    high = np.array([d.args["high"] * s for d, s in zip(sweep.mc, scale)])
    return FalsifySpec(
        name=sweep.name,
        path=path,
        sweep=sweep,
        weights=weights,
        keys=keys,
        low=low,
        high=high,
        **{k: opts[k] for k in FALSIFY_DEFAULTS},
    )


def _check_options(opts: dict, name: str) -> None:
    integer(opts["budget"], name, "[falsify] budget", 1, MAX_BUDGET)
    for key in ("screen", "starts", "keep", "repeats"):
        integer(opts[key], name, f"[falsify] {key}", 1, MAX_BUDGET)
    for key in ("learning_rate", "eps", "diverged_penalty"):
        positive(opts[key], name, f"[falsify] {key}")
    if opts["starts"] > opts["screen"]:
        raise _fail(name, "starts", f"value {opts['starts']} exceeds screen = {opts['screen']}")
    if opts["budget"] < opts["screen"] + 2 * opts["starts"]:
        raise _fail(
            name,
            "budget",
            f"value {opts['budget']} leaves no gradient step; allowed: >= screen + 2 starts "
            f"= {opts['screen'] + 2 * opts['starts']}",
        )


def check_methods(methods: list, where: str = "--methods") -> tuple[str, ...]:
    """The methods to run: a non-empty list of distinct names of :data:`METHODS`; errors
    are named ``where``."""
    problem = names_problem(methods, METHODS, "method")
    if problem:
        raise ConfigError(where, problem)
    return tuple(methods)


def falsify_identity(spec: FalsifySpec, methods) -> dict:
    """What a falsification folder's run is: the spec's content (box, settings, the resolved
    parameters, gains_file included), the objective, the options, the methods, jaxquad."""
    from jaxquad.store.manifest import digest
    from jaxquad.store.provenance import package_version

    options = {k: getattr(spec, k) for k in FALSIFY_DEFAULTS}
    return {
        "spec": spec.name,
        "spec_path": spec.path,
        "spec_sha256": digest(spec.sweep.digest(), spec.weights, options, list(methods)),
        "jaxquad": package_version("jaxquad"),
    }
