"""jaxquad falsify at the handful of runs it makes: the methods' verdict is the two-sided exact
sign test over the paired runs (its p against the binomial distribution summed by hand), no
verdict below the 6 untied runs that test needs (and the summary says how many to make), the
bootstrap ratio kept as a description only; and the worst variant whose replay alone does not
score the table's J, with the spread of its J under 1-ulp moves of its box values."""

import json
import math
import shlex

import numpy as np
import pandas as pd
import pytest

from jaxquad import paired
from jaxquad.reports.falsify import _verdict, compare_runs, replay_note, write_report
from jaxquad.studies import falsify as study
from jaxquad.studies.falsify_spec import parse_falsify_spec


def _two_sided(k: int, n: int) -> float:
    """The two-sided sign-test p of k of n under a fair coin, summed from the binomial
    coefficients (both tails: the outcomes as far from n/2 as k or farther)."""
    tail = sum(math.comb(n, i) for i in range(min(k, n - k) + 1)) / 2**n
    return min(1.0, 2.0 * tail)


def _runs(gradient, montecarlo):
    """A falsify table with one kept row per run: each run's worst J per method."""
    rows = [("gradient", r, j) for r, j in enumerate(gradient)]
    rows += [("montecarlo", r, j) for r, j in enumerate(montecarlo)]
    return pd.DataFrame(rows, columns=["method", "repeat", "J"])


@pytest.mark.parametrize("k, n", [(0, 5), (5, 5), (6, 6), (8, 8), (7, 8), (6, 8), (3, 7), (1, 1)])
def test_the_sign_tests_p_is_the_binomial_tail_summed_by_hand(k, n):
    c = np.r_[np.full(k, 2.0), np.full(n - k, 0.5)]
    got = paired.sign_test(c, np.ones(n), higher_is_better=True)
    assert got["p"] == pytest.approx(_two_sided(k, n), rel=1e-12)
    assert (got["better"], got["worse"], got["ties"], got["untied"]) == (k, n - k, 0, n)
    # 2/2^6 = 0.031 < 0.05 <= 2/2^5 = 0.0625: six untied pairs are the fewest that can decide
    assert got["needed"] == 6
    want = "not distinguishable"
    if _two_sided(k, n) < 0.05:
        want = "better" if 2 * k > n else "worse"
    assert got["verdict"] == want
    # lower is better: the same pairs, the other way round
    low = paired.sign_test(c, np.ones(n))
    assert (low["better"], low["worse"]) == (n - k, k) and low["p"] == got["p"]


