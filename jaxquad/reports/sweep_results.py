"""The result sections of a sweep's ``summary.md``: how the flights ended (outcome,
certificate, lost, converged, tilt-limited), the best and worst variants with the index
statistics, and condition (3.4) against the outcome."""

from __future__ import annotations

import pandas as pd

from jaxquad.physics.state import CHANNELS
from jaxquad.reports.markdown import md_table
from jaxquad.reports.sweep_edges import edge_lines
from jaxquad.reports.sweep_outcome import headline_lines, with_outcomes
from jaxquad.reports.sweep_stats import outcome_lines, worst_variants
from jaxquad.sim.convergence import outcomes
from jaxquad.spec.sweep import SweepSpec
from jaxquad.spec.values import public_key


def outcome_section(df: pd.DataFrame, spec: SweepSpec) -> list[str]:
    """ "Outcome": the share not converged, by outcome, with what the sample allows
    (:func:`jaxquad.reports.sweep_outcome.headline_lines`: an interval and certificate over
    draws, per cell over a grid crossed with Monte Carlo, none over a grid), then
    :func:`outcome_lines` (lost, converged, unsettled, tilt-limited)."""
    report = spec.report
    counted = outcomes(df, report.tolerance, report.position_tolerance, spec.settings.T)
    return (
        ["", "## Outcome", ""]
        + headline_lines(df, spec)
        + outcome_lines(counted, report.tolerance, report.position_tolerance)
        + [""]
    )


def variant_lines(df: pd.DataFrame, spec: SweepSpec, index: str) -> list[str]:
    """The best and worst variants by ``index``, and the statistics of every index."""
    varied = [public_key(k) for k in spec.varied]
    df = with_outcomes(df, spec.report)
    alive = df.loc[~df["diverged"].astype(bool)]
    show = ["variant", *varied, index, "outcome", "t_diverged"]
    lines = []
    if len(alive):
        lines += [
            f"### Best variants by `{index}`",
            "",
            md_table(alive.nsmallest(5, index)[show]),
            "",
        ]
    worst = worst_variants(df, index, 5)
    unreached = " then not reached;" if alive[index].isna().any() else ""
    lines += [
        f"### Worst variants (diverged first, earliest first;{unreached} then largest `{index}`)",
        "",
        md_table(worst[show]),
        "",
    ]
    best = alive.loc[alive[index].idxmin()] if alive[index].notna().any() else None
    lines += edge_lines(df, spec, index, best, worst.iloc[0] if len(worst) else None)
    stat_cols = _statistics_columns(alive)
    stats = alive[stat_cols].describe(percentiles=[0.05, 0.5, 0.95]).T
    stats = stats[["mean", "std", "min", "5%", "50%", "95%", "max"]].reset_index(names="index")
    lines += ["## Index statistics (non-diverged variants)", "", md_table(stats), ""]
    for col in stat_cols:
        missing = int(alive[col].isna().sum())
        if missing:
            lines.append(
                f"* `{col}`: not reached in {missing} of {len(alive)} flown variants "
                "(statistics over the rest)"
            )
    return lines + ([""] if lines[-1] else [])


def _statistics_columns(df: pd.DataFrame) -> list[str]:
    """The indices the statistics table shows: per channel ISE, IAE, ITAE, effort and
    chattering; x and y ISE, IAE, ITAE for position references; the step-response indices
    (overshoot, rise_time, settling_time) for references with a step; the gust-rejection
    indices (pos.peak_deviation, pos.recovery_time) for hold; peak_rpm."""
    cols = [f"{ch}.{k}" for ch in CHANNELS for k in ("ISE", "IAE", "ITAE", "effort", "chattering")]
    cols += [f"{ax}.{k}" for ax in ("x", "y") for k in ("ISE", "IAE", "ITAE") if f"{ax}.{k}" in df]
    step = ("overshoot", "rise_time", "settling_time")
    cols += [f"{ch}.{k}" for ch in CHANNELS for k in step if f"{ch}.{k}" in df]
    cols += [f"pos.{k}" for k in ("peak_deviation", "recovery_time") if f"pos.{k}" in df]
    return cols + ["peak_rpm"]


def stability_lines(df: pd.DataFrame) -> list[str]:
    """Condition (3.4) against the outcome, per channel: where it holds a priori and a
    posteriori, and how many variants diverged where it holds and where it does not."""
    from jaxquad.physics.state import CHANNELS

    rows = []
    diverged = df["diverged"].astype(bool)
    for ch in CHANNELS:
        if f"{ch}.cond_holds" not in df:
            continue
        post = df[f"{ch}.cond_holds"].astype(bool)
        prior = df.get(f"{ch}.apriori.cond_holds")
        rows.append(
            {
                "channel": ch,
                "holds a priori": "-" if prior is None else f"{prior.astype(bool).mean():.1%}",
                "holds a posteriori": f"{post.mean():.1%}",
                "diverged where it holds": _share(diverged[post]),
                "diverged where it does not": _share(diverged[~post]),
            }
        )
    if not rows:
        return []
    return [
        "## Condition (3.4) against the outcome",
        "",
        "A sufficient condition: where it holds (a posteriori, on the run's own bounds) no "
        "variant should diverge; where it does not, it says nothing.",
        "",
        md_table(pd.DataFrame(rows)),
        "",
    ]


def _share(flags: pd.Series) -> str:
    """``"3 of 40 (7.5%)"``, or ``"-"`` for no variants."""
    return f"{int(flags.sum())} of {len(flags)} ({flags.mean():.1%})" if len(flags) else "-"
