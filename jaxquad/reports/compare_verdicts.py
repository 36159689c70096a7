"""The comparison report's verdicts: each claim judged by paired comparisons of the flights
it needs (:class:`jaxquad.reports.compare_paired.Plants`: the same plants in every flight),
only when those flights were flown, every number stated.

Each comparison is :func:`jaxquad.paired.paired_ratio` of the statistic the claim is about
(its sums over the tuned channels only, :attr:`Plants.channels`), candidate / reference over
the same plants, with its 95 % paired bootstrap interval and a
verdict of exactly one of ``better`` (the interval wholly below 1: a lower cost or failure
share), ``worse`` (wholly above 1) or ``not distinguishable``; each sentence follows its
verdicts. Every verdict function returns ``(lines, rows)``: the summary's lines and the rows
of ``verdicts.json`` (:func:`jaxquad.reports.compare_paired.row`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad import paired
from jaxquad.physics.state import CHANNELS
from jaxquad.reports.compare_paired import (
    RESAMPLES,
    Plants,
    ci,
    quantile,
    row,
    summed_median,
)

#: Tracking is "equal" when the 95 % interval of the summed median ITAE ratio lies within
#: [1 / EQUAL_TRACKING, EQUAL_TRACKING].
EQUAL_TRACKING = 1.25


def _dts(plants: Plants, *flights: str) -> list[float]:
    """The sample times [ms] at which every one of ``flights`` was flown, ascending."""
    dts = plants.sample_times(flights[0])
    return [dt for dt in dts if all(plants.has(f, dt) for f in flights)]


def _cost(plants: Plants, index: str, summed: bool = False):
    return lambda flight, dt: plants.cost(flight, dt, index, summed)


def _medians(plants: Plants, candidate: str, reference: str, dt: float, index: str):
    """Paired ratio of the summed medians of ``<ch>.<index>`` (diverged: inf)."""
    return plants.pair(
        candidate,
        reference,
        dt,
        _cost(plants, index),
        summed_median,
        f"summed median {index}",
    )


def _tracking_words(track: paired.Paired) -> tuple[bool, str]:
    """Whether tracking is equal (the interval within the band) and how to say it."""
    lo, hi = track.ci95
    if 1 / EQUAL_TRACKING <= lo and hi <= EQUAL_TRACKING:
        return True, f"equal within {EQUAL_TRACKING}x: the interval lies inside the band"
    if track.verdict == "better":
        return False, "super-twisting tracks better"
    if track.verdict == "worse":
        return False, "super-twisting tracks worse"
    return False, f"not shown equal within {EQUAL_TRACKING}x, nor better or worse"


def verdict_a(plants: Plants) -> tuple[list[str], list[dict]]:
    """(a) super-twisting reduces chattering and effort against first-order SMC at equal
    tracking: st-equivalent against smc, both tuned, at each sample time. It holds when the
    summed median chattering and effort are both ``better`` (st/smc below 1 with 95 %
    confidence) and the summed median ITAE ratio's interval lies within
    [1 / :data:`EQUAL_TRACKING`, :data:`EQUAL_TRACKING`]."""
    lines, rows = [], []
    st, smc = "st-equivalent-tuned", "smc-tuned"
    for dt in _dts(plants, st, smc):
        tv = _medians(plants, st, smc, dt, "chattering")
        eff = _medians(plants, st, smc, dt, "effort")
        track = _medians(plants, st, smc, dt, "ITAE")
        equal, tracking = _tracking_words(track)
        holds = tv.verdict == "better" and eff.verdict == "better" and equal
        lines.append(
            f"  * dt = {dt:g} ms: chattering (summed medians) st/smc = {ci(tv)}; effort "
            f"{ci(eff)}; tracking (summed median ITAE) {ci(track)} ({tracking}): "
            f"**{'holds' if holds else 'does not hold as stated'}**"
        )
        rows += [row(p, st, "a", dt) for p in (tv, eff, track)]
    return lines, rows


def _robustness(fail: paired.Paired, p95: paired.Paired) -> str:
    """more robust (neither comparison worse, one better), less robust (the mirror), not
    distinguishable (both), or mixed (one better, one worse)."""
    found = {fail.verdict, p95.verdict}
    if "better" in found and "worse" not in found:
        return "more robust"
    if "worse" in found and "better" not in found:
        return "less robust"
    return "not distinguishable" if found == {"not distinguishable"} else "mixed"


def verdict_b(plants: Plants) -> tuple[list[str], list[dict]]:
    """(b) sliding mode is more robust than PID under parameter uncertainty: each tuned
    sliding-mode law against the tuned PID, paired on the share of plants not converged
    (:func:`jaxquad.paired.failure_rate`) and the p95 of the ITAE summed over the tuned
    channels (:attr:`Plants.channels`; a diverged flight's: inf). More robust: neither worse
    and at least one better."""
    lines, rows = [], []
    pid = "pid-tuned"
    sliding = [f for f in plants.flights() if f.endswith("-tuned") and f != pid]
    itae = _cost(plants, "ITAE", summed=True)
    for dt in _dts(plants, pid):
        fails = plants.not_converged(pid, dt)
        pid_p95 = float(quantile(0.95)(itae(pid, dt)))
        judged, sub = {}, []
        for f in sliding:
            if not plants.has(f, dt):
                continue
            fail = plants.pair(
                f, pid, dt, plants.not_converged, paired.failure_rate, "not-converged share"
            )
            p95 = plants.pair(f, pid, dt, itae, quantile(0.95), "p95 of summed ITAE")
            name = f.removesuffix("-tuned")
            judged[name] = _robustness(fail, p95)
            sub.append(
                f"    * {name}: not-converged share {name}/pid = {ci(fail)}; p95 of summed "
                f"ITAE {name}/pid = {ci(p95)}: **{judged[name]}**"
            )
            rows += [row(p, f, "b", dt) for p in (fail, p95)]
        if not sub:
            continue
        groups = "; ".join(
            f"{word}: {', '.join(n for n, w in judged.items() if w == word) or 'none'}"
            for word in ("more robust", "not distinguishable", "mixed", "less robust")
            if word in judged.values() or word == "more robust"
        )
        p95_text = f"{pid_p95:.3g}" if np.isfinite(pid_p95) else "inf"
        lines.append(
            f"  * dt = {dt:g} ms: pid does not converge on {fails.mean():.2%} of the plants "
            f"(diverged {plants.diverged(pid, dt).mean():.2%}), p95 of summed ITAE "
            f"{p95_text}; against pid, {groups}"
        )
        lines += sub
    return lines, rows


def noise_free_lines(dt_ctrl, T: float, channels=tuple(CHANNELS)) -> list[str]:
    """The same comparison on the nominal vehicle without noise or disturbance, Table I
    gains: what the sampled laws do by themselves (one deterministic flight each: no
    interval), the chattering summed over ``channels``."""
    from jaxquad import Params, Settings, simulate

    lines = []
    for dt in dt_ctrl:
        m = {
            c: simulate(Params(), Settings(controller=c, T=T, dt=1e-3, dt_ctrl=dt)).metrics
            for c in ("st-implicit", "st-equivalent")
        }
        tv = sum(float(getattr(m["st-implicit"], c).chattering) for c in channels) / sum(
            float(getattr(m["st-equivalent"], c).chattering) for c in channels
        )
        hz = [float(m[k].phi.chatter_hz) for k in ("st-implicit", "st-equivalent")]
        lines.append(
            f"  * nominal vehicle, no noise or disturbance, Table I gains, dt = {1e3 * dt:g} ms "
            f"(one deterministic flight each, no interval): chattering implicit/explicit = "
            f"{tv:.3g}; phi chatter frequency {hz[0]:.3g} Hz vs {hz[1]:.3g} Hz (half the "
            f"sampling rate: {0.5 / dt:g} Hz)"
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


_CHATTERS = {
    "better": "chatters less",
    "worse": "chatters more",
    "not distinguishable": "chatters neither less nor more (not distinguishable)",
}
_TRACKS = {
    "better": "tracks better",
    "worse": "tracks worse",
    "not distinguishable": "tracks neither better nor worse (not distinguishable)",
}


def verdict_c(plants: Plants) -> tuple[list[str], list[dict]]:
    """(c) the implicit law removes the sampling-rate chattering of the explicit one, and at
    what cost in tracking: st-implicit against st-equivalent with the same gains (Table I,
    tuned), paired on the summed median chattering and the summed median ITAE."""
    lines, rows = [], []
    for gains in ("table1", "tuned"):
        imp, exp = f"st-implicit-{gains}", f"st-equivalent-{gains}"
        for dt in _dts(plants, imp, exp):
            tv = _medians(plants, imp, exp, dt, "chattering")
            track = _medians(plants, imp, exp, dt, "ITAE")
            hz_i, hz_e = (plants.median(f, dt, "phi.chatter_hz") for f in (imp, exp))
            lines.append(
                f"  * {'Table I' if gains == 'table1' else 'tuned'} gains, dt = {dt:g} ms: "
                f"chattering (summed medians) implicit/explicit = {ci(tv)}; tracking (summed "
                f"median ITAE) implicit/explicit = {ci(track)}; median phi chatter frequency "
                f"{hz_i:.3g} Hz vs {hz_e:.3g} Hz (half the sampling rate: {500.0 / dt:g} Hz): "
                f"the implicit law **{_CHATTERS[tv.verdict]}** and "
                f"**{_TRACKS[track.verdict]}**"
            )
            rows += [row(p, imp, "c", dt) for p in (tv, track)]
    return lines, rows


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


def method_line(plants: Plants) -> str:
    """How every ratio below is judged (the numbers it names are the table's)."""
    n = plants.sizes()
    every = set(plants.channels) == set(CHANNELS)
    others = "all four" if every else "the others, at their default gains, are in no verdict"
    return (
        f"Every sum and summed median is over the tuned channels ({', '.join(plants.channels)}"
        f"{': ' if every else '; '}{others}, the tuning spec's `[tune] channels`). "
        "Each ratio is candidate / reference of one statistic on the same "
        f"{' or '.join(f'{k:_}' for k in n)} plants, with its 95 % paired percentile-bootstrap "
        f"interval over the plants (`scipy.stats.bootstrap`, paired, "
        f"{RESAMPLES} resamples, the statistic recomputed in each): **better** when the "
        "interval lies below 1 (a lower cost or failure share), **worse** above 1, else "
        "**not distinguishable**. A diverged flight's indices count as infinite; a failure "
        "is a flight that did not converge (diverged, lost or unsettled). Every ratio: "
        "`verdicts.json`."
    )


def verdicts(spec, plants: Plants, t: pd.DataFrame) -> tuple[list[str], list[dict]]:
    """Each claim whose flights were run, judged; the others named with what they need.
    (b) also needs a sliding-mode flight besides pid; (c) is judged on the tuned pair and,
    where both were flown with Table I gains, on that pair too. Returns the summary's lines
    and the rows of ``verdicts.json``."""
    flown = set(t["flight"])
    sliding = {f for f in flown if f.endswith("-tuned") and f != "pid-tuned"}
    lines, rows, skipped = [], [], []
    for claim, needs, judge in CLAIMS:
        missing = [f for f in needs if f not in flown]
        if claim.startswith("(b)") and not sliding:
            missing.append("a tuned sliding-mode flight")
        body, found = judge(plants) if not missing else ([], [])
        if not body:
            skipped.append(f"{claim.split(' ', 1)[0]} needs {', '.join(missing or needs)}")
            continue
        lines += [f"* {claim}:", *body]
        rows += found
        if claim.startswith("(c)"):
            named = set(spec.controllers) | set(spec.table_one)
            if {"st-implicit", "st-equivalent"} <= named:
                T = spec.population.settings.T
                lines += noise_free_lines(spec.dt_ctrl, T, plants.channels)
            lines += chatter_frequency_lines(t)
    if skipped:
        lines.append("* not judged (the spec does not fly what they need): " + "; ".join(skipped))
    return lines, rows
