"""The comparison report's verdicts are computed: tables built to flip each verdict flip its
text, and a claim whose flights were not flown is not judged (no empty heading)."""

from types import SimpleNamespace

import numpy as np
import pandas as pd

from jaxquad.physics.state import CHANNELS
from jaxquad.reports.compare_verdicts import chatter_frequency_lines, verdict_a, verdict_b
from jaxquad.reports.compare_verdicts import verdicts as _verdicts


def _row(flight, dt_ms=1.0, itae=0.01, effort=1.0, chatter=10.0, hz=200.0, fail=0.0, p95=None):
    row = {
        "flight": flight,
        "controller": flight.rsplit("-", 1)[0],
        "gains": "tuned",
        "dt_ctrl_ms": dt_ms,
        "n": 1000,
        "failure_rate": fail,
        "failure_lo": max(fail - 0.01, 0.0),
        "failure_hi": fail + 0.01,
        "peak_rpm.p95": 500.0,
    }
    for ch in CHANNELS:
        row |= {
            f"{ch}.ITAE.median": itae,
            f"{ch}.ITAE.p95": itae * 2 if p95 is None else p95,
            f"{ch}.effort.median": effort,
            f"{ch}.chattering.median": chatter,
            f"{ch}.chatter_hz.median": hz,
        }
    return row


def _table(*rows):
    return pd.DataFrame(list(rows))


def test_claim_a_holds_or_not_by_the_numbers():
    holds = _table(
        _row("st-equivalent-tuned", chatter=5.0, effort=0.9), _row("smc-tuned", chatter=10.0)
    )
    assert verdict_a(holds)[0].endswith("**holds**")
    more_effort = _table(
        _row("st-equivalent-tuned", chatter=5.0, effort=1.2), _row("smc-tuned", chatter=10.0)
    )
    line = verdict_a(more_effort)[0]
    assert "effort 1.2 (higher)" in line and line.endswith("**does not hold as stated**")
    worse_tracking = _table(
        _row("st-equivalent-tuned", chatter=5.0, effort=0.9, itae=0.1), _row("smc-tuned")
    )
    assert "super-twisting tracks worse" in verdict_a(worse_tracking)[0]


def test_claim_b_lists_the_laws_that_are_more_robust_and_none_when_none_is():
    t = _table(_row("pid-tuned", fail=0.2, p95=1.0), _row("smc-tuned", fail=0.0, p95=0.1))
    assert "more robust" in verdict_b(t)[0] and verdict_b(t)[0].endswith("smc (0.00%, 0.4)")
    t = _table(_row("pid-tuned", fail=0.0, p95=0.1), _row("smc-tuned", fail=0.2, p95=1.0))
    assert verdict_b(t)[0].endswith(": none")


def test_the_chatter_frequency_sentence_follows_the_table():
    near = chatter_frequency_lines(_table(_row("a-tuned", hz=480.0), _row("b-tuned", hz=450.0)))
    assert "between 450 and 480 Hz; 2 of 2 within 20% of half the sampling rate (500 Hz)" in near[0]
    far = chatter_frequency_lines(_table(_row("a-tuned", hz=230.0), _row("b-tuned", hz=220.0)))
    assert "0 of 2 within" in far[0]
    # a sample time of 5 ms has its own half rate
    five = chatter_frequency_lines(_table(_row("a-tuned", dt_ms=5.0, hz=95.0)))
    assert "1 of 1 within 20% of half the sampling rate (100 Hz)" in five[0]


def _spec(controllers, table_one=()):
    return SimpleNamespace(
        controllers=tuple(controllers),
        table_one=tuple(table_one),
        dt_ctrl=(1e-3,),
        population=SimpleNamespace(settings=SimpleNamespace(T=0.2)),
    )


def test_a_claim_is_judged_only_when_its_flights_were_flown():
    t = _table(_row("st-equivalent-tuned"), _row("pid-tuned", fail=0.1))
    text = "\n".join(_verdicts(_spec(["st-equivalent", "pid"]), t))
    assert "(a) *Super-twisting" not in text and "(c) *The implicit" not in text
    assert "(b) *Sliding mode is more robust" in text
    assert "not judged" in text and "(a) needs smc-tuned" in text
    assert "(c) needs st-implicit-tuned" in text
    # pid alone: nothing to compare it with
    text = "\n".join(_verdicts(_spec(["pid"]), _table(_row("pid-tuned"))))
    assert "(b) needs a tuned sliding-mode flight" in text and "(b) *Sliding" not in text


def test_verdicts_never_print_a_heading_without_lines():
    t = _table(*[_row(f) for f in ("st-equivalent-tuned", "smc-tuned", "pid-tuned")])
    lines = _verdicts(_spec(["st-equivalent", "smc", "pid"]), t)
    for i, line in enumerate(lines):
        if line.startswith("* (") and line.endswith(":"):
            assert lines[i + 1].startswith("  * "), lines
    assert np.all([not line.startswith("* (c)") for line in lines])


def test_the_helix_report_says_what_its_literal_runs_did():
    from jaxquad.reports.helix import literal_lines

    down = {"diverged": True, "t_diverged": 0.53, "reason": "angle bound"}
    flew = {"diverged": False, "t_diverged": float("nan"), "reason": "none"}
    (both,) = literal_lines({"helix-literal": down, "oblique-helix-literal": down})
    assert "2 of 2 diverged: `helix-literal` at t = 0.53 s (angle bound)" in both
    assert "flew to the end" not in both
    (one,) = literal_lines({"helix-literal": down, "oblique-helix-literal": flew})
    assert "1 of 2 diverged" in one and "`oblique-helix-literal` flew to the end" in one
