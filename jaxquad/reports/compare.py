"""The comparison report (``jaxquad compare``): tables per controller and sample time, Pareto
plots, overlaid ECDFs, a verdict on each claim and, per controller, whether tuning helped,
each a paired comparison of the flights' per-plant values
(:mod:`jaxquad.reports.compare_verdicts`, :mod:`jaxquad.reports.compare_tuning`), with its
rows in ``verdicts.json``.

The tables' statistics are over the variants that did not diverge (the failure rate, with its
95 % Wilson interval, counts the others); the verdicts count a diverged flight's indices as
infinite.
"""

from __future__ import annotations

import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from jaxquad.physics.presets import vehicle_lines
from jaxquad.physics.state import CHANNELS  # noqa: E402
from jaxquad.reports.compare_paired import Plants  # noqa: E402
from jaxquad.reports.compare_tuning import header, tuning_lines  # noqa: E402
from jaxquad.reports.compare_verdicts import method_line, verdicts  # noqa: E402
from jaxquad.reports.sweep_stats import wilson_interval  # noqa: E402
from jaxquad.sim.convergence import TOLERANCE, outcomes, position_columns  # noqa: E402


def flight_table(
    df: pd.DataFrame,
    tolerance: float = TOLERANCE,
    position_tolerance: float = 0.5,
    T: float | None = None,
) -> pd.DataFrame:
    """One row per (flight, dt_ctrl): medians and p95s of the indices (x and y too for
    position references), the failure rate, and how the flights ended
    (:func:`~jaxquad.sim.convergence.outcomes` with the population's ``[report]``
    tolerances: shares ``lost``, ``converged``, ``unsettled`` and, for position references,
    ``tilt_limited`` and ``tilt_limited_time``, the mean share of T)."""
    rows = []
    position = position_columns(df)
    for (flight, dt), g in df.groupby(["flight", "settings.dt_ctrl"], sort=False):
        alive = g.loc[~g["diverged"].astype(bool)]
        fails = int(g["diverged"].sum())
        lo, hi = wilson_interval(fails, len(g))
        counted = outcomes(g, tolerance, position_tolerance, T)
        row = {
            "flight": flight,
            "controller": g["controller"].iloc[0],
            "gains": g["gains"].iloc[0],
            "dt_ctrl_ms": 1e3 * float(dt),
            "n": len(g),
            "failure_rate": fails / len(g),
            "failure_lo": lo,
            "failure_hi": hi,
            "lost": counted["lost"] / len(g),
            "converged": counted["converged"] / len(g),
            "unsettled": counted["unsettled"] / len(g),
        }
        if "tilt_limited" in counted:
            row["tilt_limited"] = counted["tilt_limited"] / len(g)
            row["tilt_limited_time"] = counted.get("tilt_limited_time_share", np.nan)
        for ch in CHANNELS:
            for name in ("ITAE", "effort", "chattering", "chatter_hz"):
                v = alive[f"{ch}.{name}"]
                row[f"{ch}.{name}.median"] = float(v.median()) if len(v) else np.nan
            row[f"{ch}.ITAE.p95"] = (
                float(alive[f"{ch}.ITAE"].quantile(0.95)) if len(alive) else np.nan
            )
        for ax in ("x", "y") if position else ():
            v = alive[f"{ax}.ITAE"]
            row[f"{ax}.ITAE.median"] = float(v.median()) if len(v) else np.nan
            row[f"{ax}.ITAE.p95"] = float(v.quantile(0.95)) if len(v) else np.nan
        row["peak_rpm.p95"] = float(alive["peak_rpm"].quantile(0.95)) if len(alive) else np.nan
        rows.append(row)
    return pd.DataFrame(rows)


def _g(x) -> str:
    return "-" if not np.isfinite(x) else f"{x:.3g}"


