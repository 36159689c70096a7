"""The comparison report's verdicts are paired comparisons over the plants: per-plant tables
built so that an interval covers 1 say `not distinguishable`, and tables built so that it does
not flip the verdict and its sentence; a claim whose flights were not flown is not judged
(no empty heading); the rows of verdicts.json have the contract's shape."""

import json
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd

from jaxquad.paired import VERDICTS
from jaxquad.physics.state import CHANNELS
from jaxquad.reports.compare import flight_table, write_verdicts
from jaxquad.reports.compare_paired import Plants
from jaxquad.reports.compare_tuning import header, tuning_lines
from jaxquad.reports.compare_verdicts import (
    chatter_frequency_lines,
    method_line,
    verdict_a,
    verdict_b,
    verdict_c,
)
from jaxquad.reports.compare_verdicts import verdicts as _verdicts
from jaxquad.studies.compare import CompareSpec, Tuning

N = 60  # plants per flight: intervals narrow enough to flip, each bootstrap fast
BASE = np.random.default_rng(7).lognormal(0.0, 0.3, size=(len(CHANNELS), N))  # per plant


def _noise(sigma, seed=1):
    """Per-plant, per-channel factors around 1: a flight that differs by plant noise."""
    return np.random.default_rng(seed).lognormal(0.0, sigma, size=(len(CHANNELS), N))


def _flight(flight, dt=1e-3, itae=1.0, chatter=1.0, effort=1.0, fail=None, diverged=None):
    """One flight's rows: per-channel per-plant ITAE, chattering, effort (scalars or (4, N)
    factors on BASE); ``fail``: plants that end unsettled; ``diverged``: plants that
    diverged (their indices NaN, as a failed rollout's)."""
    fail = np.zeros(N, bool) if fail is None else fail
    diverged = np.zeros(N, bool) if diverged is None else diverged
    rows = {"sample": np.arange(N), "diverged": diverged, "peak_rpm": 6000.0}
    for i, ch in enumerate(CHANNELS):
        for name, factor in (("ITAE", itae), ("chattering", chatter), ("effort", effort)):
            v = BASE[i] * np.broadcast_to(factor, BASE.shape)[i]
            rows[f"{ch}.{name}"] = np.where(diverged, np.nan, v)
        rows[f"{ch}.chatter_hz"] = 200.0
        rows[f"{ch}.final_error"] = np.where(fail, 1.0, 0.0)
    # the plants in reverse: the table's order need not be the plants'
    df = pd.DataFrame(rows).iloc[::-1].reset_index(drop=True)
    df.insert(0, "settings.dt_ctrl", dt)
    df.insert(0, "gains", "tuned")
    df.insert(0, "controller", flight.rsplit("-", 1)[0])
    df.insert(0, "flight", flight)
    return df


def _plants(*flights):
    return Plants(pd.concat(flights, ignore_index=True))


def test_claim_a_holds_only_when_each_part_is_shown():
    smc = _flight("smc-tuned")
    holds = _plants(
        _flight("st-equivalent-tuned", chatter=0.5 * _noise(0.05), effort=0.8, itae=1.0), smc
    )
    (line,), rows = verdict_a(holds)
    assert "chattering (summed medians) st/smc = 0.50" in line and line.endswith("**holds**")
    assert [r["verdict"] for r in rows] == ["better", "better", "not distinguishable"]
    # chattering equal up to plant-to-plant noise: the interval covers 1
    same = _plants(_flight("st-equivalent-tuned", chatter=_noise(0.3), effort=0.8), smc)
    (line,), rows = verdict_a(same)
    assert (
        rows[0]["verdict"] == "not distinguishable" and rows[0]["ci95"][0] < 1 < rows[0]["ci95"][1]
    )
    assert "over 60 plants): not distinguishable; effort" in line
    assert line.endswith("**does not hold as stated**")
    # three times the tracking error: worse, and not at equal tracking
    worse = _plants(_flight("st-equivalent-tuned", chatter=0.5, effort=0.8, itae=3.0), smc)
    (line,), rows = verdict_a(worse)
    assert rows[2]["verdict"] == "worse" and "super-twisting tracks worse" in line
    assert line.endswith("**does not hold as stated**")


