"""Worst cases found, not sampled: falsification over a box of leaves (the spec:
:mod:`jaxquad.studies.falsify_spec`).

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

Every method runs ``repeats`` times (:func:`run_seed`): run r of the Monte Carlo and the
gradient method draw from one random stream, so the gradient's screen is the first
``screen`` samples of that Monte Carlo run's (common random numbers: the two are compared run
by run, paired); CMA-ES's run r has seed ``seed + r``.

:func:`falsify` returns a DataFrame of every run's best variants (the box values, every
index, the outcome columns, J, method, repeat, rollouts);
:func:`jaxquad.runs.falsify.run_falsify` writes its folder.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from jaxquad._xla.kept import kept
from jaxquad._xla.precision import float64
from jaxquad.physics.param_keys import with_values
from jaxquad.sim.batch import cast, fold_in_each, simulate_batch
from jaxquad.sim.closed_loop import rollout
from jaxquad.sim.convergence import outcome_columns
from jaxquad.spec.values import public_key
from jaxquad.studies.falsify_spec import METHODS, FalsifySpec, check_methods
from jaxquad.tuning.ascent import projected_ascent
from jaxquad.tuning.objective import weighted_indices


def score(result, weights: dict, penalty: float, T: float):
    """J of each variant of a rollout result (module docstring); arrays in, arrays out."""
    soon = jnp.where(result.diverged, 1.0 + (T - jnp.nan_to_num(result.t_diverged)) / T, 0.0)
    return jnp.where(result.diverged, 0.0, weighted_indices(result, weights, T)) + penalty * soon


def true_scores(spec: FalsifySpec, values: dict) -> tuple[np.ndarray, object]:
    """J (N,) of N variants flown in one batch with the true law (``values``: dotted box key
    -> (N,) values) and their rollout result; J in the run's precision (float64 under
    ``x64``: jnp outside :func:`~jaxquad._xla.precision.float64` would round it to float32)."""
    s = spec.sweep.settings
    values = {k: np.asarray(v) for k, v in values.items()}
    result = simulate_batch(values, spec.sweep.base, s, seed=spec.sweep.seed)
    with float64(s.x64):
        J = np.asarray(score(result, spec.weights, spec.diverged_penalty, s.T))
    return np.where(np.isfinite(J), J, spec.diverged_penalty * 2.0), result


def nudged_scores(spec: FalsifySpec, values: dict, n: int = 8, seed: int = 0) -> np.ndarray:
    """J (n,) of ``n`` flights of one variant (``values``: dotted box key -> its value), in
    one batch as the table's rows are flown, each with every box value moved by one unit in
    the last place of the run's precision, up or down (drawn with ``seed``; clipped to the
    box). Their spread is the part of the variant's J that rounding decides: none for a
    smooth flight, all its digits for one that amplifies a 1-ulp difference."""
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"n: value {n!r} is out of range; allowed: integer >= 1")
    dtype = np.float64 if spec.sweep.settings.x64 else np.float32
    x = np.array([values[k] for k in spec.keys], dtype)
    up = np.random.default_rng(seed).integers(0, 2, size=(n, len(x))).astype(bool)
    moved = np.where(up, np.nextafter(x, dtype(np.inf)), np.nextafter(x, dtype(-np.inf)))
    moved = np.clip(moved, spec.low.astype(dtype), spec.high.astype(dtype))
    return true_scores(spec, {k: moved[:, i] for i, k in enumerate(spec.keys)})[0]


class _Scorer:
    """True-law scores of batches of box points, counting the rollouts spent."""

    def __init__(self, spec: FalsifySpec):
        self.spec = spec
        self.rollouts = 0

    def __call__(self, u: np.ndarray) -> tuple[np.ndarray, object]:
        u = np.clip(np.atleast_2d(u), 0.0, 1.0)
        self.rollouts += len(u)
        return true_scores(self.spec, self.spec.values(u))


def _gradient_function(spec: FalsifySpec):
    """``u (S, d) -> (J (S,), dJ/du (S, d))`` of the smooth surrogate law, jitted; built once
    per box, objective and settings (:func:`jaxquad.tuning.objective.kept`), so a second
    falsification of the same spec reuses the compiled program."""
    sw = spec.sweep
    key = repr(
        (
            "falsify-gradient",
            sw.settings,
            sw.base,
            sw.seed,
            tuple(spec.keys),
            tuple(float(v) for v in spec.low),
            tuple(float(v) for v in spec.high),
            spec.eps,
            spec.weights,
            spec.diverged_penalty,
        )
    )
    return kept(key, lambda: _build_gradient_function(spec))


def _build_gradient_function(spec: FalsifySpec):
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


def _cmaes(
    spec: FalsifySpec, scorer: _Scorer, progress, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    from cmaes import CMA

    d = len(spec.keys)
    cma = CMA(
        mean=np.full(d, 0.5),
        sigma=0.3,
        bounds=np.tile([0.0, 1.0], (d, 1)),
        population_size=max(spec.starts, 4),
        seed=seed,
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


#: Run r's random stream is ``seed + STREAM * r`` (far apart from the spec's own seed uses).
STREAM = 1000


def run_seed(spec: FalsifySpec, repeat: int) -> int:
    """The seed of run ``repeat``: the Monte Carlo and the gradient method's random stream
    (shared: common random numbers), and CMA-ES's ``seed + repeat``."""
    return spec.sweep.seed + STREAM * repeat