def _tables(t: pd.DataFrame) -> list[str]:
    head = "| flight | dt [ms] |"
    tracked = [*CHANNELS, *(ax for ax in ("x", "y") if f"{ax}.ITAE.median" in t)]
    lines = [
        "### Tracking: ITAE per channel, median / p95",
        "",
        head + " " + " | ".join(tracked) + " |",
    ]
    lines.append("|---|---|" + "---|" * len(tracked))
    for _, r in t.iterrows():
        cells = [f"{_g(r[f'{c}.ITAE.median'])} / {_g(r[f'{c}.ITAE.p95'])}" for c in tracked]
        lines.append(f"| {r.flight} | {r.dt_ctrl_ms:g} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "### Effort and chattering (medians): effort = int u^2 dt; chattering = total variation "
        "of u per second (N/s, N m/s); chatter frequency [Hz]",
        "",
        head + " effort z | effort phi | TV/s z | TV/s phi | TV/s psi | Hz z | Hz phi |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for _, r in t.iterrows():
        cells = [
            r["z.effort.median"],
            r["phi.effort.median"],
            r["z.chattering.median"],
            r["phi.chattering.median"],
            r["psi.chattering.median"],
            r["z.chatter_hz.median"],
            r["phi.chatter_hz.median"],
        ]
        lines.append(
            f"| {r.flight} | {r.dt_ctrl_ms:g} | " + " | ".join(_g(c) for c in cells) + " |"
        )
    return lines + _outcome_table(t)


def _outcome_table(t: pd.DataFrame) -> list[str]:
    """How the flights ended: diverged (with its 95 % Wilson interval), lost (position
    references), converged, unsettled, tilt-limited where counted; p95 peak rotor speed."""
    position = "x.ITAE.median" in t
    tilt = "tilt_limited" in t
    cols = ["diverged", "95 % interval", *(["lost"] if position else []), "converged"]
    cols += ["unsettled", *(["tilt-limited flights", "tilt-limited time"] if tilt else [])]
    lines = [
        "",
        "### Robustness: how the flights ended (shares of the population; diverged with its "
        "95 % Wilson interval; unsettled = flew to the end without converging"
        + (" or being lost" if position else "")
        + "), p95 of the peak rotor speed",
        "",
        "| flight | dt [ms] | " + " | ".join(cols) + " | p95 peak rpm |",
        "|---|---|" + "---|" * (len(cols) + 1),
    ]
    for _, r in t.iterrows():
        cells = [f"{r.failure_rate:.2%}", f"[{r.failure_lo:.2%}, {r.failure_hi:.2%}]"]
        cells += [f"{r.lost:.2%}"] if position else []
        cells += [f"{r.converged:.2%}", f"{r.unsettled:.2%}"]
        cells += [f"{r.tilt_limited:.2%}", f"{r.tilt_limited_time:.2%}"] if tilt else []
        lines.append(
            f"| {r.flight} | {r.dt_ctrl_ms:g} | "
            + " | ".join(cells)
            + f" | {_g(r['peak_rpm.p95'])} |"
        )
    return lines


def _pareto(t: pd.DataFrame, what: str, path: str) -> None:
    """Median ITAE against median chattering or effort, z and phi, every flight and dt."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    markers = {1.0: "o", 2.0: "s", 5.0: "^"}
    flights = list(dict.fromkeys(t["flight"]))
    palette = plt.cm.tab10 if len(flights) <= 10 else plt.cm.tab20
    colours = palette(np.linspace(0, 1, max(len(flights), 2)))
    for ax, ch in zip(axes, ("z", "phi")):
        for colour, f in zip(colours, flights):
            for _, r in t[t["flight"] == f].iterrows():
                ax.scatter(
                    r[f"{ch}.{what}.median"],
                    r[f"{ch}.ITAE.median"],
                    color=colour,
                    marker=markers.get(r.dt_ctrl_ms, "x"),
                    label=f if r.dt_ctrl_ms == t["dt_ctrl_ms"].min() else None,
                )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(
            f"median {ch} {'chattering (TV of u per s)' if what == 'chattering' else 'effort'}"
        )
        ax.set_ylabel(f"median {ch} ITAE")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)
    fig.suptitle(
        f"tracking vs {what} (o 1 ms, square 2 ms, triangle 5 ms; lower left is better)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _ecdfs(df: pd.DataFrame, path: str) -> None:
    """ECDFs of z and phi ITAE of every flight at the shortest sample time."""
    dt = df["settings.dt_ctrl"].min()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, col in zip(axes, ("z.ITAE", "phi.ITAE")):
        for f, g in df[np.isclose(df["settings.dt_ctrl"], dt)].groupby("flight", sort=False):
            v = np.sort(g.loc[~g["diverged"].astype(bool), col].to_numpy(float))
            if len(v):
                ax.step(v, np.arange(1, len(v) + 1) / len(g), where="post", label=f)
        ax.set_xscale("log")
        ax.set_xlabel(col)
        ax.set_ylabel("share of plants (diverged never reach 1)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"held-out ECDFs at dt_ctrl = {1e3 * dt:g} ms", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def write_verdicts(rows: list[dict], path: str) -> None:
    """``verdicts.json``: a list of ``{baseline, statistic, ratio, ci95: [lo, hi], verdict,
    candidate, verdict_id, dt_ctrl_ms, plants}`` (``verdict_id``: the claim, ``a``, ``b``,
    ``c``, or ``tuning`` for did tuning help; an infinite ratio or bound as JSON's
    ``Infinity``, as Python's json writes and reads it)."""
    with open(path, "w") as fh:
        json.dump(rows, fh, indent=1)
        fh.write("\n")


def tuning_run_lines(spec) -> list[str]:
    """How every controller was tuned: on which plants (the population's distributions,
    seeds against the population's), at which sample time, which channels."""
    t, pop = spec.tuning, spec.population
    flown = ", ".join(f"{1e3 * d:g}" for d in spec.dt_ctrl)
    return [
        f"* tuning: every controller tuned by `{os.path.basename(spec.tune_path)}` (same "
        "objective, optimiser and budget; `tuned/<controller>/summary.md`) on training plants "
        f"drawn from this population's distributions and fixed values ({t.samples:_} per "
        f"batch, seed {t.seed}; its held-out plants {t.heldout_samples:_}, seed "
        f"{t.heldout_seed}; the population's seed {pop.seed}), T = {t.T:g} s, at dt_ctrl = "
        f"{1e3 * t.dt_ctrl:g} ms (the first of the sample times, flown at {flown} ms)",
        f"* tuned channels: {', '.join(t.channels)}; every verdict sums these channels only",
    ]


def write_report(spec, df: pd.DataFrame, out: str) -> str:
    """``summary.md``, ``verdicts.json`` (every paired comparison of the verdicts),
    ``pareto_chattering.png``, ``pareto_effort.png``, ``ecdf.png`` and ``table.csv`` (the
    per-flight statistics) in ``out``; returns the summary's path."""
    pop = spec.population
    tol, ptol = pop.report.tolerance, pop.report.position_tolerance
    t = flight_table(df, tol, ptol, pop.settings.T)
    t.to_csv(os.path.join(out, "table.csv"), index=False)
    plants = Plants(df, tol, ptol, spec.tuning.channels)
    judged, rows = verdicts(spec, plants, t)
    helped, helped_rows = tuning_lines(spec, plants)
    write_verdicts(rows + helped_rows, os.path.join(out, "verdicts.json"))
    _pareto(t, "chattering", os.path.join(out, "pareto_chattering.png"))
    _pareto(t, "effort", os.path.join(out, "pareto_effort.png"))
    _ecdfs(df, os.path.join(out, "ecdf.png"))
    lines = [
        f"# Controller comparison `{spec.name}`",
        "",
        "Generated by `jaxquad compare`; do not edit by hand.",
        "",
        "## What was run",
        "",
        *vehicle_lines(pop.vehicle),
        *tuning_run_lines(spec),
        f"* held-out population: {pop.samples:_} plants ({pop.sampler}), "
        + ", ".join(f"`{d.key}`" for d in pop.mc)
        + "; fixed "
        + ", ".join(f"`{k}` = {v:g}" for k, v in pop.fixed.items()),
        f"* controller sample times: {', '.join(f'{1e3 * d:g} ms' for d in spec.dt_ctrl)}; "
        f"T = {pop.settings.T:g} s, plant step {pop.settings.dt:g} s, reference "
        f"`{pop.settings.reference}`, {'float64' if pop.settings.x64 else 'float32'}",
        f"* flights: {', '.join(f.label for f in spec.flights)}",
        "",
        "## Verdicts (paired comparisons over the plants)",
        "",
        method_line(plants),
        "",
        *judged,
        "",
        "## Did tuning help? (paired comparisons over the plants)",
        "",
        header(spec),
        "",
        *(helped or ["* no controller was flown both tuned and with its default gains"]),
        "",
        "## Tables",
        "",
        *_tables(t),
        "",
        "Figures: `pareto_chattering.png`, `pareto_effort.png` (median ITAE against median "
        "chattering / effort, z and phi), `ecdf.png` (z and phi ITAE at the shortest sample "
        "time). All rows: `results.parquet`; these statistics: `table.csv`.",
    ]
    path = os.path.join(out, "summary.md")
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return path
