"""Gain auto-tuning with optax, by differentiating through the rollout.

Gains are optimised in log space (they stay positive) on the robust objective of
:mod:`jaxquad.studies.tune_objective`, over training plants drawn from the spec's Monte Carlo
fields (:mod:`jaxquad.spec.tune` lists every ``[tune]`` key). During optimisation the
law is the smooth surrogate of SPEC 6 with a width eps annealed geometrically from
``eps_start`` to ``eps_end``; every number this module reports (held-out comparison, random
search) comes from the true discontinuous law.

* :func:`tune` runs the optimiser and returns a :class:`TuneResult` (data only).
* :func:`compare` scores the initial gains, the tuned gains, and random search, CMA-ES and
  TPE (:mod:`jaxquad.studies.tune_baselines`) each with the same and with 10x the tuner's
  rollouts on held-out plants: a :class:`Comparison`, whose ``target`` says whether the tuner
  reaches CMA-ES's held-out objective with at most a third of its rollouts
  (:func:`cmaes_target`).
* :func:`run_tuning` (and :func:`tuning`, from a spec file) does both and writes the output
  folder of ``jaxquad tune``: ``gains.toml`` (:func:`write_gains_toml`) here, ``summary.md``
  and ``convergence.png`` by :func:`jaxquad.reports.tuning.write_report`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxquad._xla import compiler
from jaxquad._xla.precision import float64
from jaxquad.control.registry import gain_names
from jaxquad.physics.params import Params, canonical_key, get
from jaxquad.physics.state import CHANNELS
from jaxquad.spec.optimiser import build_optimiser
from jaxquad.spec.tune import TuneSpec, load_tune_spec
from jaxquad.spec.tune_options import Statistic, TuneOptions
from jaxquad.spec.values import public_key
from jaxquad.store.provenance import package_version
from jaxquad.studies import tune_baselines
from jaxquad.studies.tune_objective import (
    draw_plants,
    evaluate,
    evaluate_per_plant,
    initial_log_gains,
    kept,
    make_objective,
    make_per_plant,
    objective_key,
    random_search,
    robust_statistic,
    stability_share,
)


# ----------------------------------------------------------------------------- the tuner
@dataclass
class TuneResult:
    """Outcome of :func:`tune`.

    Attributes:
        keys: canonical dotted keys of the tuned gains (``spec.keys``), G of them.
        gains: (G,) the gains of the iterate with the best true-law objective.
        history: one dict per iteration: step, objective (smooth law), true_objective,
            grad_norm (log-gain units), eps, gains (list of G), step_scale.
        rollouts: rollouts used (gradient and true-law ones, multi-start and adversary
            rounds included).
        wall_s: wall time of the optimisation [s] (compilation included).
        rounds: the adversary's :class:`~jaxquad.studies.minmax.Round` s (min-max tuning;
            empty without ``[tune] adversary``).
    """

    keys: list
    gains: np.ndarray
    history: list
    rollouts: int
    wall_s: float
    rounds: list = dataclasses.field(default_factory=list)


@dataclass
class _Search:
    """The optimiser's state between iterations: the iterate, the best one so far, the
    patience count and, for backtracking, the step that left the best iterate."""

    theta: Any  # (G,) log-gains
    state: Any  # optax state at theta
    best: float = math.inf  # best true-law objective so far
    best_theta: Any = None
    stale: int = 0  # iterations since the last significant improvement
    skipped: int = 0  # steps skipped for a non-finite gradient
    scale: float = 1.0  # step-length factor (backtracking)
    best_state: Any = None  # optax state and gradient at the best iterate (backtracking)
    best_grad: Any = None
    reference: float = math.inf  # the value at the last significant improvement (patience)


def tune(spec: TuneSpec, progress=print, devices: int | None = None) -> TuneResult:
    """Run the optimiser (see the module docstring). Deterministic for a fixed spec seed.

    ``progress``: called with one line of text per event (None: silent). ``devices``: local
    devices the plants of every rollout batch are split over (None: all).

    Each iteration takes one gradient step on the smooth-law objective and evaluates the
    current gains with the TRUE law on the same plants; the result is the iterate with the
    best true-law objective (the smooth law steers, the true law decides). Both rollouts of
    an iteration count towards ``rollouts`` (the random-search budget). With ``[tune]
    adversary``, falsification rounds feed the worst plants found back into the training
    batch (:mod:`jaxquad.studies.minmax`; their rollouts count too).
    """
    with float64(spec.settings.x64):
        return _tune(spec, progress, devices)


def compiled_objectives(spec: TuneSpec, smooth, true, devices: int | None):
    """``(value_and_grad, true_per_plant)``: the jitted smooth-law objective with its
    gradient and the true law's per-plant J (:func:`make_objective`, :func:`make_per_plant`).

    Each is a fresh closure, which jit would compile again (~7 s on 2 cores) every time a
    spec with the same objective is tuned (a notebook's re-run, a reproducibility check,
    plain tuning beside min-max): they are kept by :func:`objective_key`, everything of the
    spec and settings they read."""
    vg = kept(
        ("value_and_grad", objective_key(spec, smooth, devices, statistic=True)),
        lambda: compiler.jit(jax.value_and_grad(make_objective(spec, smooth, devices))),
    )
    per = kept(
        ("per_plant", objective_key(spec, true, devices)),
        lambda: compiler.jit(make_per_plant(spec, true, devices)),
    )
    return vg, per


def _tune(spec: TuneSpec, progress, devices: int | None) -> TuneResult:
    opts = spec.options
    smooth = dataclasses.replace(spec.settings, smooth=opts.gradient.settings_smooth)
    true = dataclasses.replace(spec.settings, smooth=False)
    dtype = jnp.float64 if smooth.x64 else jnp.float32
    value_and_grad, true_per_plant = compiled_objectives(spec, smooth, true, devices)
    game = None
    if opts.adversary is not None:
        from jaxquad.studies.minmax import Game

        game = Game(spec, smooth, true_per_plant, devices, dtype)
    optimiser = build_optimiser(opts)
    t0 = time.time()
    b = spec.sweep.samples
    fixed = draw_plants(spec, b, spec.sweep.seed)
    start, rollouts = _multi_start(spec, fixed, progress, devices)
    theta = jnp.asarray(start, dtype)
    state = optimiser.init(theta)
    search = _Search(theta, state, best_theta=theta, best_state=state)
    history = []
    # With backtracking the true law judges every iterate on the same (fixed) plants, so
    # that accepting or rejecting a step is not decided by the draw of the plants.
    judge = {key: jnp.asarray(v, dtype) for key, v in fixed.items()}
    rows = jnp.arange(b)
    for k in range(opts.steps):
        eps = _eps(opts, k)
        plants = draw_plants(spec, b, spec.sweep.seed + 1000 + k) if opts.resample else fixed
        if game is not None:
            plants = game.batch(plants)
        plants = {key: jnp.asarray(v, dtype) for key, v in plants.items()}
        # (an uncommitted copy: the optimiser's step leaves the iterate on the devices of
        # the batch's split, a sharding the first call did not see, which would compile
        # both functions a second time)
        theta = jnp.asarray(np.asarray(search.theta), dtype)
        value, grad = value_and_grad(theta, plants, jnp.asarray(eps, dtype))
        # (the variant indices given: the adversary's scores of as many starts then reuse
        # this compiled function)
        per = true_per_plant(
            theta, judge if opts.backtrack else plants, jnp.asarray(eps, dtype), rows
        )
        true_value = float(robust_statistic(per, opts.statistic, opts.cvar_level))
        rollouts += 2 * b
        entry, finite = _entry(k, value, true_value, grad, eps, search)
        history.append(entry)
        if progress:
            progress(_step_line(spec, entry))
        improved = _judge(search, true_value, finite, opts)
        if game is not None and game.due(k):
            played = game.round(k, theta, jnp.asarray(eps, dtype), plants, np.asarray(per))
            rollouts += played.rollouts
            entry["adversary"] = {
                "worst_seed": float(played.seed_J.max()),
                "worst_found": float(played.found_J.max()),
                "pool": played.pool,
            }
            if progress:
                progress(game.line(played))
            # the training set changed: the best iterate and patience restart on it
            search.best, search.reference, search.stale = math.inf, math.inf, 0
        if _out_of_patience(search, opts, progress):
            break
        _advance(search, grad, finite, improved, optimiser, opts, progress, k)
    return TuneResult(
        keys=spec.keys,
        gains=np.exp(np.asarray(search.best_theta, float)),
        history=history,
        rollouts=rollouts,
        wall_s=time.time() - t0,
        rounds=[] if game is None else game.rounds,
    )


def _eps(opts: TuneOptions, k: int) -> float:
    """The smooth-law width at iteration k: geometric from eps_start to eps_end."""
    frac = k / max(opts.steps - 1, 1)
    return opts.eps_start * (opts.eps_end / opts.eps_start) ** frac


def _multi_start(spec: TuneSpec, fixed: dict, progress, devices) -> tuple[np.ndarray, int]:
    """The (G,) log-gains the gradient starts from and the rollouts spent choosing them:
    the initial gains, or (``init_candidates`` > 0) the best of that many random candidates
    if it beats them on the training plants ``fixed`` (true law)."""
    start = initial_log_gains(spec)
    n = spec.options.init_candidates
    if not n:
        return start, 0
    # Global first, local next: the candidates and the initial gains compete on the
    # training plants with the true law; the gradient refines the winner.
    g, v = random_search(spec, n, fixed, seed=spec.sweep.seed + 5, devices=devices)
    v0 = float(evaluate(spec, np.exp(start)[None], fixed, devices=devices)[0])
    rollouts = (n + 1) * spec.sweep.samples
    if v < v0:
        start = np.log(g)
    if progress:
        progress(
            f"multi-start: best of {n} candidates {v:.5g} vs initial "
            f"{v0:.5g}: starting from the {'candidate' if v < v0 else 'initial gains'}"
        )
    return start, rollouts


def _entry(k: int, value, true_value: float, grad, eps: float, search: _Search):
    """The history entry of iteration k, and whether its gradient and value are finite."""
    gnorm = float(optax.tree.norm(grad))
    finite = math.isfinite(gnorm) and math.isfinite(float(value))
    entry = {
        "step": k,
        "objective": float(value),
        "true_objective": true_value,
        "grad_norm": gnorm,
        "eps": eps,
        "gains": np.exp(np.asarray(search.theta)).tolist(),
        "step_scale": search.scale,
    }
    return entry, finite


def _step_line(spec: TuneSpec, entry: dict) -> str:
    """The progress line of one iteration."""
    gains = ", ".join(f"{public_key(key)[6:]}={g:.4g}" for key, g in zip(spec.keys, entry["gains"]))
    return (
        f"step {entry['step']:3d}  smooth {entry['objective']:.5g}  "
        f"true {entry['true_objective']:.5g}  |grad| {entry['grad_norm']:.3g}  "
        f"eps {entry['eps']:.3g}  {gains}"
    )


def _judge(search: _Search, true_value: float, finite: bool, opts: TuneOptions) -> bool:
    """Fold the current iterate's true objective into the best and the patience count;
    returns whether it improved on the best."""
    improved = math.isfinite(true_value) and true_value < search.best
    # patience counts steps since the last improvement of min_improvement over the value
    # at the previous such improvement, so many small gains add up
    if math.isfinite(true_value) and true_value < search.reference * (1 - opts.min_improvement):
        search.stale, search.reference = 0, true_value
    else:
        search.stale += 1
    if improved:
        search.best, search.best_theta = true_value, search.theta
        if opts.backtrack and not finite:
            # no usable step from here yet: the next finite gradient anchors the retries
            search.best_state, search.best_grad = search.state, None
    return improved


def _out_of_patience(search: _Search, opts: TuneOptions, progress) -> bool:
    """Whether to stop early: ``patience`` iterations without a significant improvement."""
    if search.stale < opts.patience:
        return False
    if progress:
        progress(
            f"early stop: no true-law improvement of {opts.min_improvement:.0e} "
            f"in {search.stale} steps"
        )
    return True


def _advance(search: _Search, grad, finite, improved, optimiser, opts, progress, k) -> None:
    """Move to the next iterate: retry from the best one shorter (backtracking, not
    improved), stay (non-finite gradient: the step is skipped), or take the optax step."""
    if opts.backtrack and not improved and search.best_grad is not None:
        # Undo: retry the step from the best iterate, shorter.
        search.scale *= opts.backtrack_factor
        search.theta, search.state, grad = search.best_theta, search.best_state, search.best_grad
        if progress:
            progress(
                f"step {k:3d}: true objective not improved, back to the best iterate, "
                f"step scale {search.scale:.3g}"
            )
    elif not finite:  # non-finite guard: skip the step, keep the optimiser state
        search.skipped += 1
        if progress:
            progress(f"step {k:3d}: non-finite gradient, step skipped ({search.skipped} so far)")
        return
    elif opts.backtrack:
        search.best_state, search.best_grad = search.state, grad
        search.scale = min(1.0, search.scale / math.sqrt(opts.backtrack_factor))
    # optax multiplies its int32 step count into floats, which strict promotion (the
    # test suite's) refuses; everything of jaxquad's own stays strict
    with jax.numpy_dtype_promotion("standard"):
        updates, search.state = optimiser.update(grad, search.state, search.theta)
    search.theta = optax.apply_updates(
        search.theta, jax.tree.map(lambda u, s=search.scale: s * u, updates)
    )


# ----------------------------------------------------------------------------- held out
#: The baselines beside random search (:mod:`jaxquad.studies.tune_baselines`): label prefix,
#: search function name, (budget as a multiple of the tuner's, seed offset) per run. CMA-ES
#: also runs at 3x: the budget at which the target (:func:`cmaes_target`) is judged.
BASELINES = (
    ("CMA-ES", "cmaes_search", ((1, 9), (3, 13), (10, 10))),
    ("TPE (optuna)", "tpe_search", ((1, 11), (10, 12))),
)


@dataclass(frozen=True)
class Comparison:
    """Gain sets scored on the held-out plants with the TRUE law (:func:`compare`).

    Attributes (one entry per gain set, in ``labels`` order):
        labels: initial gains, tuned gains, random search (same budget), random search (10x),
            then (with baselines) CMA-ES at the same budget, 3x and 10x, and TPE at the same
            budget and 10x.
        gains: ``{label: {public gain key: value}}``.
        heldout_objective: robust objective on the held-out plants (objective units).
        change_vs_initial: objective / objective of the initial gains - 1 (a fraction;
            negative: lower, i.e. better, than the initial gains: -0.814 is "-81.4 %").
        rollouts: rollouts each set cost (0 for the initial gains).
        stability_holds: share of held-out plants on which (3.4) holds in every tuned channel,
            or None (computed only when ``stability_weight`` > 0).
        random_search_wall_s: wall time of both random searches [s].
        warnings: :func:`verdict`'s statements.
        wall_s: wall time of finding each set [s] (0 for the initial gains; the tuner's
            ``wall_s``; each search's on the training plants, compilation included where it
            compiled a batch shape first; the held-out scoring excluded).
        target: :func:`cmaes_target`'s sentence (empty without the baselines).
        heldout_mean, heldout_cvar, heldout_worst: the mean, the CVaR at ``cvar_level`` and
            the largest per-plant J over the held-out plants (true law), per gain set.
        minmax: with ``[tune] adversary``, :func:`minmax_verdict`'s sentence (the rows
            "plain tuning (mean)" and "plain tuning (CVaR)" then close ``labels``).
    """

    labels: list[str]
    gains: dict[str, dict[str, float]]
    heldout_objective: list[float]
    change_vs_initial: list[float]
    rollouts: list[int]
    stability_holds: list[float] | None
    random_search_wall_s: float
    warnings: list[str]
    wall_s: list[float] = dataclasses.field(default_factory=list)
    target: str = ""
    heldout_mean: list[float] = dataclasses.field(default_factory=list)
    heldout_cvar: list[float] = dataclasses.field(default_factory=list)
    heldout_worst: list[float] = dataclasses.field(default_factory=list)
    minmax: str = ""


def compare(
    spec: TuneSpec,
    result: TuneResult,
    devices: int | None = None,
    baselines: bool = True,
    progress=None,
) -> Comparison:
    """Score the initial gains, ``result``'s gains and random search with the same and with
    10x its rollouts (best on the training plants) on the held-out plants, true law; with
    ``baselines``, also CMA-ES (at 1x, 3x and 10x) and TPE (1x and 10x)
    (:mod:`jaxquad.studies.tune_baselines`); every batch split over ``devices`` local devices
    (None: all). ``progress``: called with one line per baseline search (None: silent)."""
    with float64(spec.settings.x64):
        return _compare(spec, result, devices, baselines, progress)


def _timed(f, *args, **kwargs):
    t0 = time.time()
    out = f(*args, **kwargs)
    return out, time.time() - t0


def _compare(
    spec: TuneSpec, result: TuneResult, devices: int | None, baselines: bool = True, progress=None
) -> Comparison:
    b = spec.sweep.samples
    train = draw_plants(spec, b, spec.sweep.seed)
    heldout = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)
    n_same = max(1, result.rollouts // b)  # candidates for the same rollout budget
    budgets = (n_same * b, 10 * n_same * b)
    (rs1, _), rs1_wall = _timed(
        random_search, spec, n_same, train, seed=spec.sweep.seed + 7, devices=devices
    )
    (rs10, _), rs10_wall = _timed(
        random_search, spec, 10 * n_same, train, seed=spec.sweep.seed + 8, devices=devices
    )
    table_i = np.exp(initial_log_gains(spec))
    labels = [
        "initial (spec/Table I) gains",
        "tuned gains" + (" (min-max)" if spec.options.adversary is not None else ""),
        f"random search, {budgets[0]} rollouts",
        f"random search, {budgets[1]} rollouts",
    ]
    sets = [table_i, result.gains, rs1, rs10]
    rollouts = [0, result.rollouts, *budgets]
    wall = [0.0, result.wall_s, rs1_wall, rs10_wall]
    if baselines:
        for name, function, runs in BASELINES:
            search = getattr(tune_baselines, function)
            for times, offset in runs:
                budget = times * budgets[0]
                found, seconds = _timed(
                    search, spec, budget, train, seed=spec.sweep.seed + offset, devices=devices
                )
                labels.append(f"{name}, {budget} rollouts")
                if progress:
                    progress(
                        f"{labels[-1]}: training objective {found.objective:.5g}, {seconds:.0f} s"
                    )
                sets.append(found.gains)
                rollouts.append(found.rollouts)
                wall.append(seconds)
    iterations = [len(result.history)]  # min-max's, then the plain runs'
    if spec.options.adversary is not None:
        for statistic in ("mean", "cvar"):
            plain, plain_wall = _timed(plain_tuning, spec, result.rollouts, statistic, devices)
            labels.append(f"{_plain_label(spec, statistic)}, {plain.rollouts} rollouts")
            if progress:
                progress(f"{labels[-1]}: {len(plain.history)} iterations, {plain_wall:.0f} s")
            sets.append(plain.gains)
            rollouts.append(plain.rollouts)
            wall.append(plain.wall_s)
            iterations.append(len(plain.history))
    sets = np.stack(sets)
    per = evaluate_per_plant(spec, sets, heldout, devices=devices)
    o = spec.options
    values = np.array(
        [float(robust_statistic(jnp.asarray(row), o.statistic, o.cvar_level)) for row in per]
    )
    cvar = [float(robust_statistic(jnp.asarray(row), "cvar", o.cvar_level)) for row in per]
    holds = None
    if spec.options.stability_weight > 0:
        holds = stability_share(spec, sets, heldout, devices).tolist()
    cma = [(float(v), r) for lab, v, r in zip(labels, values, rollouts) if lab.startswith("CMA")]
    return Comparison(
        labels=labels,
        gains={
            lab: dict(zip([public_key(k) for k in spec.keys], map(float, g)))
            for lab, g in zip(labels, sets)
        },
        heldout_objective=values.tolist(),
        change_vs_initial=(values / values[0] - 1).tolist(),
        rollouts=rollouts,
        stability_holds=holds,
        random_search_wall_s=rs1_wall + rs10_wall,
        warnings=verdict(spec, values),
        wall_s=wall,
        target=cmaes_target(float(values[1]), result.rollouts, cma) if cma else "",
        heldout_mean=per.mean(axis=1).tolist(),
        heldout_cvar=cvar,
        heldout_worst=per.max(axis=1).tolist(),
        minmax="" if o.adversary is None else minmax_verdict(spec, per, rollouts, iterations),
    )


def plain_tuning(spec: TuneSpec, budget: int, statistic: str, devices=None) -> TuneResult:
    """Plain robust tuning (no adversary) of ``spec`` with ``statistic`` (mean or cvar) and as
    many iterations as fit ``budget`` rollouts (2 B an iteration, after the multi-start's);
    it may stop earlier on patience, as any run of the tuner."""
    o = spec.options
    b = spec.sweep.samples
    start = (o.init_candidates + 1) * b if o.init_candidates else 0
    steps = max(1, round((budget - start) / (2 * b)))
    options = dataclasses.replace(o, adversary=None, statistic=Statistic(statistic), steps=steps)
    return _tune(dataclasses.replace(spec, options=options), None, devices)


def _plain_label(spec: TuneSpec, statistic: str) -> str:
    if statistic == "mean":
        return "plain tuning (mean)"
    return f"plain tuning (CVaR {spec.options.cvar_level:g})"


def minmax_verdict(
    spec: TuneSpec, per: np.ndarray, rollouts: list, iterations: tuple[int, int, int]
) -> str:
    """The plain statement of whether min-max tuning helped: the tuned (min-max) gains
    against plain tuning with the mean and with CVaR at the same budget, on the held-out
    plants' mean, CVaR and worst plant.

    Args:
        per: (sets, plants) true-law J of the compared gain sets, the tuned (min-max) gains
            second, the plain runs (mean, CVaR) last; ``rollouts`` in the same order.
        iterations: the tuning iterations of min-max and of the two plain runs (theirs
            include the ones the adversary's rollouts would have paid for).
    """
    level = spec.options.cvar_level
    stats = {
        "mean": lambda row: float(np.mean(row)),
        f"CVaR {level:g}": lambda row: float(robust_statistic(jnp.asarray(row), "cvar", level)),
        "worst plant": lambda row: float(np.max(row)),
    }
    mm, plain = per[1], per[-2:]
    own = "mean" if spec.options.statistic == "mean" else "CVaR"  # min-max's own statistic
    head = (
        f"Min-max ({rollouts[1]} rollouts, {iterations[0]} iterations) against plain tuning "
        f"with the mean ({rollouts[-2]}, {iterations[1]} iterations) and with CVaR "
        f"({rollouts[-1]}, {iterations[2]} iterations), held-out plants, true law: "
    )
    parts, helped, not_helped = [], [], []
    for name, f in stats.items():
        v, a, c = f(mm), f(plain[0]), f(plain[1])
        best, same = min(a, c), a if own == "mean" else c
        parts.append(
            f"{name} {v:.5g} vs {a:.5g} (mean) and {c:.5g} (CVaR): "
            f"{_relative(v, best)} against the better plain run, {_relative(v, same)} "
            f"against plain {own} (min-max's own statistic)"
        )
        (helped if v < best else not_helped).append(f"{name} ({_relative(v, best)})")
    out = head + "; ".join(parts) + ". "
    if helped:
        out += f"Against the better plain run, min-max helped on: {', '.join(helped)}. "
    if not_helped:
        out += f"Against the better plain run, min-max did not help on: {', '.join(not_helped)}."
    return out.strip()


def cmaes_target(tuned: float, tuned_rollouts: int, cmaes: list[tuple[float, int]]) -> str:
    """The sentence answering issue 20's target: does the tuner reach CMA-ES's held-out
    objective with at most a third of CMA-ES's rollouts?

    Args:
        tuned: the tuned gains' held-out objective (lower is better).
        tuned_rollouts: the rollouts the tuner spent.
        cmaes: (held-out objective, rollouts) of each CMA-ES run.

    The target is judged against the CMA-ES run with the fewest rollouts that are still at
    least three times the tuner's (3x when that run exists): met when the tuned gains'
    objective is at most that run's. Shortfalls are relative gaps, tuned / CMA-ES - 1. Every
    other CMA-ES run (e.g. the same budget, 10x) gets a sentence for information.
    """
    finite = [(r, v) for v, r in cmaes if math.isfinite(v)]
    eligible = sorted(e for e in finite if e[0] >= 3 * tuned_rollouts)
    if not eligible:
        out = (
            f"No CMA-ES run had at least three times the tuner's {tuned_rollouts} rollouts: "
            "the target (the tuner reaches CMA-ES's held-out objective with at most a third "
            "of its rollouts) is not assessed."
        )
    else:
        r, v = eligible[0]
        head = (
            f"with {tuned_rollouts} rollouts (1/{r / tuned_rollouts:.3g} of CMA-ES's {r}) the "
            "tuned gains"
        )
        if tuned <= v:
            out = (
                f"Target met: {head} reach CMA-ES's held-out objective: {tuned:.5g} vs "
                f"{v:.5g} ({_relative(tuned, v)} relative to CMA-ES)."
            )
        else:
            out = (
                f"Target not met: {head} fall short of CMA-ES's held-out objective: "
                f"{tuned:.5g} vs {v:.5g}, {_relative(tuned, v)} relative to CMA-ES."
            )
    for r_, v_ in sorted(finite):
        if eligible and (r_, v_) == eligible[0]:
            continue
        word = "better" if tuned < v_ else "worse" if tuned > v_ else "equal"
        out += (
            f" With {r_} rollouts CMA-ES reached {v_:.5g}; the tuned gains "
            f"({tuned_rollouts} rollouts) are {word} ({_relative(tuned, v_)})."
        )
    return out


def _relative(value: float, reference: float) -> str:
    """value / reference - 1 as a signed percentage (lower objectives are better)."""
    if reference == 0:
        return "+inf%" if value > 0 else "+0.0%"
    return f"{(value - reference) / abs(reference):+.1%}"


def verdict(spec: TuneSpec, values: np.ndarray) -> list[str]:
    """What a user must be told about a tuning that did not pay off, with what to change:
    empty when the tuned gains beat both the initial gains and random search at the same
    budget. ``values``: held-out objectives of initial, tuned, random search (same budget)."""
    initial, tuned, random_same = (float(v) for v in values[:3])
    o = spec.options
    hints = []
    if o.gradient.value != "straight-through":
        hints.append('gradient = "straight-through"')
    if not o.backtrack:
        hints.append("backtrack = true")
    if not o.init_candidates:
        hints.append("init_candidates = 32 (multi-start)")
    hints.append("a smaller learning_rate or eps_end")
    advice = "; try " + ", ".join(hints) if hints else ""
    out = []
    if not tuned < initial:
        out.append(
            f"The tuner did not improve on the initial gains on the held-out plants "
            f"({tuned:.5g} vs {initial:.5g}, {tuned / initial - 1:+.1%}){advice}."
        )
    if random_same < tuned:
        out.append(
            f"Random search with the same rollout budget did better than the tuner "
            f"({random_same:.5g} vs {tuned:.5g}){advice if not out else ''}."
        )
    return out


# ----------------------------------------------------------------------------- the folder
def default_out(spec: TuneSpec) -> str:
    """``reports/tuning/<spec name>``."""
    return os.path.join("reports", "tuning", spec.sweep.name)


def write_gains_toml(
    keys: list,
    gains: np.ndarray,
    path: str,
    base: Params | None = None,
    tuned_for: dict | None = None,
    controller: str | None = None,
) -> None:
    """Every gain the controller reads, per channel (tuned values, the rest from ``base``):
    the file ``jaxquad simulate --gains`` and sweep specs' ``gains_file`` read.

    Args:
        keys: canonical dotted keys of the tuned gains (``gains.z.lam``, ...); gains: their
            values, in the same order. path: the file written. base: parameters holding
            every gain not tuned (default :class:`Params`).
        tuned_for: what they were tuned for (controller, reference, spec), written as a
            ``[tuned_for]`` table.
        controller: the controller whose gains are written (its registry ``GAINS``, and
            nothing else: a file that sets gains its controller does not read is refused
            where it is used); default ``tuned_for["controller"]``, else st-equivalent.
    """
    base = Params() if base is None else base
    if controller is None:
        controller = (tuned_for or {}).get("controller", "st-equivalent")
    names = gain_names(controller)
    values = dict(zip(keys, gains))
    read = {canonical_key(f"gains.z.{n}").split(".")[-1] for n in names}
    stray = sorted(k for k in values if k.split(".")[-1] not in read)
    if stray:
        raise ValueError(f"{controller!r} does not read the tuned gains {stray}")
    lines = [
        "# Gains written by `jaxquad tune`; read by `jaxquad simulate --gains FILE` and",
        "# by sweep specs (gains_file = ...).",
        "",
    ]
    if tuned_for:
        lines.append("[tuned_for]")
        lines += [f"{k} = {json.dumps(str(v))}" for k, v in tuned_for.items()]
        lines.append("")
    for ch in CHANNELS:
        lines.append(f"[{ch}]")
        for name in names:
            key = canonical_key(f"gains.{ch}.{name}")
            v = float(values.get(key, get(base, key)))
            lines.append(f"{name} = {'inf' if math.isinf(v) else repr(v)}")
        lines.append("")
    with open(path, "w") as fh:
        fh.write("\n".join(lines))


#: What ``jaxquad tune`` writes besides the report: the gains and the run's data (the
#: optimiser's result and the held-out comparison, from which the report is redrawn).
TUNE_FILES = ("gains.toml", "tuning.json")
#: The report's files (:data:`jaxquad.reports.tuning.REPORT_FILES`).
REPORT_NAMES = ("summary.md", "convergence.png")


def tune_identity(spec: TuneSpec, baselines: bool = True) -> dict:
    """What a tuning folder's run is: the spec's content with its controller, every file it
    reads (the training plants' parameters resolved, gains_file included), the options, the
    objective, the held-out plants and jaxquad's version (the path is not compared)."""
    from jaxquad.store.manifest import digest

    return {
        "spec": spec.sweep.name,
        "spec_path": spec.sweep.path,
        "controller": spec.settings.controller,
        "spec_sha256": digest(
            spec.sweep.digest(),
            repr(spec.options),
            spec.weights,
            spec.heldout_samples,
            spec.heldout_seed,
            bool(baselines),
        ),
        "jaxquad": package_version("jaxquad"),
    }


def _jsonable(x):
    """numpy values as JSON (arrays as lists)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")


def save_tuning(path: str, result: TuneResult, comparison: Comparison) -> None:
    """``tuning.json``: the optimiser's result and the held-out comparison, as data."""
    data = {
        "result": dataclasses.asdict(result),
        "gains_dtype": str(np.asarray(result.gains).dtype),
        "comparison": dataclasses.asdict(comparison),
    }
    with open(path, "w") as fh:
        json.dump(data, fh, default=_jsonable)


def load_tuning(path: str) -> tuple[TuneResult, Comparison]:
    """What :func:`save_tuning` wrote."""
    from jaxquad.studies.minmax import Round

    with open(path) as fh:
        data = json.load(fh)
    r = data["result"]
    rounds = [
        Round(
            **{
                **d,
                "seeds": np.asarray(d["seeds"]),
                "seed_J": np.asarray(d["seed_J"]),
                "found": {k: np.asarray(v) for k, v in d["found"].items()},
                "found_J": np.asarray(d["found_J"]),
            }
        )
        for d in r.pop("rounds")
    ]
    gains = np.asarray(r.pop("gains"), dtype=data["gains_dtype"])
    return TuneResult(**r, gains=gains, rounds=rounds), Comparison(**data["comparison"])


def run_tuning(
    spec: TuneSpec,
    out: str | None = None,
    progress=print,
    devices: int | None = None,
    report: bool = True,
    baselines: bool = True,
    resume: bool = False,
    force: bool = False,
    naming=None,
) -> tuple[TuneResult, Comparison]:
    """Tune, compare on held-out plants with the true law, and write OUT as ``jaxquad tune``
    does: ``gains.toml``, ``tuning.json`` and (``report``) ``summary.md`` and
    ``convergence.png``, under the rules of every study folder (:mod:`jaxquad.store.folder`:
    lock, manifest, no user file touched).

    Args:
        spec: a validated tuning spec (:func:`~jaxquad.spec.tune.load_tune_spec`).
        out: output folder (default ``reports/tuning/<spec name>``), created if missing.
        progress: called with one line per event (None: silent).
        devices: local devices every batch of rollouts is split over (None: all).
        report: also write the summary and the figure (:mod:`jaxquad.reports.tuning`).
        baselines: also run CMA-ES and TPE at the tuner's budget and at 10x
            (:func:`compare`).
        resume: reuse a finished tuning of the same identity (:func:`tune_identity`) whose
            files verify (a missing report is redrawn); anything less is tuned again.
        force: start over in an OUT holding another tuning (only jaxquad's files removed).
        naming: how errors name the folder and flags (:data:`jaxquad.store.folder.CLI`
            from the command line; default the Python arguments).

    Returns:
        The optimiser's :class:`TuneResult` and the held-out :class:`Comparison`.
    """
    from jaxquad.store.folder import StudyFolder
    from jaxquad.store.manifest import PYTHON

    spec.sweep.check_inert()  # before OUT is touched: a key that changes nothing is refused
    out = out or default_out(spec)
    say = progress or (lambda line: None)
    folder = StudyFolder(out, "tune", tune_identity(spec, baselines), naming or PYTHON)
    outputs = [*TUNE_FILES, *(REPORT_NAMES if report else ())]
    try:
        folder.prepare(resume, force, outputs)
        reused = all(name in folder.files for name in TUNE_FILES)
        if reused:
            result, comparison = load_tuning(folder.path("tuning.json"))
            say(f"{out}: a finished tuning of the same spec reused")
        else:
            result = tune(spec, progress=progress, devices=devices)
            tuned_for = {
                "controller": spec.settings.controller,
                "reference": spec.settings.reference,
                "spec": spec.sweep.path,
                "jaxquad": package_version("jaxquad"),
            }
            folder.commit(
                "gains.toml",
                lambda tmp: write_gains_toml(
                    result.keys,
                    result.gains,
                    tmp,
                    spec.sweep.base,
                    tuned_for,
                    controller=spec.settings.controller,
                ),
            )
            comparison = compare(
                spec, result, devices=devices, baselines=baselines, progress=progress
            )
            folder.commit("tuning.json", lambda tmp: save_tuning(tmp, result, comparison))
        if report and not (reused and all(n in folder.files for n in REPORT_NAMES)):
            from jaxquad.reports.tuning import write_report

            with folder.staged() as stage:
                write_report(spec, result, comparison, stage)
        folder.finish()
    finally:
        folder.release()
    return result, comparison


def tuning(path: str, **kwargs) -> tuple[TuneResult, Comparison]:
    """Load the tuning spec at ``path`` and :func:`run_tuning` it (keyword arguments as there)."""
    return run_tuning(load_tune_spec(path), **kwargs)


__all__ = [
    "Comparison",
    "TuneResult",
    "cmaes_target",
    "compare",
    "default_out",
    "minmax_verdict",
    "plain_tuning",
    "run_tuning",
    "tune",
    "tune_identity",
    "tuning",
    "write_gains_toml",
]
