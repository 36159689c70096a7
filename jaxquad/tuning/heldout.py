"""The tuned gains on held-out plants, with the true law: :func:`compare` scores the initial
gains, the tuned gains, and random search, CMA-ES and TPE (:mod:`jaxquad.tuning.baselines`)
each with the same and with 10x the tuner's rollouts (with ``[tune] adversary``, also plain
tuning with the mean and with CVaR at the same rollouts: :func:`plain_tuning`), into a
:class:`Comparison` (data) with its plain sentences: :func:`verdict`, :func:`cmaes_target`
(does the tuner reach CMA-ES's held-out objective with at most a third of its rollouts?),
:func:`minmax_verdict`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxquad._xla.precision import float64
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Statistic
from jaxquad.spec.values import public_key
from jaxquad.tuning import baselines as tune_baselines
from jaxquad.tuning.loop import TuneResult, _tune
from jaxquad.tuning.objective import (
    draw_plants,
    evaluate_per_plant,
    initial_log_gains,
    random_search,
    robust_statistic,
    stability_share,
)

#: The baselines beside random search (:mod:`jaxquad.tuning.baselines`): label prefix,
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
        curves: ``{label: {"rollouts": [...], "wall_s": [...], "objective": [...]}}`` of
            every CMA-ES and TPE run: its best training objective (true law) after each
            batch, against its rollouts and wall time so far (the convergence figure).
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
    curves: dict = dataclasses.field(default_factory=dict)


def compare(
    spec: TuneSpec,
    result: TuneResult,
    devices: int | None = None,
    baselines: bool | str = True,
    progress=None,
) -> Comparison:
    """Score the initial gains, ``result``'s gains and random search with the same and with
    10x its rollouts (best on the training plants) on the held-out plants, true law; with
    ``baselines`` (True or ``"all"``; ``"cmaes"``: CMA-ES only; False or ``"none"``: neither),
    also CMA-ES (at 1x, 3x and 10x) and TPE (1x and 10x)
    (:mod:`jaxquad.tuning.baselines`); every batch split over ``devices`` local devices
    (None: all). ``progress``: called with one line per baseline search (None: silent)."""
    with float64(spec.settings.x64):
        return _compare(spec, result, devices, baselines, progress)


def _timed(f, *args, **kwargs):
    t0 = time.time()
    out = f(*args, **kwargs)
    return out, time.time() - t0


@dataclass
class _Sets:
    """The gain sets compared, in ``labels`` order, with their rollouts and wall times."""

    labels: list
    gains: list
    rollouts: list
    wall: list
    curves: dict = dataclasses.field(default_factory=dict)

    def add(self, label: str, gains, rollouts: int, wall: float) -> None:
        self.labels.append(label)
        self.gains.append(gains)
        self.rollouts.append(rollouts)
        self.wall.append(wall)


def _compare(
    spec: TuneSpec, result: TuneResult, devices: int | None, baselines=True, progress=None
) -> Comparison:
    b = spec.sweep.samples
    train = draw_plants(spec, b, spec.sweep.seed)
    heldout = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)
    n_same = max(1, result.rollouts // b)  # candidates for the same rollout budget
    sets, searches_wall = _random_searches(spec, result, train, n_same, devices)
    if baselines not in (False, "none"):
        only = "CMA-ES" if baselines == "cmaes" else None
        _baselines(spec, sets, train, n_same * b, devices, progress, only)
    iterations = [len(result.history)]  # min-max's, then the plain runs'
    if spec.options.adversary is not None:
        iterations += _plain_runs(spec, sets, result.rollouts, devices, progress)
    return _scored(spec, result, sets, heldout, searches_wall, iterations, devices)


def _random_searches(spec: TuneSpec, result: TuneResult, train: dict, n_same: int, devices):
    """The initial gains, the tuned gains and random search with the same and with 10x the
    tuner's rollouts (best on the training plants); returns them and the searches' wall
    time [s]."""
    b = spec.sweep.samples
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
    sets = _Sets(
        labels,
        [table_i, result.gains, rs1, rs10],
        [0, result.rollouts, *budgets],
        [0.0, result.wall_s, rs1_wall, rs10_wall],
    )
    return sets, rs1_wall + rs10_wall


def _baselines(
    spec: TuneSpec, sets: _Sets, train: dict, budget1: int, devices, progress, only=None
):
    """CMA-ES and TPE at multiples of the tuner's budget (:data:`BASELINES`; ``only``: the
    one of that name), into ``sets``."""
    for name, function, runs in BASELINES:
        if only is not None and name != only:
            continue
        search = getattr(tune_baselines, function)
        for times, offset in runs:
            budget = times * budget1
            found, seconds = _timed(
                search, spec, budget, train, seed=spec.sweep.seed + offset, devices=devices
            )
            label = f"{name}, {budget} rollouts"
            if progress:
                progress(f"{label}: training objective {found.objective:.5g}, {seconds:.0f} s")
            sets.add(label, found.gains, found.rollouts, seconds)
            sets.curves[label] = found.curve()


def _plain_runs(spec: TuneSpec, sets: _Sets, budget: int, devices, progress) -> list[int]:
    """Plain tuning with the mean and with CVaR at the min-max run's rollouts, into
    ``sets``; returns their iterations."""
    iterations = []
    for statistic in ("mean", "cvar"):
        plain, plain_wall = _timed(plain_tuning, spec, budget, statistic, devices)
        label = f"{_plain_label(spec, statistic)}, {plain.rollouts} rollouts"
        if progress:
            progress(f"{label}: {len(plain.history)} iterations, {plain_wall:.0f} s")
        sets.add(label, plain.gains, plain.rollouts, plain.wall_s)
        iterations.append(len(plain.history))
    return iterations


def _scored(
    spec: TuneSpec,
    result: TuneResult,
    sets: _Sets,
    heldout: dict,
    searches_wall: float,
    iterations: list,
    devices,
) -> Comparison:
    """Every set on the held-out plants with the true law, as a :class:`Comparison`."""
    labels, rollouts = sets.labels, sets.rollouts
    gains = np.stack(sets.gains)
    per = evaluate_per_plant(spec, gains, heldout, devices=devices)
    o = spec.options
    values = np.array(
        [float(robust_statistic(jnp.asarray(row), o.statistic, o.cvar_level)) for row in per]
    )
    cvar = [float(robust_statistic(jnp.asarray(row), "cvar", o.cvar_level)) for row in per]
    holds = None
    if spec.options.stability_weight > 0:
        holds = stability_share(spec, gains, heldout, devices).tolist()
    cma = [(float(v), r) for lab, v, r in zip(labels, values, rollouts) if lab.startswith("CMA")]
    return Comparison(
        labels=labels,
        gains={
            lab: dict(zip([public_key(k) for k in spec.keys], map(float, g)))
            for lab, g in zip(labels, gains)
        },
        heldout_objective=values.tolist(),
        change_vs_initial=(values / values[0] - 1).tolist(),
        rollouts=rollouts,
        stability_holds=holds,
        random_search_wall_s=searches_wall,
        warnings=verdict(spec, values),
        wall_s=sets.wall,
        target=cmaes_target(float(values[1]), result.rollouts, cma) if cma else "",
        heldout_mean=per.mean(axis=1).tolist(),
        heldout_cvar=cvar,
        heldout_worst=per.max(axis=1).tolist(),
        minmax="" if o.adversary is None else minmax_verdict(spec, per, rollouts, iterations),
        curves=sets.curves,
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
