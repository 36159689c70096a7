"""The comparison report's verdicts: each claim judged from the per-flight table of
:func:`jaxquad.reports.compare.flight_table`, only when the flights it needs were flown,
every number stated.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad.physics.state import CHANNELS

#: Tracking is "equal" when the median ITAE is within this factor.
EQUAL_TRACKING = 1.25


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


def verdicts(spec, t: pd.DataFrame) -> list[str]:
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
