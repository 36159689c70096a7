"""The plain sentences of a tuning's held-out comparison, each decided by a paired
comparison over the held-out plants (:mod:`jaxquad.tuning.pairs`: the tuned gains against
the other set, a 95 % bootstrap interval of the ratio of the robust statistics and its
verdict ``better``, ``worse`` or ``not distinguishable``): :func:`verdict` (did the tuning
pay off?), :func:`cmaes_target` (does the tuner reach CMA-ES's held-out objective with at
most a third of its rollouts?), :func:`wall_time_target` (is the tuner within 5 % of the
best baseline at any budget, and is no faster baseline better?) and :func:`minmax_verdict`
(did min-max tuning help?). A difference whose interval covers 1 is said to be not
distinguishable, never ranked."""

from __future__ import annotations

import math

import numpy as np

from jaxquad import paired
from jaxquad.paired import Paired
from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.pairs import costs


def minmax_verdict(
    spec: TuneSpec, per: np.ndarray, rollouts: list, iterations: tuple[int, int, int]
) -> str:
    """The plain statement of whether min-max tuning helped: the tuned (min-max) gains
    against plain tuning with the mean and with CVaR at the same budget, on the held-out
    plants' mean, CVaR and worst plant, each a paired comparison (min-max / plain).

    Args:
        per: (sets, plants) true-law J of the compared gain sets, the tuned (min-max) gains
            second, the plain runs (mean, CVaR) last; ``rollouts`` in the same order.
        iterations: the tuning iterations of min-max and of the two plain runs (theirs
            include the ones the adversary's rollouts would have paid for).

    Min-max helped on a statistic when it is ``better`` than the better plain run there
    (paired); ``worse`` or ``not distinguishable`` is "did not help".
    """
    level = spec.options.cvar_level
    stats = {
        "mean": paired.mean,
        f"CVaR {level:g}": paired.cvar(level),
        "worst plant": np.max,
    }
    per = costs(per)
    mm, plain = per[1], per[-2:]
    own = "mean" if spec.options.statistic == "mean" else "CVaR"  # min-max's own statistic
    head = (
        f"Min-max ({rollouts[1]} rollouts, {iterations[0]} iterations) against plain tuning "
        f"with the mean ({rollouts[-2]}, {iterations[1]} iterations) and with CVaR "
        f"({rollouts[-1]}, {iterations[2]} iterations), held-out plants, true law, paired "
        "(ratio min-max / plain): "
    )
    parts, helped, not_helped = [], [], []
    for name, f in stats.items():
        v, a, c = (float(f(row)) for row in (mm, plain[0], plain[1]))
        best = 0 if a <= c else 1
        same = 0 if own == "mean" else 1
        p_best = paired.paired_ratio(mm, plain[best], f, name, baseline="plain")
        part = (
            f"{name} {v:.5g} vs {a:.5g} (mean) and {c:.5g} (CVaR): against the better plain "
            f"run {p_best.text()}"
        )
        if same != best:
            p_same = paired.paired_ratio(mm, plain[same], f, name, baseline="plain")
            part += f"; against plain {own} (min-max's own statistic) {p_same.text()}"
        else:
            part += f" (plain {own}, min-max's own statistic)"
        parts.append(part)
        tag = f"{name} ({p_best.verdict}, ratio {_num(p_best.ratio)})"
        (helped if p_best.verdict == "better" else not_helped).append(tag)
    out = head + "; ".join(parts) + ". "
    if helped:
        out += f"Against the better plain run, min-max helped on: {', '.join(helped)}. "
    if not_helped:
        out += f"Against the better plain run, min-max did not help on: {', '.join(not_helped)}."
    return out.strip()


def _num(x: float) -> str:
    return f"{x:.4g}" if math.isfinite(x) else "inf"