def test_the_ratio_is_the_statistic_recomputed_independently():
    st = _flight("st-equivalent-tuned", chatter=0.5 * _noise(0.2), effort=0.8)
    smc = _flight("smc-tuned")
    _, rows = verdict_a(_plants(st, smc))
    cols = [f"{ch}.chattering" for ch in CHANNELS]
    expected = st[cols].median().sum() / smc[cols].median().sum()
    assert math.isclose(rows[0]["ratio"], expected, rel_tol=1e-12)
    lo, hi = rows[0]["ci95"]
    assert lo <= rows[0]["ratio"] <= hi


def test_claim_b_is_more_robust_not_distinguishable_or_less_robust_by_the_pairs():
    failing = np.arange(N) < 20
    pid = _flight("pid-tuned", fail=failing, diverged=np.arange(N) < 10, itae=3.0)
    lines, rows = verdict_b(_plants(pid, _flight("smc-tuned")))
    assert "pid does not converge on 33.33% of the plants (diverged 16.67%)" in lines[0]
    assert "p95 of summed ITAE inf" in lines[0]  # diverged flights' ITAE counts as inf
    assert lines[0].endswith("against pid, more robust: smc")
    assert lines[1].endswith("**more robust**")
    assert [r["verdict"] for r in rows] == ["better", "better"]
    assert rows[0]["ratio"] == 0.0 and rows[1]["ratio"] == 0.0  # 0 failures, finite / inf
    # the same failures and the same cost up to noise: not distinguishable
    twin = _flight("smc-tuned", fail=failing, itae=_noise(0.2))
    calm = _flight("pid-tuned", fail=failing)
    lines, rows = verdict_b(_plants(calm, twin))
    assert [r["verdict"] for r in rows] == ["not distinguishable"] * 2
    assert lines[1].endswith("**not distinguishable**")
    assert "more robust: none; not distinguishable: smc" in lines[0]
    # failing on more plants than pid, at equal cost: less robust
    lines, rows = verdict_b(_plants(calm, _flight("smc-tuned", fail=np.arange(N) < 45)))
    assert rows[0]["verdict"] == "worse" and lines[1].endswith("**less robust**")


def test_claim_c_says_what_its_verdicts_say():
    exp = _flight("st-equivalent-tuned")
    (line,), rows = verdict_c(_plants(_flight("st-implicit-tuned", chatter=0.3), exp))
    assert "the implicit law **chatters less** and **tracks neither better nor worse" in line
    assert {r["candidate"] for r in rows} == {"st-implicit-tuned"}
    (line,), _ = verdict_c(_plants(_flight("st-implicit-tuned", chatter=_noise(0.3)), exp))
    assert "**chatters neither less nor more (not distinguishable)**" in line
    (line,), _ = verdict_c(_plants(_flight("st-implicit-tuned", chatter=3.0, itae=0.5), exp))
    assert "**chatters more** and **tracks better**" in line


def test_verdicts_json_rows_have_the_contracts_shape(tmp_path):
    pid = _flight("pid-tuned", fail=np.arange(N) < 20, diverged=np.arange(N) < 10)
    df = pd.concat([_flight("st-equivalent-tuned"), _flight("smc-tuned", chatter=2.0), pid])
    spec = _spec(["st-equivalent", "smc", "pid"])
    lines, rows = _verdicts(spec, Plants(df), flight_table(df))
    assert {r["verdict_id"] for r in rows} == {"a", "b"} and len(rows) == 3 + 2 * 2
    path = tmp_path / "verdicts.json"
    write_verdicts(rows, str(path))
    back = json.loads(path.read_text())
    for r in back:
        assert {"baseline", "statistic", "ratio", "ci95", "verdict"} <= set(r)
        assert len(r["ci95"]) == 2 and r["ci95"][0] <= r["ci95"][1] and r["verdict"] in VERDICTS
    assert back[0]["baseline"] == "smc-tuned" and back[0]["candidate"] == "st-equivalent-tuned"
    assert back[0]["statistic"] == "summed median chattering" and back[0]["verdict"] == "better"


