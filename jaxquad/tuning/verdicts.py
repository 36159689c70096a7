"""The plain sentences of a tuning's held-out comparison, each computed from its numbers:
:func:`verdict` (did the tuning pay off?), :func:`cmaes_target` (does the tuner reach
CMA-ES's held-out objective with at most a third of its rollouts?), :func:`wall_time_target`
(is the tuner within 5 % of the best baseline at any budget, and is no faster baseline
better?) and :func:`minmax_verdict` (did min-max tuning help?)."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.objective import robust_statistic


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


#: How close to the best baseline the tuned gains must come (a fraction of its objective).
WITHIN = 0.05


def wall_time_target(tuned: float, tuned_wall: float, baselines: list) -> str:
    """The sentence answering issue 31's target: is the tuned gains' held-out objective
    within :data:`WITHIN` of the best baseline at any budget, and is no baseline that took
    less wall time better?

    Args:
        tuned: the tuned gains' held-out objective (lower is better).
        tuned_wall: the tuner's wall time [s] (every phase, compilation included).
        baselines: (label, held-out objective, wall time [s]) of every search baseline.
    """
    finite = [(lab, v, w) for lab, v, w in baselines if math.isfinite(v)]
    if not finite:
        return "No baseline reached a finite held-out objective: the target is not assessed."
    best = min(finite, key=lambda b: b[1])
    close = math.isfinite(tuned) and tuned <= best[1] * (1 + WITHIN)
    faster = sorted(
        ((lab, v, w) for lab, v, w in finite if w < tuned_wall and v < tuned), key=lambda b: b[2]
    )
    parts = [
        f"the tuned gains ({tuned:.5g} held-out, {tuned_wall:.1f} s) are "
        f"{'within' if close else 'not within'} {WITHIN:.0%} of the best baseline, "
        f"{best[0]} ({best[1]:.5g}, {best[2]:.1f} s; {_relative(tuned, best[1])})"
    ]
    if faster:
        listed = "; ".join(f"{lab} {v:.5g} in {w:.1f} s" for lab, v, w in faster)
        parts.append(f"{len(faster)} baseline(s) that took less wall time are better: {listed}")
    else:
        parts.append("no baseline that took less wall time is better")
    head = "Target met" if close and not faster else "Target not met"
    return f"{head} (equal wall time): " + "; ".join(parts) + "."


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
    if not o.method.gradient_steps:  # a derivative-free search: its budget or the other one
        other = "cmaes" if o.method != "cmaes" else "tpe-cmaes"
        hints = [f"a larger global_rollouts (here {o.global_rollouts})", f'method = "{other}"']
    elif o.gradient.value != "straight-through":
        hints.append('gradient = "straight-through"')
    if o.method == "gradient" and not o.backtrack:
        hints.append("backtrack = true")
    if o.method == "gradient" and not o.init_candidates:
        hints.append("init_candidates = 32 (multi-start)")
    if o.method.gradient_steps:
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
