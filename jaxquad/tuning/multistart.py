"""Many gradient starts tuned at once: K gain sets x P plants in one batch per step.

Every start is its own tuning (its own iterate, optax state, best iterate), but all of them
share one compiled program: each iteration rolls the K starts out on the same P training
plants as K*P rows of one batch (start-major), takes the gradient of every start's robust
objective, and moves each start with its own optimiser state (optax's update, vmapped over
the starts). Every iterate is scored with the TRUE law on the fixed training plants
(``true_score``) and on the fixed validation plants (``val_score``,
:mod:`jaxquad.tuning.validation`); the result is the (start, iteration) of least
``val_score``, and patience counts on it. With ``[tune] gradient = "straight-through"`` and ``resample =
false`` the gradient's own forward pass is the true law on those plants, so no second
rollout is spent judging.

Where the starts come from is the method's (:mod:`jaxquad.tuning.methods`): a quasi-random
screen of the box (``multistart``) or the best distinct candidates of a CMA-ES run
(``cmaes-gradient``). The gradient is reverse mode (checkpointed scan) or forward-mode
sensitivities (:func:`jaxquad.tuning.masked.forward_rows`, one tangent per gain); which is faster at
the tuner's batch is measured in ``benchmarks/tuner_cost.py`` (benchmarks/README.md, note 35).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxquad import portable
from jaxquad._xla import compiler
from jaxquad._xla.kept import kept
from jaxquad.spec.optimiser import build_optimiser
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Gradient
from jaxquad.tuning import masked
from jaxquad.tuning.objective import draw_plants, make_per_row, objective_key, robust_statistic
from jaxquad.tuning.validation import Validation


def make_starts_objective(spec: TuneSpec, settings, devices: int | None = None):
    """``f(log_gains, plants, eps) -> (K,)``: the robust objective of each of K starts.

    ``log_gains``: (K, G) natural logs of the gains (``spec.keys`` order); ``plants``: dotted
    plant key -> (P,) values, the same P plants for every start (their noise keys 0 .. P - 1,
    as the single-start tuner's); ``eps``: the smooth law's width. The K*P rollouts are one
    batch split over ``devices`` (None: all). Pure and differentiable."""
    o = spec.options
    per_row = make_per_row(spec, settings, devices)

    def objective(log_gains, plants, eps):
        K = log_gains.shape[0]
        P = len(next(iter(plants.values())))
        rows = jnp.repeat(log_gains, P, axis=0)
        ov = {k: jnp.tile(jnp.asarray(v), K) for k, v in plants.items()}
        index = jnp.tile(jnp.arange(P), K)
        per = per_row(rows, ov, eps, index).reshape(K, P)
        return jax.vmap(lambda r: robust_statistic(r, o.statistic, o.cvar_level))(per)

    return objective


def compiled_starts(spec: TuneSpec, smooth, true, devices, mode: str = "reverse"):
    """``(value_and_grad, true_objective)`` jitted, kept by what they compute (as the
    single-start tuner's :func:`~jaxquad.tuning.loop.compiled_objectives`): the K starts'
    smooth-law objectives, gradients and plants masked
    (:func:`jaxquad.tuning.masked.many_starts`), and their true-law objectives."""
    if mode == "forward":  # no checkpointed scan: nothing is stored for a backward pass
        # (nor truncated: a truncation window is the backward pass's)
        smooth = dataclasses.replace(smooth, checkpoint_every=0, truncate_gradient=False)
    vg = kept(
        ("starts_masked_grad", mode, objective_key(spec, smooth, devices, statistic=True)),
        lambda: compiler.jit(masked.many_starts(spec, smooth, devices, mode)),
    )
    per = kept(
        ("starts_true", objective_key(spec, true, devices, statistic=True)),
        lambda: compiler.jit(make_starts_objective(spec, true, devices)),
    )
    return vg, per


@dataclass
class Starts:
    """The K starts between iterations (all arrays numpy, float64 where not the optimiser's).

    Attributes:
        theta: (K, G) log-gains of the current iterates.
        state: the optax state of every start (leaves with a leading K axis).
        best: (K,) least ``val_score`` of each start so far (inf: none yet).
        best_theta: (K, G) the log-gains that gave it.
        stale: iterations since the best over all starts improved by ``min_improvement``.
        reference: the overall best at the last such improvement (patience).
    """

    theta: Any
    state: Any
    best: Any
    best_theta: Any
    stale: int = 0
    reference: float = math.inf


def initial_starts(optimiser, theta: np.ndarray, dtype) -> Starts:
    """:class:`Starts` at the (K, G) log-gains ``theta``, nothing judged yet."""
    th = jnp.asarray(theta, dtype)
    state = jax.vmap(optimiser.init)(th)
    K = th.shape[0]
    return Starts(th, state, np.full(K, np.inf), np.asarray(theta, float).copy())


@dataclass
class StartsLoop:
    """What every iteration of a multi-start tuning uses."""

    spec: TuneSpec
    value_and_grad: Any
    true_objective: Any
    optimiser: Any
    dtype: Any
    judge: dict  # the fixed training plants, on the devices
    reuse_value: bool  # the gradient's forward pass is the true law on the judge plants
    validation: Any  # jaxquad.tuning.validation.Validation: what chooses the result


def starts_loop(spec: TuneSpec, devices, mode: str = "reverse") -> StartsLoop:
    """The compiled programs and the optimiser of a multi-start tuning of ``spec``."""
    o = spec.options
    smooth = dataclasses.replace(spec.settings, smooth=o.gradient.settings_smooth)
    true = dataclasses.replace(spec.settings, smooth=False)
    dtype = jnp.float64 if smooth.x64 else jnp.float32
    vg, per = compiled_starts(spec, smooth, true, devices, mode)
    fixed = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
    judge = {k: jnp.asarray(v, dtype) for k, v in fixed.items()}
    reuse = o.gradient is Gradient.STRAIGHT_THROUGH and not o.resample
    validation = Validation(spec, devices)
    return StartsLoop(spec, vg, per, build_optimiser(o), dtype, judge, reuse, validation)


def iterate(loop: StartsLoop, starts: Starts, k: int, eps: float) -> tuple[list, int]:
    """Iteration k of every start: the gradients, the true-law judgement of the iterates
    (folded into each start's best), one optimiser step each (a start whose gradient is not
    finite stays where it is). Returns one history entry per start and the rollouts spent."""
    spec, o = loop.spec, loop.spec.options
    P = spec.sweep.samples
    plants = loop.judge
    if o.resample:
        drawn = draw_plants(spec, P, spec.sweep.seed + 1000 + k)
        plants = {key: jnp.asarray(v, loop.dtype) for key, v in drawn.items()}
    # an uncommitted copy: the step leaves the iterate on the batch's devices, a sharding
    # the first call did not see, which would compile the program a second time
    theta = jnp.asarray(np.asarray(starts.theta), loop.dtype)
    e = jnp.asarray(eps, loop.dtype)
    values, grad, masked_plants = loop.value_and_grad(theta, plants, e)
    K = theta.shape[0]
    spent = K * P
    if loop.reuse_value:
        true = values
    else:
        true = loop.true_objective(theta, loop.judge, e)
        spent += K * P
    values, grad, true = np.asarray(values), np.asarray(grad), np.asarray(true, float)
    masked_plants = np.asarray(masked_plants)
    val = loop.validation.score(portable.exp(np.asarray(starts.theta, float)))
    spent += K * o.validation_plants
    finite = np.isfinite(grad).all(axis=1) & np.isfinite(values)
    norms = np.sqrt(np.sum(np.where(np.isfinite(grad), grad, 0.0) ** 2, axis=1))
    entries = [
        {
            "step": k,
            "start": s,
            "objective": float(values[s]),
            "true_objective": float(true[s]),
            "val_score": float(val[s]),
            "grad_norm": float(norms[s]) if finite[s] else math.inf,
            "eps": eps,
            "gains": portable.exp(np.asarray(starts.theta[s], float)).tolist(),
            "step_scale": 1.0,
            "masked": int(masked_plants[s]),
        }
        for s in range(K)
    ]
    better = np.isfinite(val) & (val < starts.best)
    starts.best = np.where(better, val, starts.best)
    starts.best_theta = np.where(
        better[:, None], np.asarray(starts.theta, float), starts.best_theta
    )
    _patience(starts, float(np.min(starts.best)), o.min_improvement)
    _step(loop, starts, theta, np.where(finite[:, None], grad, 0.0), finite)
    return entries, spent


def _patience(starts: Starts, best: float, min_improvement: float) -> None:
    if math.isfinite(best) and best < starts.reference * (1 - min_improvement):
        starts.stale, starts.reference = 0, best
    else:
        starts.stale += 1


def _step(loop: StartsLoop, starts: Starts, theta, grad: np.ndarray, finite: np.ndarray) -> None:
    """One optax step per start (vmapped over the starts); a start without a finite gradient
    keeps its iterate and its optimiser state."""
    g = jnp.asarray(grad, loop.dtype)
    # optax multiplies its int32 step count into floats, which strict promotion (the
    # test suite's) refuses; everything of jaxquad's own stays strict
    with jax.numpy_dtype_promotion("standard"):
        updates, state = jax.vmap(loop.optimiser.update)(g, starts.state, theta)
    keep = jnp.asarray(finite)
    starts.state = jax.tree.map(
        lambda new, old: jnp.where(keep.reshape((-1,) + (1,) * (new.ndim - 1)), new, old),
        state,
        starts.state,
    )
    moved = optax.apply_updates(theta, updates)
    starts.theta = jnp.where(keep[:, None], moved, theta)


def _step_line(k: int, entries: list) -> str:
    """The progress line of iteration k: every start's ``val_score``, the best marked."""
    val = [e["val_score"] for e in entries]
    best = int(np.nanargmin(np.where(np.isfinite(val), val, np.inf)))
    listed = "  ".join(f"{'*' if s == best else ''}{v:.5g}" for s, v in enumerate(val))
    return f"step {k:3d}  validation per start: {listed}  (* best: start {best})"


def best_of(starts: Starts) -> tuple[int, float, np.ndarray]:
    """(start, ``val_score``, (G,) log-gains) of the best iterate judged so far."""
    s = int(np.argmin(starts.best))
    return s, float(starts.best[s]), np.asarray(starts.best_theta[s], float)


def timed_iterations(
    loop: StartsLoop, starts: Starts, eps_at, steps: int, at, study=None, progress=None
):
    """Run iterations ``at.next`` .. ``steps - 1`` (or until patience runs out), recording
    each in the :class:`~jaxquad.tuning.study.Position` ``at`` (history, marks, rollouts, wall
    time), saying one line per iteration to ``progress`` and handing ``at`` to ``study``
    after every iteration."""
    t0 = time.time() - at.wall_s
    o = loop.spec.options
    for k in range(at.next, at.next if at.done else steps):
        entries, spent = iterate(loop, starts, k, eps_at(k))
        if progress:
            progress(_step_line(k, entries))
        at.rollouts += spent
        at.history.extend(entries)
        at.next, at.wall_s = k + 1, time.time() - t0
        at.marks.extend([(at.rollouts, at.wall_s)] * len(entries))
        at.done = starts.stale >= o.patience
        if study is not None:
            study.record(at, None)
        if at.done:
            break
    return at
