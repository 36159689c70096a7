"""The falsification report's comparison of methods over their repeated runs: each run's
worst J per method, paired run by run, the verdict by the two-sided exact sign test
(:func:`jaxquad.paired.sign_test`) and the ratio of the means with its bootstrap interval as a
description only (:mod:`jaxquad.reports.falsify` writes the report)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from jaxquad import paired


def run_worst(df: pd.DataFrame) -> pd.DataFrame:
    """Each run's worst J: one row per run (``repeat``; a table without it, written before
    repeats existed, is one run), one column per method."""
    if "repeat" not in df:
        df = df.assign(repeat=0)
    return df.groupby(["repeat", "method"])["J"].max().unstack("method").sort_index()


@dataclasses.dataclass(frozen=True)
class RunComparison:
    """One method against another over their paired runs (:func:`compare_runs`).

    Attributes:
        ratio: the candidate's mean over the runs of each run's worst J over the reference's,
            with its percentile-bootstrap interval over the runs (descriptive only: its own
            verdict is not the comparison's).
        sign: :func:`jaxquad.paired.sign_test` of each run's worst J (higher is better: a
            worse case found), whose verdict is the comparison's.
    """

    ratio: paired.Paired
    sign: dict

    @property
    def verdict(self) -> str:
        """``better`` / ``worse`` / ``not distinguishable``: the sign test's."""
        return self.sign["verdict"]


def compare_runs(df: pd.DataFrame, candidate: str, reference: str) -> RunComparison | None:
    """The candidate method against the reference over the runs both made, paired run by
    run on each run's worst J; None unless both ran.

    The verdict is the two-sided exact sign test (:func:`jaxquad.paired.sign_test`, ties
    dropped: a gradient that never leaves its screen ties Monte Carlo's run exactly, its
    screen being that run's first samples), not the exact Wilcoxon signed-rank test: each
    run's worst J is the largest of a few hundred scores, a skewed extreme whose paired
    differences need not be symmetric about their median (the signed-rank test's assumption;
    the sign test needs only independent runs), and the sign test's count is the "above in k
    of n runs" the summary prints. Both need 6 untied runs to reach 95 % (2/2^6 < 0.05); the
    signed-rank test would have more power from 7 runs on, were the differences symmetric.
    """
    worst = run_worst(df)
    if candidate not in worst or reference not in worst:
        return None
    pair = worst[[candidate, reference]].dropna()
    c, r = pair[candidate].to_numpy(), pair[reference].to_numpy()
    ratio = paired.paired_ratio(
        c, r, paired.mean, "mean over runs of the worst J", reference, higher_is_better=True
    )
    return RunComparison(ratio, paired.sign_test(c, r, higher_is_better=True))


#: The fewest untied runs at which the sign test can reach 95 %.
_NEEDED = paired.sign_test([1.0], [0.0])["needed"]

#: What a verdict of the candidate against the reference says (higher J: a worse case).
_FOUND = {
    "better": "**better: it finds worse cases**",
    "worse": "**worse: it finds milder worst cases**",
    "not distinguishable": "**not distinguishable**",
}


def _runs_text(c: RunComparison, a: str, b: str) -> str:
    """The comparison's sentence: the descriptive ratio, the counts of the runs, the sign
    test's p and verdict, and what it would take to reach one where the runs cannot."""
    p, s = c.ratio, c.sign
    runs = p.plants
    lo, hi = p.ci95
    interval = (
        f"bootstrap 95 % CI {lo:.4g}-{hi:.4g} over {runs} paired runs, descriptive only"
        if runs > 1
        else "one run: no interval"
    )
    ties = f", equal in {s['ties']}" if s["ties"] else ""
    n = s["untied"]
    test = f"{s['test']} over the {n} run(s) that differ: p = {s['p']:.3g}"
    if n < s["needed"]:
        more = f"raise `[falsify] repeats` to {runs - n + s['needed']} or more"
        if n == 0:
            test += f"; no run differs: nothing to test; {more}"
        else:
            who = f"{n} runs" if not s["ties"] else f"{n} untied runs of {runs}"
            test += (
                f"; {who}: no exact paired test (sign or signed-rank) over {n} runs can reach "
                f"95 %, its smallest two-sided p being 2/2^{n} = {2.0 / 2**n:.3g}; {more}"
            )
    return (
        f"ratio {p.ratio:.4g} ({interval}; {a}'s worst above {b}'s in {s['better']} of "
        f"{runs} runs{ties}); {test}: " + _FOUND[c.verdict]
    )


def _runs_lines(df: pd.DataFrame) -> list[str]:
    """Each run's worst J per method (the runs the verdicts compare), with their median."""
    worst = run_worst(df)
    lines = [
        "| method | runs | each run's worst J | median |",
        "|---|---|---|---|",
    ]
    for method in dict.fromkeys(df["method"]):
        runs = worst[method].dropna()
        each = ", ".join(f"{v:.5g}" for v in runs)
        lines.append(f"| {method} | {len(runs)} | {each} | {runs.median():.6g} |")
    return lines


def _verdict(df: pd.DataFrame) -> list[str]:
    p = compare_runs(df, "gradient", "montecarlo")
    if p is None:
        return []
    worst = run_worst(df)
    g, mc = worst["gradient"], worst["montecarlo"]
    runs = len(worst)
    lines = [
        f"* gradient vs Monte Carlo worst-of-N at equal rollouts, {runs} run(s) of each (run r "
        "of both from one random stream: the gradient's screen is the first samples of the "
        f"Monte Carlo run's): mean of the runs' worst J {g.mean():.6g} vs {mc.mean():.6g}, "
        + _runs_text(p, "the gradient", "Monte Carlo")
    ]
    climb = _climb(df.attrs.get("gradient_trace") or [])
    if climb:
        lines.append(climb)
    trace = df.attrs.get("gradient_trace") or []
    steps = [r for r in trace if r["step"] > 0]
    if steps and all(r.get("nonfinite", 0) > 0 for r in steps):
        lines.append(
            f"* the surrogate's gradient was not finite for {max(r['nonfinite'] for r in steps)} "
            "of the starts at every step (those starts held still): through this loop the "
            "gradient method has nothing to follow; the derivative-free methods do"
        )
    c = compare_runs(df, "cmaes", "gradient")
    if c is not None:
        cm = worst["cmaes"]
        lines.append(
            f"* CMA-ES against the gradient at the same budget: mean of the runs' worst J "
            f"{cm.mean():.6g} vs {g.mean():.6g}, " + _runs_text(c, "CMA-ES", "the gradient")
        )
    return lines


def _climb(trace: list) -> str:
    """What the ascent did, from its trace: the surrogate's J and the worst true J from the
    first to the last step with a finite surrogate J, and (computed) whether it climbed the
    surrogate but not the true law. Empty without a trace."""
    steps = [r for r in trace if np.isfinite(r["surrogate"])]  # step 0 has no surrogate J
    if len(steps) < 2:
        return ""
    first, last = steps[0], steps[-1]
    s0, s1, w0, w1 = first["surrogate"], last["surrogate"], first["worst"], last["worst"]
    line = (
        f"* the first run's (repeat 0) ascent (mean over its starts) took the surrogate J "
        f"from {s0:.5g} to {s1:.5g} "
        f"and the worst true J from {w0:.5g} to {w1:.5g}"
    )
    if s1 > s0 and not w1 > w0:
        line += ": it climbed the smooth law's objective, not the true law's"
    return line
