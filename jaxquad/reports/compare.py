"""The comparison report (``jaxquad compare``): tables per controller and sample time, Pareto
plots, overlaid ECDFs, and a verdict on each claim computed from the table.

Statistics are over the variants that did not diverge (the failure rate, with its 95 %
Wilson interval, counts the others); every number in the verdicts is read from the tables.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from jaxquad.physics.state import CHANNELS  # noqa: E402
from jaxquad.reports.sweep_stats import wilson_interval  # noqa: E402
from jaxquad.sim.convergence import TOLERANCE, outcomes, position_columns  # noqa: E402

#: Tracking is "equal" when the median ITAE is within this factor.
EQUAL_TRACKING = 1.25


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


def _row(t: pd.DataFrame, flight: str, dt_ms: float):
    hit = t[(t["flight"] == flight) & np.isclose(t["dt_ctrl_ms"], dt_ms)]
    return None if hit.empty else hit.iloc[0]


def _tracking(r) -> float:
    """A flight's tracking in one number: its median ITAE summed over the four channels
    (dominated by z, whose errors are largest; the tables give every channel)."""
    return float(sum(r[f"{c}.ITAE.median"] for c in CHANNELS))


def verdict_a(t: pd.DataFrame) -> list[str]:
    """(a) super-twisting reduces chattering and effort against first-order SMC at equal
    tracking: st-equivalent against smc, both tuned, at each sample time. Each part of the
    claim is judged on its own; "at equal tracking" holds only when the median ITAEs are
    within :data:`EQUAL_TRACKING`, else the tracking ratio says which way it leans."""
    lines = []
    for dt in sorted(t["dt_ctrl_ms"].unique()):
        st, smc = _row(t, "st-equivalent-tuned", dt), _row(t, "smc-tuned", dt)
        if st is None or smc is None:
            continue
        tv = sum(st[f"{c}.chattering.median"] for c in CHANNELS) / sum(
            smc[f"{c}.chattering.median"] for c in CHANNELS
        )
        eff = sum(st[f"{c}.effort.median"] for c in CHANNELS) / sum(
            smc[f"{c}.effort.median"] for c in CHANNELS
        )
        track = _tracking(st) / _tracking(smc)
        equal = 1 / EQUAL_TRACKING <= track <= EQUAL_TRACKING
        holds = tv < 1 and eff <= 1 and equal
        tracking = (
            f"equal within {EQUAL_TRACKING}x"
            if equal
            else ("super-twisting tracks better" if track < 1 else "super-twisting tracks worse")
        )
        lines.append(
            f"  * dt = {dt:g} ms: chattering (summed medians) st/smc = {tv:.3g} "
            f"({'lower' if tv < 1 else 'not lower'}), effort {eff:.3g} "
            f"({'lower' if eff <= 1 else 'higher'}), tracking (summed median ITAE) {track:.3g} "
            f"({tracking}): **{'holds' if holds else 'does not hold as stated'}**"
        )
    return lines


def verdict_b(t: pd.DataFrame) -> list[str]:
    """(b) sliding mode is more robust than PID under parameter uncertainty: failure rates
    and p95 tracking of the tuned sliding-mode laws against the tuned PID."""
    lines = []
    sliding = [f for f in t["flight"].unique() if f.endswith("-tuned") and f != "pid-tuned"]
    for dt in sorted(t["dt_ctrl_ms"].unique()):
        pid = _row(t, "pid-tuned", dt)
        if pid is None:
            continue
        pid_p95 = sum(pid[f"{c}.ITAE.p95"] for c in CHANNELS)
        better = []
        for f in sliding:
            r = _row(t, f, dt)
            p95 = sum(r[f"{c}.ITAE.p95"] for c in CHANNELS)
            if r.failure_hi < pid.failure_lo or (
                r.failure_rate <= pid.failure_rate and p95 < pid_p95
            ):
                better.append(f"{f.removesuffix('-tuned')} ({r.failure_rate:.2%}, {p95:.3g})")
        lines.append(
            f"  * dt = {dt:g} ms: pid fails {pid.failure_rate:.2%}, summed p95 ITAE "
            f"{pid_p95:.3g}; more robust (no more failures and lower p95 ITAE, or fewer "
            f"failures beyond the intervals): {', '.join(better) or 'none'}"
        )
    return lines


def noise_free_lines(dt_ctrl, T: float) -> list[str]:
    """The same comparison on the nominal vehicle without noise or disturbance, Table I
    gains: what the sampled laws do by themselves."""
    from jaxquad import Params, Settings, simulate

    lines = []
    for dt in dt_ctrl:
        m = {
            c: simulate(Params(), Settings(controller=c, T=T, dt=1e-3, dt_ctrl=dt)).metrics
            for c in ("st-implicit", "st-equivalent")
        }
        tv = sum(float(getattr(m["st-implicit"], c).chattering) for c in CHANNELS) / sum(
            float(getattr(m["st-equivalent"], c).chattering) for c in CHANNELS
        )
        hz = [float(m[k].phi.chatter_hz) for k in ("st-implicit", "st-equivalent")]
        lines.append(
            f"  * nominal vehicle, no noise or disturbance, Table I gains, dt = {1e3 * dt:g} ms: "
            f"chattering implicit/explicit = {tv:.3g}; phi chatter frequency {hz[0]:.3g} Hz vs "
            f"{hz[1]:.3g} Hz (half the sampling rate: {0.5 / dt:g} Hz)"
        )
    return lines


#: A chatter frequency counts as "at about half the sampling rate" within this share of it.
NEAR_NYQUIST = 0.2


def chatter_frequency_lines(t: pd.DataFrame) -> list[str]:
    """Where the input of every flight oscillates, against half the sampling rate, per
    sample time: the range of the flights' median phi chatter frequencies and how many of
    the flights lie within :data:`NEAR_NYQUIST` of half the rate (read from the table)."""
    lines = []
    for dt in sorted(t["dt_ctrl_ms"].unique()):
        hz = t.loc[np.isclose(t["dt_ctrl_ms"], dt), "phi.chatter_hz.median"].to_numpy(float)
        hz = hz[np.isfinite(hz)]
        if not len(hz):
            continue
        nyquist = 500.0 / dt
        near = int(np.sum(np.abs(hz - nyquist) <= NEAR_NYQUIST * nyquist))
        lines.append(
            f"  * with the population's noise and disturbances, dt = {dt:g} ms: the flights' "
            f"median phi chatter frequencies lie between {hz.min():.3g} and {hz.max():.3g} Hz; "
            f"{near} of {len(hz)} within {NEAR_NYQUIST:.0%} of half the sampling rate "
            f"({nyquist:g} Hz)"
        )
    return lines


def verdict_c(t: pd.DataFrame) -> list[str]:
    """(c) the implicit law removes the sampling-rate chattering of the explicit one, and at
    what cost in tracking."""
    lines = []
    for gains in ("table1", "tuned"):
        for dt in sorted(t["dt_ctrl_ms"].unique()):
            imp = _row(t, f"st-implicit-{gains}", dt)
            exp = _row(t, f"st-equivalent-{gains}", dt)
            if imp is None or exp is None:
                continue
            tv = sum(imp[f"{c}.chattering.median"] for c in CHANNELS) / sum(
                exp[f"{c}.chattering.median"] for c in CHANNELS
            )
            nyquist = 500.0 / dt
            hz_i, hz_e = imp["phi.chatter_hz.median"], exp["phi.chatter_hz.median"]
            track = _tracking(imp) / _tracking(exp)
            lines.append(
                f"  * {'Table I' if gains == 'table1' else 'tuned'} gains, dt = {dt:g} ms: "
                f"chattering implicit/explicit = {tv:.3g}; phi chatter frequency {hz_i:.3g} Hz "
                f"vs {hz_e:.3g} Hz (half the sampling rate: {nyquist:g} Hz); tracking "
                f"(summed median ITAE) implicit/explicit = {track:.3g}"
            )
    return lines


def _pareto(t: pd.DataFrame, what: str, path: str) -> None:
    """Median ITAE against median chattering or effort, z and phi, every flight and dt."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    markers = {1.0: "o", 2.0: "s", 5.0: "^"}
    flights = list(dict.fromkeys(t["flight"]))
    colours = plt.cm.tab10(np.linspace(0, 1, max(len(flights), 2)))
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


