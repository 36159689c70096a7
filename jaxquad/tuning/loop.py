"""Gain auto-tuning with optax, by differentiating through the rollout: the optimiser loop.

Gains are optimised in log space (they stay positive) on the robust objective of
:mod:`jaxquad.tuning.objective`, over training plants drawn from the spec's Monte Carlo
fields (:mod:`jaxquad.spec.tune` lists every ``[tune]`` key). During optimisation the law is
the smooth surrogate of SPEC 6 with a width eps annealed geometrically from ``eps_start`` to
``eps_end``; every iterate is judged with the true discontinuous law. :func:`tune` returns a
:class:`TuneResult` (data only); :mod:`jaxquad.tuning.heldout` scores it on held-out plants.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np
import optax

from jaxquad import portable
from jaxquad._xla import compiler
from jaxquad._xla.kept import kept
from jaxquad._xla.precision import float64
from jaxquad.spec.optimiser import build_optimiser
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Gradient, Method, TuneOptions
from jaxquad.spec.values import public_key
from jaxquad.tuning import masked
from jaxquad.tuning.objective import (
    draw_plants,
    evaluate,
    initial_log_gains,
    make_per_plant,
    objective_key,
    random_search,
    robust_statistic,
)
from jaxquad.tuning.result import TuneResult, eps_at
from jaxquad.tuning.search_state import Search, advance, judge, out_of_patience
from jaxquad.tuning.study import Position
from jaxquad.tuning.validation import Validation


def tune(
    spec: TuneSpec,
    progress=print,
    devices: int | None = None,
    steps: int | None = None,
    plants: int | None = None,
    study=None,
    seed_shift: int = 0,
) -> TuneResult:
    """Run the optimiser (see the module docstring). Deterministic for a fixed spec seed.

    ``progress``: called with one line of text per event (None: silent). ``devices``: local
    devices the plants of every rollout batch are split over (None: all). ``steps``,
    ``plants``: iterations and training plants per step in place of the spec's ``[tune]
    steps`` and ``[montecarlo] samples`` (:mod:`jaxquad.spec.tune_run`). ``study``: an
    object with ``restore(templates, make_search, game)`` (the
    :class:`~jaxquad.tuning.study.Position` an interrupted run saved, or None) and
    ``record(position, game)`` (called after every iteration): a resumable tuning
    (:mod:`jaxquad.runs.tune` writes it into the study folder). ``seed_shift``: added to
    the seed of every random draw of the search (a multi-start's candidates, a global
    search's), not to the plants': another seed of the same method (``jaxquad tune
    --seeds``; 0: the spec's run).

    Each iteration takes one gradient step on the smooth-law objective (plants that
    diverged or whose gradient is not finite masked: :mod:`jaxquad.tuning.masked`),
    evaluates the current gains with the TRUE law on the same plants (``true_score``) and on
    the fixed validation plants (``val_score``, :mod:`jaxquad.tuning.validation`); the
    result is the iterate of least ``val_score``, and patience counts on it (the smooth law
    steers, the true law on plants nobody trains on decides). Every rollout of an
    iteration counts towards ``rollouts`` (the random-search budget). With ``[tune]
    adversary``, falsification rounds feed the worst plants found back into the training
    batch (:mod:`jaxquad.tuning.adversary`; their rollouts count too).
    """
    if steps is not None or plants is not None:
        from jaxquad.spec.tune_run import apply_flags, run_flags

        spec = apply_flags(spec, run_flags(spec, steps, plants))
    with float64(spec.settings.x64):
        if spec.options.method is not Method.GRADIENT:
            from jaxquad.tuning.methods import run_method

            return run_method(spec, progress, devices, study, seed_shift)
        return _tune(spec, progress, devices, study, seed_shift)


def compiled_objectives(spec: TuneSpec, smooth, true, devices: int | None):
    """``(value_and_grad, true_per_plant)``: the jitted smooth-law objective with its
    gradient and the plants it masked (:func:`jaxquad.tuning.masked.single_start`) and the
    true law's per-plant J (:func:`make_per_plant`).

    Each is a fresh closure, which jit would compile again (~7 s on 2 cores) every time a
    spec with the same objective is tuned (a notebook's re-run, a reproducibility check,
    plain tuning beside min-max): they are kept by :func:`objective_key`, everything of the
    spec and settings they read."""
    vg = kept(
        ("masked_value_and_grad", objective_key(spec, smooth, devices, statistic=True)),
        lambda: compiler.jit(masked.single_start(spec, smooth, devices)),
    )
    per = kept(
        ("per_plant", objective_key(spec, true, devices)),
        lambda: compiler.jit(make_per_plant(spec, true, devices)),
    )
    return vg, per


@dataclass
class _Loop:
    """What every iteration of one tuning uses: the compiled objectives, the adversary (or
    None), the optimiser, the dtype, the fixed training plants (on the devices: the plants
    the true law judges every iterate on with backtracking) and their row indices."""

    spec: TuneSpec
    value_and_grad: Any
    true_per_plant: Any
    game: Any
    optimiser: Any
    dtype: Any
    fixed: dict
    judge: dict
    rows: Any
    progress: Any
    validation: Any = None  # jaxquad.tuning.validation.Validation


def _tune(
    spec: TuneSpec, progress, devices: int | None, study=None, seed_shift: int = 0
) -> TuneResult:
    opts = spec.options
    loop = _prepare(spec, progress, devices)
    t0 = time.time()
    fixed = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
    # With backtracking the true law scores every iterate on the same (fixed) training
    # plants (``true_score``); the steps are accepted on the validation plants.
    loop.fixed = fixed
    loop.judge = {key: jnp.asarray(v, loop.dtype) for key, v in fixed.items()}
    at = _restored(loop, study) or _started(loop, fixed, devices, seed_shift)
    t0 -= at.wall_s  # a resumed run's wall time counts its earlier sessions'
    search = at.search
    for k in range(at.next, at.next if at.done else opts.steps):
        grad, finite, improved, spent = _iteration(loop, k, search, at.history)
        at.rollouts += spent
        at.done = out_of_patience(search, opts, progress)
        if not at.done:
            advance(search, grad, finite, improved, loop.optimiser, opts, progress, k)
        at.next, at.wall_s = k + 1, time.time() - t0
        at.marks.append((at.rollouts, at.wall_s))
        if study is not None:
            study.record(at, loop.game)
        if at.done:
            break
    return TuneResult(
        keys=spec.keys,
        gains=portable.exp(np.asarray(search.best_theta, float)),
        history=at.history,
        rollouts=at.rollouts,
        wall_s=time.time() - t0,
        rounds=[] if loop.game is None else loop.game.rounds,
        marks=[list(m) for m in at.marks],
    )


def _started(loop: _Loop, fixed: dict, devices, seed_shift: int = 0) -> Position:
    """A fresh run's position: the multi-start's (or the initial) gains, no iteration."""
    start, rollouts = _multi_start(loop.spec, fixed, loop.progress, devices, seed_shift)
    theta = jnp.asarray(start, loop.dtype)
    state = loop.optimiser.init(theta)
    return Position(Search(theta, state, best_theta=theta, best_state=state), rollouts, [])


def _restored(loop: _Loop, study) -> Position | None:
    """The position an interrupted run of the same identity saved (None: none)."""
    if study is None:
        return None
    theta = jnp.asarray(initial_log_gains(loop.spec), loop.dtype)
    state = loop.optimiser.init(theta)
    templates = {"theta": theta, "best_theta": theta, "best_grad": theta}
    templates.update(state=state, best_state=state)
    at = study.restore(templates, Search, loop.game)
    if at is not None and loop.progress:
        loop.progress(f"resumed after iteration {at.next - 1} of {loop.spec.options.steps}")
    return at


def _prepare(spec: TuneSpec, progress, devices: int | None) -> _Loop:
    """The compiled objectives (smooth law for the gradient, true law for the judgement),
    the adversary with ``[tune] adversary`` and the optimiser (the plants follow)."""
    opts = spec.options
    smooth = dataclasses.replace(spec.settings, smooth=opts.gradient.settings_smooth)
    true = dataclasses.replace(spec.settings, smooth=False)
    dtype = jnp.float64 if smooth.x64 else jnp.float32
    value_and_grad, true_per_plant = compiled_objectives(spec, smooth, true, devices)
    game = None
    if opts.adversary is not None:
        from jaxquad.tuning.adversary import Game

        game = Game(spec, smooth, true_per_plant, devices, dtype)
    optimiser = build_optimiser(opts)
    rows = jnp.arange(spec.sweep.samples)
    return _Loop(
        spec,
        value_and_grad,
        true_per_plant,
        game,
        optimiser,
        dtype,
        {},
        {},
        rows,
        progress,
        Validation(spec, devices),
    )


def _iteration(loop: _Loop, k: int, search: Search, history: list):
    """Iteration k: the smooth-law gradient and the true-law objective at the iterate, its
    history entry, the best and patience updated, and the adversary's round when due;
    returns (gradient, whether it is finite, whether the iterate improved, rollouts spent)."""
    spec, opts, dtype, progress = loop.spec, loop.spec.options, loop.dtype, loop.progress
    b = spec.sweep.samples
    eps = eps_at(opts, k)
    plants = draw_plants(spec, b, spec.sweep.seed + 1000 + k) if opts.resample else loop.fixed
    if loop.game is not None:
        plants = loop.game.batch(plants)
    plants = {key: jnp.asarray(v, dtype) for key, v in plants.items()}
    # (an uncommitted copy: the optimiser's step leaves the iterate on the devices of
    # the batch's split, a sharding the first call did not see, which would compile
    # both functions a second time)
    theta = jnp.asarray(np.asarray(search.theta), dtype)
    value, grad, masked = loop.value_and_grad(theta, plants, jnp.asarray(eps, dtype))
    spent = b + opts.validation_plants
    if _value_is_true_score(opts, loop.game):
        per, true_value = None, float(value)
    else:
        # (the variant indices given: the adversary's scores of as many starts then reuse
        # this compiled function)
        per = loop.true_per_plant(
            theta, loop.judge if opts.backtrack else plants, jnp.asarray(eps, dtype), loop.rows
        )
        true_value = float(robust_statistic(per, opts.statistic, opts.cvar_level))
        spent += b
    val = float(loop.validation.score(portable.exp(np.asarray(theta, float)))[0])
    entry, finite = _entry(k, value, true_value, grad, eps, search)
    entry.update(val_score=val, masked=int(masked))
    history.append(entry)
    if progress:
        progress(_step_line(spec, entry))
    improved = judge(search, val, finite, opts)
    if loop.game is not None and loop.game.due(k):
        spent += _round(loop, k, theta, eps, plants, per, entry, search)
    return grad, finite, improved, spent


def iteration_rollouts(opts: TuneOptions, plants: int) -> int:
    """Rollouts of one iteration without an adversary's round: the gradient's ``plants``,
    the true score's (unless the gradient's forward pass is it) and the validation's."""
    true = 0 if _value_is_true_score(opts, None) else plants
    return plants + true + opts.validation_plants


def _value_is_true_score(opts: TuneOptions, game) -> bool:
    """Whether the gradient's own forward pass is the true law on the plants the true
    score is taken on: straight-through (the true law forward) on fixed training plants,
    and no adversary (whose rounds read every plant's J). Then no second rollout is spent
    on the score."""
    return opts.gradient is Gradient.STRAIGHT_THROUGH and not opts.resample and game is None


def _round(loop: _Loop, k: int, theta, eps: float, plants: dict, per, entry, search) -> int:
    """The adversary's falsification round after iteration k (recorded in its history
    entry); the training set changes, so patience restarts (the best iterate stands: it is
    chosen on the fixed validation plants). Returns the round's rollouts."""
    game = loop.game
    played = game.round(k, theta, jnp.asarray(eps, loop.dtype), plants, np.asarray(per))
    entry["adversary"] = {
        "worst_seed": float(played.seed_J.max()),
        "worst_found": float(played.found_J.max()),
        "pool": played.pool,
    }
    if loop.progress:
        loop.progress(game.line(played))
    # the training set changed: patience restarts
    search.reference, search.stale = math.inf, 0
    return played.rollouts


def _multi_start(
    spec: TuneSpec, fixed: dict, progress, devices, seed_shift: int = 0
) -> tuple[np.ndarray, int]:
    """The (G,) log-gains the gradient starts from and the rollouts spent choosing them:
    the initial gains, or (``init_candidates`` > 0) the best of that many random candidates
    if it beats them on the training plants ``fixed`` (true law)."""
    start = initial_log_gains(spec)
    n = spec.options.init_candidates
    if not n:
        return start, 0
    # Global first, local next: the candidates and the initial gains compete on the
    # training plants with the true law; the gradient refines the winner.
    g, v = random_search(spec, n, fixed, seed=spec.sweep.seed + 5 + seed_shift, devices=devices)
    v0 = float(evaluate(spec, portable.exp(start)[None], fixed, devices=devices)[0])
    rollouts = (n + 1) * spec.sweep.samples
    if v < v0:
        start = portable.log(g)
    if progress:
        progress(
            f"multi-start: best of {n} candidates {v:.5g} vs initial "
            f"{v0:.5g}: starting from the {'candidate' if v < v0 else 'initial gains'}"
        )
    return start, rollouts


def _entry(k: int, value, true_value: float, grad, eps: float, search: Search):
    """The history entry of iteration k, and whether its gradient and value are finite."""
    gnorm = float(optax.tree.norm(grad))
    finite = math.isfinite(gnorm) and math.isfinite(float(value))
    entry = {
        "step": k,
        "objective": float(value),
        "true_objective": true_value,
        "grad_norm": gnorm,
        "eps": eps,
        "gains": portable.exp(np.asarray(search.theta)).tolist(),
        "step_scale": search.scale,
    }
    return entry, finite


def _step_line(spec: TuneSpec, entry: dict) -> str:
    """The progress line of one iteration."""
    gains = ", ".join(f"{public_key(key)[6:]}={g:.4g}" for key, g in zip(spec.keys, entry["gains"]))
    return (
        f"step {entry['step']:3d}  smooth {entry['objective']:.5g}  "
        f"true {entry['true_objective']:.5g}  val {entry['val_score']:.5g}  "
        f"|grad| {entry['grad_norm']:.3g}  masked {entry['masked']}  "
        f"eps {entry['eps']:.3g}  {gains}"
    )