def cmaes_target(tuned: float, tuned_rollouts: int, cmaes: list[tuple[float, int, Paired]]) -> str:
    """The sentence answering issue 20's target: does the tuner reach CMA-ES's held-out
    objective with at most a third of CMA-ES's rollouts?

    Args:
        tuned: the tuned gains' held-out objective (lower is better).
        tuned_rollouts: the rollouts the tuner spent.
        cmaes: (held-out objective, rollouts, paired comparison tuned / that run) of each
            CMA-ES run.

    The target is judged against the CMA-ES run with the fewest rollouts that are still at
    least three times the tuner's (3x when that run exists), by the paired verdict: met
    when the tuned gains are ``better`` or ``not distinguishable`` (they reach its
    objective within what the plants resolve), not met when ``worse``. Every other CMA-ES
    run (e.g. the same budget, 10x) gets a sentence with its paired verdict, for
    information.
    """
    finite = [(r, v, p) for v, r, p in cmaes if math.isfinite(v)]
    eligible = sorted((e for e in finite if e[0] >= 3 * tuned_rollouts), key=lambda e: e[0])
    if not eligible:
        out = (
            f"No CMA-ES run had at least three times the tuner's {tuned_rollouts} rollouts: "
            "the target (the tuner reaches CMA-ES's held-out objective with at most a third "
            "of its rollouts) is not assessed."
        )
    else:
        r, v, p = eligible[0]
        head = (
            f"with {tuned_rollouts} rollouts (1/{r / tuned_rollouts:.3g} of CMA-ES's {r}) the "
            "tuned gains"
        )
        numbers = f"{tuned:.5g} vs {v:.5g}, paired {p.text()}"
        if p.verdict == "better":
            out = f"Target met: {head} beat CMA-ES's held-out objective: {numbers}."
        elif p.verdict == "not distinguishable":
            out = (
                f"Target met: {head} reach CMA-ES's held-out objective (not distinguishable "
                f"from it): {numbers}."
            )
        else:
            out = f"Target not met: {head} fall short of CMA-ES's held-out objective: {numbers}."
    for r_, v_, p_ in sorted(finite, key=lambda e: e[0]):
        if eligible and r_ == eligible[0][0] and p_ is eligible[0][2]:
            continue
        out += (
            f" With {r_} rollouts CMA-ES reached {v_:.5g}; the tuned gains "
            f"({tuned_rollouts} rollouts) against it: {p_.text()}."
        )
    return out


#: How close to the best baseline the tuned gains must come (a fraction of its objective).
WITHIN = 0.05


def wall_time_target(tuned: float, tuned_wall: float, baselines: list) -> str:
    """The sentence answering issue 31's target: are the tuned gains within :data:`WITHIN` of
    the best baseline at any budget, and is no baseline that took less wall time better?

    Args:
        tuned: the tuned gains' held-out objective (lower is better).
        tuned_wall: the tuner's wall time [s] (every phase, compilation included).
        baselines: (label, held-out objective, wall time [s], paired comparison tuned /
            that baseline) of every search baseline.

    Decided by the paired verdicts: the tuned gains are within reach of the best baseline
    (lowest held-out objective) when they are not ``worse`` than it, or worse by at most
    :data:`WITHIN` (ratio <= 1.05); a faster baseline is better when the tuned gains are
    ``worse`` than it (an interval wholly above 1).
    """
    finite = [b for b in baselines if math.isfinite(b[1])]
    if not finite:
        return "No baseline reached a finite held-out objective: the target is not assessed."
    lab, v, w, p = min(finite, key=lambda b: b[1])
    if p.verdict != "worse":
        close, reach = True, "so within reach of it"
        relation = "better than" if p.verdict == "better" else "not distinguishable from"
    else:
        close = p.ratio <= 1 + WITHIN
        relation = "worse than"
        reach = f"{'within' if close else 'not within'} {WITHIN:.0%} of it by the ratio"
    faster = sorted(
        (b for b in finite if b[2] < tuned_wall and b[3].verdict == "worse"), key=lambda b: b[2]
    )
    parts = [
        f"the tuned gains ({tuned:.5g} held-out, {tuned_wall:.1f} s) are {relation} the best "
        f"baseline, {lab} ({v:.5g}, {w:.1f} s): paired {p.text()}, {reach}"
    ]
    if faster:
        listed = "; ".join(f"{b[0]} {b[1]:.5g} in {b[2]:.1f} s ({b[3].text()})" for b in faster)
        parts.append(
            f"{len(faster)} baseline(s) that took less wall time are better (paired): {listed}"
        )
    else:
        parts.append("no baseline that took less wall time is better (paired)")
    head = "Target met" if close and not faster else "Target not met"
    return f"{head} (equal wall time): " + "; ".join(parts) + "."