def falsify(spec: FalsifySpec, methods=METHODS, progress=print) -> pd.DataFrame:
    """Run every method ``repeats`` times at the spec's budget and return each run's
    ``keep`` worst variants, re-scored with the true law: columns method, repeat, rank,
    rollouts (of that run), J, the box's public keys, every index of the run (``z.ITAE``,
    ..., ``diverged``, ``t_diverged``) and the outcome columns (``outcome``, ``converged``,
    ``lost``, ``t_lost``: :func:`~jaxquad.sim.convergence.outcome_columns` at the spec's
    ``[report]`` tolerances). ``attrs["gradient_trace"]``: the first run's ascent."""
    frames, trace = [], []
    check_methods(list(methods), "methods")
    spec.sweep.check_inert()
    for method in methods:
        for repeat in range(spec.repeats):
            frames.append(_run(spec, method, repeat, progress, trace if repeat == 0 else []))
    out = pd.concat(frames, ignore_index=True)
    out.attrs["gradient_trace"] = (
        trace  # (the surrogate's J is that of the iterate before its step)
    )
    return out


def _run(spec: FalsifySpec, method: str, repeat: int, progress, trace: list) -> pd.DataFrame:
    """One run of one method: its ``keep`` worst variants, re-scored (see :func:`falsify`)."""
    rng = np.random.default_rng(run_seed(spec, repeat))
    scorer = _Scorer(spec)
    if method == "montecarlo":
        u, J = _montecarlo(spec, rng, scorer)
    elif method == "gradient":
        u, J = _gradient(spec, rng, scorer, progress, trace)
    else:
        u, J = _cmaes(spec, scorer, progress, seed=spec.sweep.seed + repeat)
    spent = scorer.rollouts
    top = np.argsort(-J)[: spec.keep]
    J_again, result = _Scorer(spec)(u[top])
    table = pd.DataFrame({public_key(k): v for k, v in spec.values(u[top]).items()})
    cols = result.columns()
    report = spec.sweep.report
    cols = pd.DataFrame(
        {**cols, **outcome_columns(cols, report.tolerance, report.position_tolerance)}
    )
    frame = pd.concat([table, cols.drop(columns=[c for c in cols if c in table])], axis=1)
    frame.insert(0, "J", J_again)
    frame.insert(0, "rollouts", spent)
    frame.insert(0, "rank", np.arange(1, len(top) + 1))
    frame.insert(0, "repeat", repeat)
    frame.insert(0, "method", method)
    progress(f"{method} repeat {repeat}: {spent} rollouts, worst J {J_again.max():.6g}")
    return frame