#: Each claim, the flights its verdict needs (all flown at every sample time) and the
#: function that judges it.
CLAIMS = (
    (
        "(a) *Super-twisting reduces chattering and control effort against first-order SMC "
        "at equal tracking* (st-equivalent vs smc, both tuned)",
        ("st-equivalent-tuned", "smc-tuned"),
        verdict_a,
    ),
    (
        "(b) *Sliding mode is more robust than PID under parameter uncertainty*",
        ("pid-tuned",),
        verdict_b,
    ),
    (
        "(c) *The implicit law removes the sampling-rate chattering of the explicit one*",
        ("st-implicit-tuned", "st-equivalent-tuned"),
        verdict_c,
    ),
)


def _verdicts(spec, t: pd.DataFrame) -> list[str]:
    """Each claim whose flights were run, judged; the others named with what they need.
    (b) also needs a sliding-mode flight besides pid; (c) is judged on the tuned pair and,
    where both were flown with Table I gains, on that pair too."""
    flown = set(t["flight"])
    sliding = {f for f in flown if f.endswith("-tuned") and f != "pid-tuned"}
    lines, skipped = [], []
    for claim, needs, judge in CLAIMS:
        missing = [f for f in needs if f not in flown]
        if claim.startswith("(b)") and not sliding:
            missing.append("a tuned sliding-mode flight")
        body = judge(t) if not missing else []
        if not body:
            skipped.append(f"{claim.split(' ', 1)[0]} needs {', '.join(missing or needs)}")
            continue
        lines += [f"* {claim}:", *body]
        if claim.startswith("(c)"):
            named = set(spec.controllers) | set(spec.table_one)
            if {"st-implicit", "st-equivalent"} <= named:
                lines += noise_free_lines(spec.dt_ctrl, spec.population.settings.T)
            lines += chatter_frequency_lines(t)
    if skipped:
        lines.append("* not judged (the spec does not fly what they need): " + "; ".join(skipped))
    return lines