def test_the_sign_test_drops_ties_and_refuses_bad_input():
    got = paired.sign_test([1.0, 1.0, 2.0, 3.0], [1.0, 1.0, 1.0, 1.0], higher_is_better=True)
    assert (got["ties"], got["untied"], got["better"]) == (2, 2, 2)
    assert got["p"] == pytest.approx(_two_sided(2, 2))
    none = paired.sign_test([1.0, 2.0], [1.0, 2.0])
    assert none["untied"] == 0 and none["p"] == 1.0 and none["verdict"] == "not distinguishable"
    assert paired.sign_test([1.0], [0.0], level=0.99)["needed"] == 8  # 2/2^8 < 0.01 <= 2/2^7
    with pytest.raises(ValueError, match="level: value 1.5 is out of range"):
        paired.sign_test([1.0], [0.0], level=1.5)
    with pytest.raises(ValueError, match="not one"):
        paired.sign_test([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="NaN"):
        paired.sign_test([np.nan], [1.0])


def test_five_runs_all_one_way_are_not_distinguishable_and_the_summary_says_why():
    mc = 0.7 + np.random.default_rng(5).normal(0.0, 0.01, size=5)
    for g, direction in ((1.2 * mc, "above"), (0.8 * mc, "below")):
        (line,) = _verdict(_runs(g, mc))
        assert line.endswith("**not distinguishable**"), line
        assert f"p = {_two_sided(0, 5):.3g}" in line  # 2/32 = 0.0625
        assert (
            "5 runs: no exact paired test (sign or signed-rank) over 5 runs can reach 95 %" in line
        )
        assert "raise `[falsify] repeats` to 6 or more" in line
        assert "descriptive only" in line
        wins = 5 if direction == "above" else 0
        assert f"above Monte Carlo's in {wins} of 5 runs" in line
    # what the bootstrap alone would have called: its interval excludes 1 over five runs
    c = compare_runs(_runs(1.2 * mc, mc), "gradient", "montecarlo")
    assert c.ratio.ci95[0] > 1.0 and c.ratio.verdict == "better"
    assert c.verdict == "not distinguishable"


def test_eight_runs_all_one_way_decide_and_mixed_runs_do_not():
    mc = 0.7 + np.random.default_rng(6).normal(0.0, 0.01, size=8)
    (line,) = _verdict(_runs(1.2 * mc, mc))
    assert line.endswith("**better: it finds worse cases**")
    assert f"p = {_two_sided(8, 8):.3g}" in line and "can reach 95 %" not in line
    (line,) = _verdict(_runs(0.8 * mc, mc))
    assert line.endswith("**worse: it finds milder worst cases**")
    # 7 of 8 above: p = 2 * 9/256 = 0.07, not below 0.05
    g = np.where(np.arange(8) == 3, 0.9 * mc, 1.2 * mc)
    (line,) = _verdict(_runs(g, mc))
    assert f"p = {_two_sided(7, 8):.3g}" in line and line.endswith("**not distinguishable**")
    assert "in 7 of 8 runs" in line and "can reach 95 %" not in line  # enough runs, no verdict


def test_tied_runs_are_dropped_and_the_runs_to_add_count_them():
    # the gradient's screen is Monte Carlo's: a gradient that never moves ties its run
    mc = np.array([0.70, 0.71, 0.69, 0.72, 0.70, 0.73, 0.68, 0.71])
    g = mc.copy()
    g[:5] *= 1.3
    (line,) = _verdict(_runs(g, mc))
    assert "in 5 of 8 runs, equal in 3" in line
    assert f"over the 5 run(s) that differ: p = {_two_sided(5, 5):.3g}" in line
    assert "5 untied runs of 8: no exact paired test" in line
    assert "raise `[falsify] repeats` to 9 or more" in line  # 3 ties + the 6 the test needs
    assert line.endswith("**not distinguishable**")


def test_the_replay_note_reads_the_nudged_flights():
    nudged = [5.0, 4.25, 6.25, 5.5]
    note = replay_note(7.86, 5.53, nudged)
    assert "4 flights of this variant" in note
    assert f"J = 4.25 to 6.25 (median {np.median(nudged):.6g})" in note
    assert "The table's 7.86 lies above every one of them, the replay's 5.53 within" in note
    assert "keeps the luckiest rounding" in note
    assert f"into {2.0 / 6.25:.2g} of J (the spread over the largest)" in note
    note = replay_note(5.2, 7.0, nudged)
    assert "lies within them, the replay's 7 outside" in note and "luckiest" not in note
    note = replay_note(1.0, 1.1, [2.0, 2.0])
    assert "they agree to 1e-06, so rounding does not move this flight's J" in note


def _raw(controller: str, T: float) -> dict:
    return {
        "name": "fz",
        "controller": controller,
        "T": T,
        "x64": True,
        "seed": 4,
        "falsify": {"budget": 16, "screen": 8, "starts": 2, "repeats": 1},
        "objective": {"z": {"ITAE": 1.0}, "phi": {"ITAE": 10.0}},
        "box": {
            "plant.m": {"low": 0.7, "high": 1.3, "relative": True},
            "disturbance.fz.const": {"low": -1.0, "high": 1.0},
        },
    }


def test_true_scores_are_float64_under_x64_and_nudges_move_one_ulp(monkeypatch):
    spec = parse_falsify_spec(_raw("st-equivalent", 0.3))
    values = {"plant.m": np.array([0.45, 0.6]), "disturbance.fz.const": np.array([0.3, 0.0])}
    J, result = study.true_scores(spec, values)
    cols = result.columns()
    by_hand = np.asarray(cols["z.ITAE"], np.float64) + 10.0 * np.asarray(cols["phi.ITAE"])
    assert J.dtype == np.float64
    np.testing.assert_allclose(J, by_hand, rtol=1e-13)  # float32 would be ~1e-7 off
    # a smooth flight: one ulp in each box value moves J by no more than rounding
    one = {"plant.m": 0.45, "disturbance.fz.const": 0.3}
    nudged = study.nudged_scores(spec, one, n=4)
    np.testing.assert_allclose(nudged, J[0], rtol=1e-9)
    # what the nudges fly: every value one step to a neighbouring float64, within the box
    seen = {}
    monkeypatch.setattr(study, "true_scores", lambda spec, v: (seen.update(v) or np.zeros(4), None))
    study.nudged_scores(spec, {"plant.m": 0.45, "disturbance.fz.const": 1.0}, n=4)
    m, f = seen["plant.m"], seen["disturbance.fz.const"]
    assert set(m) <= {np.nextafter(0.45, 1.0), np.nextafter(0.45, 0.0)} and len(set(m)) == 2
    assert set(f) <= {1.0, np.nextafter(1.0, 0.0)}  # the box's edge: never past it
    with pytest.raises(ValueError, match="n: value 0 is out of range"):
        study.nudged_scores(spec, one, n=0)


def test_a_chattering_worst_case_that_replays_to_another_j_is_explained(tmp_path, capsys):
    from jaxquad.cli import main

    spec = parse_falsify_spec(_raw("st-paper", 0.3))
    df = study.falsify(spec, methods=["montecarlo"], progress=lambda line: None)
    worst = df.loc[df["J"].idxmax()]
    values = {k: float(worst[k]) for k in spec.keys}
    # the table's values in the table's (batch) program give its J to the last bit: the
    # line's parameters are the row's
    again, _ = study.true_scores(spec, {k: np.array([v]) for k, v in values.items()})
    assert again[0] == worst["J"]
    text = open(write_report(spec, df, str(tmp_path / "out"))).read()
    line = text.split("```\n")[1].strip()
    capsys.readouterr()
    main([*shlex.split(line)[1:], "--json"])
    got = json.loads(capsys.readouterr().out)["metrics"]
    alone = got["z"]["ITAE"] + 10.0 * got["phi"]["ITAE"]  # the spec's objective, by hand
    assert f"Replayed alone it scores J = {alone:.6g} (table: {worst['J']:.6g})" in text
    if abs(alone - worst["J"]) <= 1e-6 * worst["J"]:
        assert "flights of this variant" not in text
    else:  # the paper law's sign(sigma) amplifies the batch's and the single run's rounding
        assert "8 flights of this variant in one batch, each box value moved by one unit" in text
        assert "rounding alone moves it across at least that spread" in text
