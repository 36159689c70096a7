"""Worst cases found, not sampled: falsification over a box of leaves.

A falsification spec (``sweeps/falsify_*.toml``) holds the run's settings (``controller``,
``reference``, ``T``, ...), ``[fixed]`` overrides, an optional ``gains_file``, the weighted
index to maximise (``[objective.<ch>]`` tables as in a tuning spec), the box::

    [box]                                   # leaves searched, uniform bounds
    "plant.m"  = { low = 0.7, high = 1.3, relative = true }   # x nominal
    "disturbance.fz.amp" = { low = 0.0, high = 1.0 }          # absolute

and ``[falsify]``: ``budget`` (rollouts each method may spend), ``screen`` (the Monte Carlo
screen that seeds the gradient method), ``starts``, ``learning_rate`` (in box units, [0, 1]
per leaf), ``eps`` (the surrogate's width for the gradient), ``diverged_penalty``.

The score of a variant is J = sum_ch sum_term w * index + penalty * (1 + (T - t_f) / T) if it
diverged at t_f (so failing sooner scores higher). Three methods, each with the same rollout
budget, every candidate scored with the TRUE law:

* ``montecarlo``: the worst of ``budget`` uniform samples of the box;
* ``gradient``: the worst ``starts`` of a ``screen``-sample Monte Carlo screen seed projected
  gradient ascent (Adam on the box coordinates, clipped to [0, 1]); the gradient is that of
  the smooth surrogate law (SPEC 6, width ``eps``), each iterate scored with the true law.
  One ascent step of one start costs two rollouts (the gradient's and the true score), so
  the method runs (budget - screen) / (2 starts) steps;
* ``cmaes``: CMA-ES (the ``cmaes`` package) on the box coordinates, popsize ``starts``,
  ``budget`` evaluations.

:func:`falsify` returns a DataFrame of every method's best variants (the box values, every
index, J, method, rollouts); :func:`run_falsify` (``jaxquad falsify``) writes it as
``OUT/worst.parquet`` with ``OUT/summary.md`` and the worst variant's trajectory
(:mod:`jaxquad.reports.falsify`) in a study folder (:mod:`jaxquad.store.folder`): with
``resume``, a ``worst.parquet`` of the same spec, methods and inputs is reused and the report
redrawn.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pandas as pd

from jaxquad._xla.precision import float64
from jaxquad.errors import ConfigError
from jaxquad.physics.params import get, with_values
from jaxquad.sim.batch import cast, fold_in_each, simulate_batch
from jaxquad.sim.closed_loop import rollout
from jaxquad.spec.sweep import SweepSpec, parse_spec
from jaxquad.spec.tune import parse_weights
from jaxquad.spec.values import (
    integer,
    names_problem,
    positive,
    public_key,
    read_toml,
    section,
)
from jaxquad.studies.tune_objective import weighted_indices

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
    sweep = parse_spec({**raw, "montecarlo": {"samples": 1, "fields": fields}}, path)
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
    for key in ("screen", "starts", "keep"):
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


# ----------------------------------------------------------------------------- scoring
def score(result, weights: dict, penalty: float, T: float):
    """J of each variant of a rollout result (module docstring); arrays in, arrays out."""
    soon = jnp.where(result.diverged, 1.0 + (T - jnp.nan_to_num(result.t_diverged)) / T, 0.0)
    return jnp.where(result.diverged, 0.0, weighted_indices(result, weights, T)) + penalty * soon


class _Scorer:
    """True-law scores of batches of box points, counting the rollouts spent."""

    def __init__(self, spec: FalsifySpec):
        self.spec = spec
        self.rollouts = 0
        s = spec.sweep.settings
        self.settings = s

    def __call__(self, u: np.ndarray) -> tuple[np.ndarray, object]:
        u = np.clip(np.atleast_2d(u), 0.0, 1.0)
        self.rollouts += len(u)
        values = {k: np.asarray(v) for k, v in self.spec.values(u).items()}
        result = simulate_batch(
            values, self.spec.sweep.base, self.settings, seed=self.spec.sweep.seed
        )
        J = np.asarray(
            score(result, self.spec.weights, self.spec.diverged_penalty, self.settings.T)
        )
        return np.where(np.isfinite(J), J, self.spec.diverged_penalty * 2.0), result


def _gradient_function(spec: FalsifySpec):
    """``u (S, d) -> (J (S,), dJ/du (S, d))`` of the smooth surrogate law, jitted."""
    s = spec.sweep.settings
    smooth = dataclasses.replace(
        s,
        smooth=True,
        disturbance=s.disturbance or any(k.startswith("disturbance.") for k in spec.keys),
        checkpoint_every=_block(s.n_ctrl),
    )
    base = cast(with_values(spec.sweep.base, {"eps": spec.eps}), smooth)
    dtype = jnp.float64 if s.x64 else jnp.float32
    low, high = jnp.asarray(spec.low, dtype), jnp.asarray(spec.high, dtype)

    def one(u, key):
        values = {k: low[i] + u[i] * (high[i] - low[i]) for i, k in enumerate(spec.keys)}
        r = rollout(with_values(base, values), smooth, key)
        return score(r, spec.weights, spec.diverged_penalty, s.T)

    seed_key = jax.random.PRNGKey(spec.sweep.seed)

    @jax.jit
    def batch(u):
        # row i gets the noise and wind key the scorer's simulate_batch gives row i
        keys = fold_in_each(seed_key, jnp.arange(u.shape[0]))
        return jax.vmap(jax.value_and_grad(one))(u, keys)

    return batch, dtype


def _block(n: int) -> int:
    """A checkpoint block near sqrt(n) that divides n (memory of the backward pass)."""
    best = 1
    for b in range(1, int(math.isqrt(n)) + 1):
        if n % b == 0:
            best = b
    return best if best > 1 else 0


@dataclass(frozen=True)
class AscentStep:
    """One step of :func:`projected_ascent`: its number (from 1), the new iterate u (S, d)
    in [0, 1], its true score J (S,), the surrogate's J (S,) at the iterate before the step,
    and how many starts had no finite gradient (they held still)."""

    step: int
    u: np.ndarray
    J: np.ndarray
    surrogate: np.ndarray
    nonfinite: int


def projected_ascent(value_and_grad, score, u, steps: int, learning_rate: float, dtype):
    """Projected gradient ascent of S starts at once (Adam on box coordinates, clipped to
    [0, 1]), yielding an :class:`AscentStep` per step.

    Args:
        value_and_grad: ``u (S, d) -> (surrogate J (S,), dJ/du (S, d))`` (jitted).
        score: ``u (S, d) -> true J (S,)`` (counts its own rollouts).
        u: (S, d) starting box coordinates.
        steps: ascent steps; learning_rate: Adam's, in box units; dtype: of the gradient's
            arguments.

    Used by the ``gradient`` method here and by min-max tuning
    (:mod:`jaxquad.studies.minmax`); the caller counts the gradient's rollouts (S a step).
    """
    u = np.asarray(u, float)
    opt = optax.adam(learning_rate)
    state = opt.init(jnp.asarray(u, dtype))
    for k in range(steps):
        smooth, g = value_and_grad(jnp.asarray(u, dtype))
        g = np.asarray(g, float)
        bad = int((~np.isfinite(g).all(axis=1)).sum())
        g = np.where(np.isfinite(g), g, 0.0)  # a start with no finite gradient holds still
        # (optax's step count is an int32 in its float arithmetic: standard promotion)
        with jax.numpy_dtype_promotion("standard"):
            updates, state = opt.update(jnp.asarray(-g, dtype), state)  # ascent
        u = np.clip(u + np.asarray(updates, float), 0.0, 1.0)
        J = np.asarray(score(u))
        yield AscentStep(k + 1, u, J, np.asarray(smooth), bad)


# ----------------------------------------------------------------------------- methods
def _montecarlo(spec: FalsifySpec, rng, scorer: _Scorer) -> tuple[np.ndarray, np.ndarray]:
    u = rng.uniform(size=(spec.budget, len(spec.keys)))
    J, _ = scorer(u)
    return u, J


def _gradient(spec: FalsifySpec, rng, scorer: _Scorer, progress, trace: list):
    """The gradient method; appends one record per ascent step to ``trace``: the mean over
    the starts of the surrogate's J and of the true law's J, and the worst true J so far."""
    u0 = rng.uniform(size=(spec.screen, len(spec.keys)))
    J0, _ = scorer(u0)
    trace.append(
        {
            "step": 0,
            "surrogate": np.nan,
            "true": float(J0.max()),
            "worst": float(J0.max()),
            "nonfinite": 0,
        }
    )
    seeds = np.argsort(-J0)[: spec.starts]
    u = u0[seeds]
    seen_u, seen_J = [u0], [J0]
    steps = (spec.budget - spec.screen) // (2 * spec.starts)
    with float64() if spec.sweep.settings.x64 else contextlib.nullcontext():
        grad_fn, dtype = _gradient_function(spec)
        ascent = projected_ascent(
            grad_fn, lambda v: scorer(v)[0], u, steps, spec.learning_rate, dtype
        )
        for step in ascent:
            scorer.rollouts += len(step.u)  # the gradient's rollouts
            seen_u.append(step.u.copy())
            seen_J.append(step.J)
            worst = max(a.max() for a in seen_J)
            trace.append(
                {
                    "step": step.step,
                    "surrogate": float(np.mean(step.surrogate)),
                    "true": float(step.J.mean()),
                    "worst": float(worst),
                    "nonfinite": step.nonfinite,
                }
            )
            progress(f"gradient step {step.step}/{steps}: worst J {worst:.6g}")
    return np.concatenate(seen_u), np.concatenate(seen_J)


def _cmaes(spec: FalsifySpec, scorer: _Scorer, progress) -> tuple[np.ndarray, np.ndarray]:
    from cmaes import CMA

    d = len(spec.keys)
    cma = CMA(
        mean=np.full(d, 0.5),
        sigma=0.3,
        bounds=np.tile([0.0, 1.0], (d, 1)),
        population_size=max(spec.starts, 4),
        seed=spec.sweep.seed,
    )
    seen_u, seen_J = [], []
    left = spec.budget
    while left >= cma.population_size:
        u = np.array([cma.ask() for _ in range(cma.population_size)])
        J, _ = scorer(u)
        cma.tell([(x, -j) for x, j in zip(u, J)])  # cmaes minimises
        seen_u.append(u)
        seen_J.append(J)
        left -= len(u)
    if left:
        u = np.clip(np.array([cma.ask() for _ in range(left)]), 0.0, 1.0)
        seen_u.append(u)
        seen_J.append(scorer(u)[0])
    progress(f"cmaes: worst J {max(a.max() for a in seen_J):.6g}")
    return np.concatenate(seen_u), np.concatenate(seen_J)


def check_methods(methods: list, where: str = "--methods") -> tuple[str, ...]:
    """The methods to run: a non-empty list of distinct names of :data:`METHODS`; errors
    are named ``where``."""
    problem = names_problem(methods, METHODS, "method")
    if problem:
        raise ConfigError(where, problem)
    return tuple(methods)


def falsify(spec: FalsifySpec, methods=METHODS, progress=print) -> pd.DataFrame:
    """Run the methods at the spec's budget and return every method's ``keep`` worst
    variants, re-scored with the true law: columns method, rank, rollouts, J, the box's
    public keys and every index of the run (``z.ITAE``, ..., ``diverged``, ``t_diverged``)."""
    frames, trace = [], []
    check_methods(list(methods), "methods")
    spec.sweep.check_inert()
    for method in methods:
        rng = np.random.default_rng(spec.sweep.seed + METHODS.index(method))
        scorer = _Scorer(spec)
        if method == "montecarlo":
            u, J = _montecarlo(spec, rng, scorer)
        elif method == "gradient":
            u, J = _gradient(spec, rng, scorer, progress, trace)
        else:
            u, J = _cmaes(spec, scorer, progress)
        spent = scorer.rollouts
        top = np.argsort(-J)[: spec.keep]
        J_again, result = _Scorer(spec)(u[top])
        table = pd.DataFrame({public_key(k): v for k, v in spec.values(u[top]).items()})
        cols = pd.DataFrame(result.columns())
        frame = pd.concat([table, cols.drop(columns=[c for c in cols if c in table])], axis=1)
        frame.insert(0, "J", J_again)
        frame.insert(0, "rollouts", spent)
        frame.insert(0, "rank", np.arange(1, len(top) + 1))
        frame.insert(0, "method", method)
        frames.append(frame)
        progress(f"{method}: {spent} rollouts, worst J {J_again.max():.6g}")
    out = pd.concat(frames, ignore_index=True)
    out.attrs["gradient_trace"] = (
        trace  # (the surrogate's J is that of the iterate before its step)
    )
    return out


#: What :func:`run_falsify` writes in OUT.
FALSIFY_FILES = ("worst.parquet", "summary.md", "worst.png")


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


def default_out(spec: FalsifySpec) -> str:
    """``reports/falsify/<spec name>``."""
    return os.path.join("reports", "falsify", spec.name)


def run_falsify(
    spec: FalsifySpec,
    out: str | None = None,
    methods=METHODS,
    progress=print,
    resume: bool = False,
    force: bool = False,
    naming=None,
) -> pd.DataFrame:
    """Falsify and write OUT as ``jaxquad falsify`` does (module docstring); returns the
    table of ``worst.parquet``.

    Args:
        out: output folder (default ``reports/falsify/<name>``). resume: reuse the table of a
            finished run of the same identity (:func:`falsify_identity`) and redraw the
            report. force: start over in an OUT holding another run (only jaxquad's files
            removed). naming: how errors name the folder and flags.
    """
    from jaxquad.reports.falsify import draw_report
    from jaxquad.store.folder import StudyFolder
    from jaxquad.store.manifest import PYTHON

    methods = list(methods)
    spec.sweep.check_inert()  # before OUT is touched: a box key that changes nothing
    out = out or default_out(spec)
    folder = StudyFolder(out, "falsify", falsify_identity(spec, methods), naming or PYTHON)
    try:
        folder.prepare(resume, force, list(FALSIFY_FILES))
        if "worst.parquet" in folder.files:
            df = pd.read_parquet(folder.path("worst.parquet"))
            progress(f"{out}: the table of a finished run of the same spec reused")
        else:
            df = falsify(spec, methods, progress=progress)
            folder.commit("worst.parquet", lambda tmp: df.to_parquet(tmp, index=False))
        with folder.staged() as stage:
            draw_report(spec, df, stage)
        folder.finish()
    finally:
        folder.release()
    return df