def write_report(spec, df: pd.DataFrame, out: str) -> str:
    """``summary.md``, ``pareto_chattering.png``, ``pareto_effort.png``, ``ecdf.png`` and
    ``table.csv`` (the per-flight statistics) in ``out``; returns the summary's path."""
    pop = spec.population
    t = flight_table(df, pop.report.tolerance, pop.report.position_tolerance, pop.settings.T)
    t.to_csv(os.path.join(out, "table.csv"), index=False)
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
        f"* tuning: every controller tuned by `{os.path.basename(spec.tune_path)}` (same "
        "training plants, objective, optimiser and budget; `tuned/<controller>/summary.md`)",
        f"* held-out population: {pop.samples:_} plants ({pop.sampler}), "
        + ", ".join(f"`{d.key}`" for d in pop.mc)
        + "; fixed "
        + ", ".join(f"`{k}` = {v:g}" for k, v in pop.fixed.items()),
        f"* controller sample times: {', '.join(f'{1e3 * d:g} ms' for d in spec.dt_ctrl)}; "
        f"T = {pop.settings.T:g} s, plant step {pop.settings.dt:g} s, reference "
        f"`{pop.settings.reference}`, {'float64' if pop.settings.x64 else 'float32'}",
        f"* flights: {', '.join(f.label for f in spec.flights)}",
        "",
        "## Verdicts (computed from the tables below)",
        "",
        *_verdicts(spec, t),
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