#: A gradient method's goal: a held-out objective within this factor of sep-CMA-ES's at
#: equal wall time (the default method, given the gradient's own wall time).
GRADIENT_GOAL = 1.25


def gradient_goal(tuned: float, tuned_wall: float, rival: float, pair: Paired) -> str:
    """The sentence on a gradient method's goal: is its held-out objective within
    :data:`GRADIENT_GOAL` of sep-CMA-ES's given the same wall time?

    Args:
        tuned, rival: held-out objectives of the tuned gains and of sep-CMA-ES (equal wall).
        tuned_wall: the tuner's wall time [s] (compilation included), sep-CMA-ES's budget.
        pair: the paired comparison tuned / sep-CMA-ES over the held-out plants.

    Decided by the pair's 95 % interval: met when it lies wholly at or below the goal,
    not met when wholly above, otherwise not decided by these plants."""
    lo, hi = pair.ci95
    if hi <= GRADIENT_GOAL:
        head = "Goal met"
    elif lo > GRADIENT_GOAL:
        head = "Goal not met"
    else:
        head = "Goal not decided by these plants"
    return (
        f"{head} (a gradient method within {GRADIENT_GOAL:g}x of sep-CMA-ES at equal wall "
        f"time): the tuned gains {tuned:.5g} held-out against sep-CMA-ES's {rival:.5g} in the "
        f"same {tuned_wall:.1f} s, paired {pair.text()}."
    )


def verdict(spec: TuneSpec, values: np.ndarray, pairs: tuple[Paired, Paired]) -> list[str]:
    """What a user must be told about a tuning that did not pay off, with what to change:
    empty when the tuned gains are ``better`` (paired) than both the initial gains and
    random search at the same budget. ``values``: held-out objectives of initial, tuned,
    random search (same budget); ``pairs``: the paired comparisons tuned / initial and
    tuned / random search (same budget)."""
    initial, tuned, random_same = (float(v) for v in values[:3])
    p_initial, p_random = pairs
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
    if p_initial.verdict != "better":
        how = "worse than" if p_initial.verdict == "worse" else "not distinguishable from"
        out.append(
            f"The tuner did not improve on the initial gains on the held-out plants: the "
            f"tuned gains are {how} them ({tuned:.5g} vs {initial:.5g}, "
            f"{_relative(tuned, initial)}; paired {p_initial.text()}){advice}."
        )
    if p_random.verdict == "worse":
        out.append(
            f"Random search with the same rollout budget did better than the tuner "
            f"({random_same:.5g} vs {tuned:.5g}; paired {p_random.text()})"
            f"{advice if not out else ''}."
        )
    elif p_random.verdict == "not distinguishable":
        out.append(
            f"The tuned gains are not distinguishable from random search with the same "
            f"rollout budget ({tuned:.5g} vs {random_same:.5g}; paired {p_random.text()})"
            f"{advice if not out else ''}."
        )
    return out


def _relative(value: float, reference: float) -> str:
    """value / reference - 1 as a signed percentage (lower objectives are better)."""
    if reference == 0:
        return "+inf%" if value > 0 else "+0.0%"
    return f"{(value - reference) / abs(reference):+.1%}"
