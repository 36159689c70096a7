"""The falsification report (``jaxquad falsify``): ``worst.parquet``, ``summary.md`` comparing
the methods at equal rollouts over their repeated runs, the replay line of the worst variant
and its trajectory.

Two methods are compared run by run (run r of one against run r of the other) on each run's
worst J. The verdict is the two-sided exact sign test of those pairs
(:func:`jaxquad.paired.sign_test`, :func:`compare_runs` says why that test); the ratio of the
means over the runs, with its percentile-bootstrap interval
(:func:`jaxquad.paired.paired_ratio`), is printed as a description of the size of the
difference only: at the handful of runs a falsification makes, the bootstrap interval is too
narrow and its verdict is not used.

Where the worst variant replayed alone does not score the table's J, the summary measures
why: the flight is flown again with its box values moved by one unit in the last place
(:func:`jaxquad.studies.falsify.nudged_scores`) and the spread of those J is printed beside
the two."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pandas as pd

from jaxquad.physics.param_base import public_name
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.presets import vehicle_lines
from jaxquad.reports.falsify_runs import (  # noqa: F401 (the verdicts, re-exported)
    _NEEDED,
    RunComparison,
    _runs_lines,
    _verdict,
    compare_runs,
    run_worst,
)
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
    alone = float(_replay_score(spec, again))
    title = f"{spec.name}: worst variant ({best['method']}), J = {best['J']:.4g}"
    if not _agrees(alone, float(best["J"])):  # the figure is the replay's flight
        title += f" (this flight, alone: {alone:.4g})"
    plot_rollout(again.trajectory, os.path.join(out, "worst.png"), title, failure=failure_of(best))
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
        *_worst_lines(spec, best, alone),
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
        "random stream; the methods are compared over the runs, run r of one against run r "
        "of the other, by the two-sided exact sign test of each run's worst J (ties dropped; "
        f"a verdict where p < 0.05, which needs {_NEEDED} or more runs that differ)",
        "",
    ]


#: Relative difference of the replay's J from the table's within which the two agree (a
#: smooth flight's batch and single programs agree to ~1e-12, docs/conventions.md).
REPLAY_RTOL = 1e-6
#: Flights of the worst variant, each box value moved by one ulp, that measure a disagreement.
NUDGES = 8


def _agrees(alone: float, table: float) -> bool:
    return abs(alone - table) <= REPLAY_RTOL * max(abs(table), abs(alone))


def _worst_lines(spec, best: pd.Series, alone: float) -> list[str]:
    """The section on the worst variant: its replay line, its score replayed alone and,
    where that is not the table's, the spread of its J under 1-ulp moves of its box values
    (:func:`replay_note`)."""
    table = float(best["J"])
    lines = [
        f"## The worst variant ({best['method']})",
        "",
        "```",
        replay_line(spec, best),
        "```",
        "",
        f"Replayed alone it scores J = {alone:.6g} (table: {table:.6g}); trajectory: `worst.png`.",
        "",
    ]
    if _agrees(alone, table):
        return lines
    from jaxquad.studies.falsify import nudged_scores

    nudged = nudged_scores(spec, {k: float(best[public_name(k)]) for k in spec.keys}, NUDGES)
    return lines + [replay_note(table, alone, nudged), ""]


def replay_note(table: float, alone: float, nudged) -> str:
    """Why the replay's J (``alone``) is not the table's (``table``), from ``nudged``: the J
    of flights of the same variant in one batch, each box value moved by one ulp
    (:func:`jaxquad.studies.falsify.nudged_scores`)."""
    nudged = np.asarray(nudged, float)
    lo, med, hi = float(nudged.min()), float(np.median(nudged)), float(nudged.max())
    k = len(nudged)
    text = (
        f"The table's rows are flown in a batch and the line alone: two compiled programs "
        f'whose results differ in the last bit (docs/conventions.md, "Batch equals loop"). '
        f"{k} flights of this variant in one batch, each box value moved by one unit in the "
        f"last place, score J = {lo:.6g} to {hi:.6g} (median {med:.6g})"
    )
    if hi - lo <= REPLAY_RTOL * max(abs(hi), abs(lo)):
        return text + (
            f": they agree to {REPLAY_RTOL:g}, so rounding does not move this flight's J and "
            "the replay's difference from the table is not explained here"
        )
    where = (
        "above every one of them"
        if table > hi
        else "below every one of them"
        if table < lo
        else "within them"
    )
    inside = "within" if lo <= alone <= hi else "outside"
    return text + (
        f": this flight amplifies a 1-ulp difference into {(hi - lo) / max(abs(hi), abs(lo)):.2g} "
        f"of J (the spread over the largest), so its J is not known to the table's digits: "
        f"rounding alone moves it across at least that spread. The table's "
        f"{table:.6g} lies {where}, the replay's {alone:.6g} {inside}"
        + ("; a search that keeps the largest J keeps the luckiest rounding" if table > hi else "")
        + "."
    )


def _kept_columns(spec, df: pd.DataFrame) -> list[str]:
    """The columns of the table of every kept variant."""
    keys = [public_name(k) for k in spec.keys]
    lost = ["lost", "t_lost"] if position_columns(df) else []
    wanted = ["method", "repeat", "rank", "J", *keys, "outcome", *lost, "t_diverged"]
    return [c for c in wanted if c in df]


def _replay_score(spec, result):
    """J of a replayed result, in the run's precision (as the table's)."""
    from jaxquad._xla.precision import float64
    from jaxquad.studies.falsify import score

    s = spec.sweep.settings
    with float64(s.x64):
        return np.asarray(score(result, spec.weights, spec.diverged_penalty, s.T))


def _md(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        out.append(
            "| " + " | ".join(f"{v:.5g}" if isinstance(v, float) else str(v) for v in r) + " |"
        )
    return "\n".join(out)