def test_the_chatter_frequency_sentence_follows_the_table():
    def table(*hz, dt_ms=1.0):
        return pd.DataFrame({"dt_ctrl_ms": dt_ms, "phi.chatter_hz.median": list(hz)})

    near = chatter_frequency_lines(table(480.0, 450.0))
    assert "between 450 and 480 Hz; 2 of 2 within 20% of half the sampling rate (500 Hz)" in near[0]
    assert "0 of 2 within" in chatter_frequency_lines(table(230.0, 220.0))[0]
    # a sample time of 5 ms has its own half rate
    five = chatter_frequency_lines(table(95.0, dt_ms=5.0))
    assert "1 of 1 within 20% of half the sampling rate (100 Hz)" in five[0]


def _tuning(channels=tuple(CHANNELS), statistic="cvar", level=0.8):
    weights = {ch: {"ITAE": 10.0, "chattering": 1e-2} for ch in channels}
    return Tuning(
        channels=tuple(channels),
        weights=weights,
        statistic=statistic,
        cvar_level=level,
        stability_weight=0.0,
        samples=16,
        seed=41,
        heldout_samples=64,
        heldout_seed=4141,
        dt_ctrl=1e-3,
        T=0.2,
    )


def _spec(controllers, table_one=(), tuning=None):
    """A comparison spec of these controllers (its population a stand-in: T and seed)."""
    return CompareSpec(
        name="c",
        path="c.toml",
        population=SimpleNamespace(settings=SimpleNamespace(T=0.2), seed=2031),
        raw={},
        controllers=tuple(controllers),
        dt_ctrl=(1e-3,),
        tune_path="tune.toml",
        table_one=tuple(table_one),
        tuning=tuning or _tuning(),
    )


def test_a_claim_is_judged_only_when_its_flights_were_flown():
    df = pd.concat([_flight("st-equivalent-tuned"), _flight("pid-tuned")])
    lines, _ = _verdicts(_spec(["st-equivalent", "pid"]), Plants(df), flight_table(df))
    text = "\n".join(lines)
    assert "(a) *Super-twisting" not in text and "(c) *The implicit" not in text
    assert "(b) *Sliding mode is more robust" in text
    assert "not judged" in text and "(a) needs smc-tuned" in text
    assert "(c) needs st-implicit-tuned" in text
    # pid alone: nothing to compare it with
    df = _flight("pid-tuned")
    lines, rows = _verdicts(_spec(["pid"]), Plants(df), flight_table(df))
    text = "\n".join(lines)
    assert "(b) needs a tuned sliding-mode flight" in text and "(b) *Sliding" not in text
    assert rows == []


def test_verdicts_never_print_a_heading_without_lines():
    df = pd.concat([_flight(f) for f in ("st-equivalent-tuned", "smc-tuned", "pid-tuned")])
    lines, _ = _verdicts(_spec(["st-equivalent", "smc", "pid"]), Plants(df), flight_table(df))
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


def test_the_verdicts_sum_only_the_tuned_channels():
    # pid's z as smc's up to plant noise, its phi 100 times worse: summed over the four
    # channels smc is better; over z alone, the one tuned, not distinguishable
    phi_worse = np.ones((len(CHANNELS), N))
    phi_worse[CHANNELS.index("phi")] = 100.0
    df = pd.concat([_flight("pid-tuned", itae=phi_worse), _flight("smc-tuned", itae=_noise(0.2))])
    _, every = verdict_b(Plants(df))
    assert every[1]["statistic"] == "p95 of summed ITAE" and every[1]["verdict"] == "better"
    only_z = Plants(df, channels=("z",))
    _, rows = verdict_b(only_z)
    assert rows[1]["verdict"] == "not distinguishable"
    # the ratio over z alone: z's p95 ratio, by numpy
    by = {f: g.sort_values("sample")["z.ITAE"].to_numpy() for f, g in df.groupby("flight")}
    expected = np.quantile(by["smc-tuned"], 0.95) / np.quantile(by["pid-tuned"], 0.95)
    assert math.isclose(rows[1]["ratio"], expected, rel_tol=1e-12)
    assert "over the tuned channels (z; the others, at their default gains, are in no verdict" in (
        method_line(only_z)
    )
    assert "over the tuned channels (z, phi, theta, psi: all four, " in method_line(Plants(df))


