"""Many gradient starts tuned at once: K gain sets x P plants in one batch per step.

Every start is its own tuning (its own iterate and optax state), but all of them share one
compiled program: each iteration rolls the K starts out on the same P training plants as K*P
rows of one batch (start-major), takes the gradient of every start's robust objective, and
moves each start with its own optimiser state (optax's update, vmapped over the starts).
Every iterate is scored with the TRUE law on the fixed training plants (``true_score``); the
loop (:mod:`jaxquad.tuning.loop`) scores it on the fixed validation plants (``val_score``)
and chooses the (start, iteration) of least ``val_score``. With ``[tune] gradient =
"straight-through"`` and ``resample = false`` the gradient's own forward pass is the true
law on those plants, so no second rollout is spent judging.

Where the starts come from is the search's (:mod:`jaxquad.tuning.search.multistart`): a
quasi-random screen of the box (``multistart``) or the best distinct candidates of a CMA-ES
run (``cmaes-gradient``: :mod:`jaxquad.tuning.search.cmaes_gradient`). The gradient is
reverse mode (checkpointed scan) or forward-mode sensitivities
(:func:`jaxquad.tuning.masked.forward_rows`, one tangent per gain); which is faster at the
tuner's batch is measured in ``benchmarks/tuner_cost.py`` (benchmarks/README.md, note 35).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxquad._xla import compiler
from jaxquad._xla.kept import kept
from jaxquad.spec.optimiser import build_optimiser
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Gradient
from jaxquad.tuning import masked
from jaxquad.tuning.objective import draw_plants, make_per_row, objective_key, robust_statistic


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
    single-start search's :func:`~jaxquad.tuning.search.gradient.compiled_objectives`):
    the K starts' smooth-law objectives, gradients and plants masked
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
    """The K starts between iterations.

    Attributes:
        theta: (K, G) log-gains of the current iterates.
        state: the optax state of every start (leaves with a leading K axis).
    """

    theta: Any
    state: Any


def initial_starts(optimiser, theta: np.ndarray, dtype) -> Starts:
    """:class:`Starts` at the (K, G) log-gains ``theta``."""
    th = jnp.asarray(theta, dtype)
    return Starts(th, jax.vmap(optimiser.init)(th))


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
    validation: Any = None  # unused by the step: the loop scores the validation plants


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
    return StartsLoop(spec, vg, per, build_optimiser(o), dtype, judge, reuse)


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
