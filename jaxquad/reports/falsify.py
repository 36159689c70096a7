"""The falsification report (``jaxquad falsify``): ``worst.parquet``, ``summary.md`` comparing
the methods at equal rollouts over their repeated runs (paired run by run:
:func:`jaxquad.paired.paired_ratio` of the mean over the runs of each run's worst J, with its
95 % bootstrap interval over the runs), the replay line of the worst variant and its
trajectory."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pandas as pd

from jaxquad import paired
from jaxquad.physics.param_base import public_name
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.presets import vehicle_lines
from jaxquad.reports.plotting import failure_of, plot_rollout, record_every_for
from jaxquad.reports.simulate_line import simulate_line
from jaxquad.sim.batch import simulate
from jaxquad.sim.convergence import outcomes, position_columns
from jaxquad.store.io import write_parquet


def replay_line(spec, row: pd.Series) -> str:
    """The ``jaxquad simulate`` line that flies the variant of ``row`` again, alone: the
    spec's vehicle, every leaf that differs from it and the settings' flags
    (:func:`~jaxquad.reports.simulate_line.simulate_line`), judged with the report's
    tolerance."""
    values = {k: float(row[public_name(k)]) for k in spec.keys}
    return simulate_line(
        spec.sweep.settings,
        with_values(spec.sweep.base, values),
        spec.sweep.vehicle,
        spec.sweep.report.tolerance,
        seed=spec.sweep.seed,
    )


def replay(spec, row: pd.Series, record: bool = False):
    """Simulate the variant of ``row`` alone (its own run, the spec's settings)."""
    s = spec.sweep.settings
    if record:
        s = dataclasses.replace(s, record_every=record_every_for(s.n_ctrl))
    values = {k: float(row[public_name(k)]) for k in spec.keys}
    return simulate(with_values(spec.sweep.base, values), s, seed=spec.sweep.seed)


def _method_lines(df: pd.DataFrame, report, T: float) -> list[str]:
    """Per method: its rollouts (per run), worst J (over its runs), and how the kept variants
    of its runs ended (:func:`~jaxquad.sim.convergence.outcomes` with the spec's ``[report]``
    tolerances)."""
    position = position_columns(df)
    ends = ["diverged", *(["lost"] if position else []), "converged", "unsettled"]
    lines = [
        "| method | rollouts | worst J | kept | " + " | ".join(ends) + " |",
        "|---|---|---|---|" + "---|" * len(ends),
    ]
    for method, g in df.groupby("method", sort=False):
        counted = outcomes(g, report.tolerance, report.position_tolerance, T)
        lines.append(
            f"| {method} | {int(g['rollouts'].iloc[0])} | {g['J'].max():.6g} | {len(g)} | "
            + " | ".join(str(counted[e]) for e in ends)
            + " |"
        )
    return lines + [
        "",
        "(Rollouts: per run; worst J: over the runs. Counts of the kept variants of every "
        "run: diverged = failed; "
        + ("lost = flew to the end off the path by the position tolerance; " if position else "")
        + f"converged = every |final error| < {report.tolerance:g}"
        + (f" and every final |p_ref - p| < {report.position_tolerance:g} m" if position else "")
        + "; unsettled = the rest.)",
    ]


def _trace_lines(df: pd.DataFrame) -> list[str]:
    """How the gradient ascent went, step by step (mean over its starts)."""
    trace = df.attrs.get("gradient_trace") or []
    if len(trace) < 2:
        return []
    lines = [
        "",
        "Gradient ascent of the first run (repeat 0), mean over the starts (surrogate J: the "
        "smooth law the gradient comes from, at the iterate the step starts from; true J: the "
        "iterate after it):",
        "",
        "| step | surrogate J | true J | worst true J so far | starts without a finite gradient |",
        "|---|---|---|---|---|",
    ]
    for r in trace:
        lines.append(
            f"| {r['step']} | {r['surrogate']:.5g} | {r['true']:.5g} | {r['worst']:.5g} | "
            f"{r.get('nonfinite', 0)} |"
        )
    return lines


def run_worst(df: pd.DataFrame) -> pd.DataFrame:
    """Each run's worst J: one row per run (``repeat``; a table without it, written before
    repeats existed, is one run), one column per method."""
    if "repeat" not in df:
        df = df.assign(repeat=0)
    return df.groupby(["repeat", "method"])["J"].max().unstack("method").sort_index()


def compare_runs(df: pd.DataFrame, candidate: str, reference: str) -> paired.Paired | None:
    """The candidate method's mean over the runs of each run's worst J over the reference's,
    paired run by run (:func:`jaxquad.paired.paired_ratio`, higher is better: a worse case
    found); None unless both ran in every run."""
    worst = run_worst(df)
    if candidate not in worst or reference not in worst:
        return None
    pair = worst[[candidate, reference]].dropna()
    return paired.paired_ratio(
        pair[candidate].to_numpy(),
        pair[reference].to_numpy(),
        paired.mean,
        "mean over runs of the worst J",
        baseline=reference,
        higher_is_better=True,
    )


#: What a verdict of the candidate against the reference says (higher J: a worse case).
_FOUND = {
    "better": "**better: it finds worse cases**",
    "worse": "**worse: it finds milder worst cases**",
    "not distinguishable": "**not distinguishable**",
}


def _runs_text(p: paired.Paired, runs: int, wins: int, a: str, b: str) -> str:
    lo, hi = p.ci95
    interval = (
        f"95 % CI {lo:.4g}-{hi:.4g} over {runs} paired runs" if runs > 1 else "one run: no interval"
    )
    return (
        f"ratio {p.ratio:.4g} ({interval}; {a}'s worst above {b}'s in {wins} of {runs} runs): "
        + _FOUND[p.verdict]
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
    runs, wins = len(worst), int((g > mc).sum())
    lines = [
        f"* gradient vs Monte Carlo worst-of-N at equal rollouts, {runs} run(s) of each (run r "
        "of both from one random stream: the gradient's screen is the first samples of the "
        f"Monte Carlo run's): mean of the runs' worst J {g.mean():.6g} vs {mc.mean():.6g}, "
        + _runs_text(p, runs, wins, "the gradient", "Monte Carlo")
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
            f"{cm.mean():.6g} vs {g.mean():.6g}, "
            + _runs_text(c, runs, int((cm > g).sum()), "CMA-ES", "the gradient")
        )
    return lines


def _climb(trace: list) -> str:
    """What the ascent did, from its trace: the surrogate's J and the worst true J from the
    first to the last step with a finite surrogate J, and (computed) whether it climbed the surrogate but not the true
    law. Empty without a trace."""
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


#: The files :func:`draw_report` writes.
REPORT_FILES = ("summary.md", "worst.png")


def write_report(spec, df: pd.DataFrame, out: str) -> str:
    """``worst.parquet``, ``summary.md`` and ``worst.png`` (the worst variant's trajectory)
    into ``out`` as they are (the study folder's runner is
    :func:`jaxquad.runs.falsify.run_falsify`)."""
    os.makedirs(out, exist_ok=True)
    write_parquet(df, os.path.join(out, "worst.parquet"))
    return draw_report(spec, df, out)


def draw_report(spec, df: pd.DataFrame, out: str) -> str:
    """``summary.md`` and ``worst.png`` of the table ``df`` (as ``worst.parquet``) in ``out``;
    returns the summary's path. A table without a ``repeat`` column is one run."""
    if "repeat" not in df:
        df = df.assign(repeat=0)
    best = df.loc[df["J"].idxmax()]
    again = replay(spec, best, record=True)
    plot_rollout(
        again.trajectory,
        os.path.join(out, "worst.png"),
        f"{spec.name}: worst variant ({best['method']}), J = {best['J']:.4g}",
        failure=failure_of(best),
    )
    lines = [
        f"# Falsification `{spec.name}`",
        "",
        "Generated by `jaxquad falsify`; do not edit by hand.",
        "",
        *_searched_lines(spec),
        "## Worst found, at equal rollouts",
        "",
        *_method_lines(df, spec.sweep.report, spec.sweep.settings.T),
        "",
        *_runs_lines(df),
        "",
        *_verdict(df),
        *_trace_lines(df),
        "",
        *_worst_lines(spec, best, again),
        "## Every kept variant",
        "",
        _md(df[_kept_columns(spec, df)]),
    ]
    path = os.path.join(out, "summary.md")
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return path


def _searched_lines(spec) -> list[str]:
    """The section "What was searched": settings, box, objective, budget and methods."""
    box = ", ".join(
        f"`{public_name(k)}` in [{lo:.4g}, {hi:.4g}]"
        for k, lo, hi in zip(spec.keys, spec.low, spec.high)
    )
    weights = "; ".join(
        f"{ch}: " + ", ".join(f"{w:g} {t}" for t, w in terms.items())
        for ch, terms in spec.weights.items()
    )
    s = spec.sweep.settings
    return [
        "## What was searched",
        "",
        *vehicle_lines(spec.sweep.vehicle),
        f"* controller `{s.controller}`, reference `{s.reference}`, T = {s.T:g} s, dt = "
        f"{s.dt:g} s, dt_ctrl = {s.dt_ctrl:g} s, {'float64' if s.x64 else 'float32'}",
        f"* box: {box}",
        f"* maximised: J = {weights}; a diverged variant scores {spec.diverged_penalty:g} x "
        "(1 + (T - t_fail)/T)",
        f"* budget: {spec.budget} true-law rollouts per method; gradient: a {spec.screen}-sample "
        f"screen, then {spec.starts} starts of projected Adam ascent (learning rate "
        f"{spec.learning_rate:g} in box units, surrogate width eps = {spec.eps:g}; one step of "
        "one start = a gradient rollout + its true-law score); CMA-ES: `cmaes`, popsize "
        f"{max(spec.starts, 4)}",
        f"* runs: {spec.repeats} of every method (`[falsify] repeats`), each with its own "
        "random stream; the methods are compared over the runs",
        "",
    ]


def _worst_lines(spec, best: pd.Series, again) -> list[str]:
    """The section on the worst variant: its replay line and its score replayed alone."""
    return [
        f"## The worst variant ({best['method']})",
        "",
        "```",
        replay_line(spec, best),
        "```",
        "",
        f"Replayed alone it scores J = {float(_replay_score(spec, again)):.6g} (table: "
        f"{best['J']:.6g}); trajectory: `worst.png`.",
        "",
    ]


def _kept_columns(spec, df: pd.DataFrame) -> list[str]:
    """The columns of the table of every kept variant."""
    keys = [public_name(k) for k in spec.keys]
    lost = ["lost", "t_lost"] if position_columns(df) else []
    wanted = ["method", "repeat", "rank", "J", *keys, "outcome", *lost, "t_diverged"]
    return [c for c in wanted if c in df]


def _replay_score(spec, result):
    from jaxquad.studies.falsify import score

    return np.asarray(score(result, spec.weights, spec.diverged_penalty, spec.sweep.settings.T))


def _md(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        out.append(
            "| " + " | ".join(f"{v:.5g}" if isinstance(v, float) else str(v) for v in r) + " |"
        )
    return "\n".join(out)