def _J(df, weights):
    """Per-plant J of a flight's rows in plant order, by hand."""
    g = df.sort_values("sample")
    return sum(
        w * g[f"{ch}.{t}"].to_numpy() for ch, terms in weights.items() for t, w in terms.items()
    )


def test_did_tuning_help_follows_the_paired_objective():
    spec = _spec(["pid"])
    default = _flight("pid-default")
    better = _flight("pid-tuned", itae=0.5 * _noise(0.05), chatter=0.5)
    (line,), rows = tuning_lines(spec, _plants(better, default))
    assert line.startswith(
        "* pid (tuned against its default gains, `pid-default`): dt = 1 ms: CVaR 0.8 of J "
        "tuned/default = 0.49"
    )
    assert line.endswith("tuning **helped at 1 ms**")
    assert [(r["verdict_id"], r["candidate"], r["baseline"]) for r in rows] == [
        ("tuning", "pid-tuned", "pid-default")
    ] * 2
    # the ratio is the CVaR of J recomputed here: the mean of the worst 20 % of the plants
    weights, k = spec.tuning.weights, math.ceil(0.2 * N)
    cvar = [np.sort(_J(f, weights))[-k:].mean() for f in (better, default)]
    assert math.isclose(rows[0]["ratio"], cvar[0] / cvar[1], rel_tol=1e-12)
    (line,), _ = tuning_lines(spec, _plants(_flight("pid-tuned", itae=3.0), default))
    assert line.endswith("tuning **hurt at 1 ms**")
    same = _flight("pid-tuned", itae=_noise(0.3), chatter=_noise(0.3))
    (line,), rows = tuning_lines(spec, _plants(same, default))
    assert rows[0]["ci95"][0] < 1 < rows[0]["ci95"][1]
    assert line.endswith("tuning **made no distinguishable difference at 1 ms**")
    # a plant diverged under the tuned gains: its J infinite, and more plants not converged
    lost = _flight("pid-tuned", itae=0.5, diverged=np.arange(N) < 20)
    (line,), rows = tuning_lines(spec, _plants(lost, default))
    assert rows[0]["ratio"] == math.inf and [r["verdict"] for r in rows] == ["worse"] * 2
    assert "not-converged share tuned/default = inf" in line and line.endswith("**hurt at 1 ms**")


def test_did_tuning_help_weighs_what_the_tuning_weighed_and_says_each_sample_time():
    # tuned on z alone: a phi 100 times worse weighs nothing; at 2 ms z is worse
    spec = _spec(["smc"], table_one=["smc"], tuning=_tuning(channels=("z",), statistic="mean"))
    phi_worse = np.full((len(CHANNELS), N), 0.5)
    phi_worse[CHANNELS.index("phi")] = 100.0
    flights = [
        _flight("smc-tuned", itae=phi_worse, chatter=0.5),
        _flight("smc-tuned", dt=2e-3, itae=2.0),
        _flight("smc-table1"),
        _flight("smc-table1", dt=2e-3),
    ]
    (line,), rows = tuning_lines(spec, _plants(*flights))
    assert line.startswith("* smc (tuned against its Table I gains, `smc-table1`): dt = 1 ms:")
    assert "mean of J tuned/default = 0.5 " in line
    assert line.endswith("tuning **helped at 1 ms; hurt at 2 ms**")
    means = [_J(f, spec.tuning.weights).mean() for f in (flights[0], flights[2])]
    assert math.isclose(rows[0]["ratio"], means[0] / means[1], rel_tol=1e-12)
    assert [r["dt_ctrl_ms"] for r in rows] == [1.0, 1.0, 2.0, 2.0]
    assert "the tuning's objective, mean of J" in header(spec)
    assert "CVaR 0.8 of J" in header(_spec(["smc"]))
    # no untuned flight of pid: no line for it
    lines, _ = tuning_lines(_spec(["pid", "smc"], ["smc"]), _plants(*flights, _flight("pid-tuned")))
    assert [line.split(" (")[0] for line in lines] == ["* smc"]
