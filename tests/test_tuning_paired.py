"""The tuning summary's comparisons are paired and decided by their verdicts: hand-made
per-plant held-out costs (no rollout) whose intervals cover 1 make every sentence say `not
distinguishable`; the same rows moved clear of 1 flip each sentence to better or worse. The
pairs' point ratios are those of the reported held-out objectives (computed apart, with the
tuner's own statistic), and ``tuning.json`` holds them as ``comparison.paired``."""

import dataclasses
import json

import numpy as np
import pytest
from tiny_tuning import tiny_tune_raw

from jaxquad.spec.tune import parse_tune_spec
from jaxquad.tuning.comparison import judged
from jaxquad.tuning.heldout import _Sets
from jaxquad.tuning.objective import robust_statistic
from jaxquad.tuning.record import load_tuning, save_tuning
from jaxquad.tuning.result import TuneResult

#: Held-out plants of the hand-made rows.
N = 64
#: The rows (label, rollouts) of a comparison with every baseline; the tuner spent 18.
ROWS = [
    ("initial (spec/Table I) gains", 0),
    ("tuned gains", 18),
    ("random search, 18 rollouts", 18),
    ("random search, 180 rollouts", 180),
    ("CMA-ES, 18 rollouts", 18),
    ("CMA-ES, 54 rollouts", 54),
    ("CMA-ES, 180 rollouts", 180),
    ("CMA-ES, equal wall time (20 rollouts)", 20),
    ("TPE (optuna), 18 rollouts", 18),
    ("TPE (optuna), 54 rollouts", 54),
]
RANDOM, CMA3 = 2, 5  # random search at the tuner's budget; CMA-ES at 3x (the target's)


def _spec(statistic: str = "mean"):
    return parse_tune_spec(tiny_tune_raw(statistic=statistic, cvar_level=0.8))


def _tuned() -> np.ndarray:
    return 1.0 + 0.5 * np.random.default_rng(4).uniform(size=N)


def noisy(t: np.ndarray, ratio: float, statistic=np.mean) -> np.ndarray:
    """Costs that differ from ``t`` by +/-5 % plant by plant (alternating), scaled so that
    statistic(t) / statistic(them) is ``ratio``: a 95 % interval far wider than ratio - 1."""
    b = t * (1 + 0.05 * np.where(np.arange(len(t)) % 2, 1.0, -1.0))
    return b * statistic(t) / statistic(b) / ratio


def _comparison(spec, rows: dict, statistic=np.mean, spread=None):
    """judged() of the hand-made costs: the tuned row ``_tuned()``, every row ``i`` in
    ``rows`` given as a ratio tuned / it (``("noise", r)``: :func:`noisy`; a number r:
    exactly tuned / r on every plant), every other row 1.5x the tuned costs."""
    t = _tuned()
    per = []
    for i in range(len(ROWS)):
        r = rows.get(i, 1 / 1.5)
        if i == 1:
            per.append(t)
        elif isinstance(r, tuple):
            per.append(noisy(t, r[1], statistic))
        else:
            per.append(t / r)
    labels = [lab for lab, _ in ROWS]
    gains = [np.array([60.0, 1.0, 15.0, 5.0]) * (1 + 0.1 * i) for i in range(len(ROWS))]
    wall = [0.0, 10.0, 1.0, 9.0, 2.0, 20.0, 60.0, 10.5, 4.0, 30.0]
    sets = _Sets(labels, gains, [r for _, r in ROWS], wall)
    history = [
        {"step": k, "objective": 1.0, "true_objective": 1.0, "grad_norm": 0.1} for k in range(3)
    ]
    result = TuneResult(list(spec.keys), gains[1], history, rollouts=18, wall_s=10.0)
    return result, judged(spec, result, sets, np.array(per), spread=spread)


def _summary(tmp_path, spec, result, held) -> str:
    from jaxquad.reports.tuning import write_summary

    write_summary(spec, result, held, str(tmp_path / "summary.md"))
    return (tmp_path / "summary.md").read_text()


def test_intervals_that_cover_1_are_not_distinguishable_in_every_sentence(tmp_path):
    spec = _spec()
    # +0.2 % against random search and CMA-ES at 3x, well inside the plants' noise
    result, held = _comparison(spec, {0: 0.5, RANDOM: ("noise", 1.002), CMA3: ("noise", 1.002)})
    pairs = {p["baseline"]: p for p in held.paired}
    for i in (RANDOM, CMA3):
        p = pairs[ROWS[i][0]]
        assert p["verdict"] == "not distinguishable" and p["ci95"][0] < 1 < p["ci95"][1]
        assert p["ratio"] == pytest.approx(1.002, rel=1e-12)
    text = _summary(tmp_path, spec, result, held)
    assert "Target met: with 18 rollouts (1/3 of CMA-ES's 54) the tuned gains reach" in text
    assert "(not distinguishable from it)" in text and "Target not met" not in text
    assert "+0.2%" not in held.target
    assert "Target met (equal wall time)" in held.wall_target
    assert "not distinguishable from the best baseline" in held.wall_target
    assert "The tuned gains are not distinguishable from random search" in text
    assert "Verdict: the tuned gains beat" not in text
    # the paired table: every row with its interval and verdict
    assert "## Paired comparisons" in text and "over that set's" in text
    for p in held.paired:
        lo, hi = p["ci95"]
        assert (
            f"| {p['baseline']} | {p['ratio']:.4g} | {lo:.4g}-{hi:.4g} | {p['verdict']} |" in text
        )


def test_intervals_clear_of_1_flip_the_sentences(tmp_path):
    spec = _spec()
    # tuned 20 % worse than CMA-ES at 3x on every plant, 30 % better than random search
    result, held = _comparison(spec, {0: 0.5, RANDOM: 1 / 1.3, CMA3: 1.2})
    pairs = {p["baseline"]: p for p in held.paired}
    assert (
        pairs[ROWS[CMA3][0]]["verdict"] == "worse" and pairs[ROWS[RANDOM][0]]["verdict"] == "better"
    )
    assert pairs[ROWS[CMA3][0]]["ci95"] == pytest.approx([1.2, 1.2], rel=1e-12)  # exact
    text = _summary(tmp_path, spec, result, held)
    assert (
        "Target not met: with 18 rollouts (1/3 of CMA-ES's 54) the tuned gains fall short" in text
    )
    assert "Target not met (equal wall time)" in text and "not within 5%" in held.wall_target
    assert "Verdict: the tuned gains beat the initial gains and random search" in text
    assert "against random search, 18 rollouts: ratio 0.7692 (95 % CI 0.7692-0.7692" in text
    assert "not distinguishable" not in held.target + held.wall_target + " ".join(held.warnings)
    # and beating CMA-ES at 3x on every plant meets the target
    _, beat = _comparison(spec, {0: 0.5, RANDOM: 1 / 1.3, CMA3: 1 / 1.25})
    assert (
        beat.target.startswith("Target met") and "beat CMA-ES's held-out objective" in beat.target
    )
    # worse than the initial gains: the warning says so, with its interval
    _, lost = _comparison(spec, {0: 1.1, RANDOM: 1 / 1.3})
    assert lost.warnings[0].startswith("The tuner did not improve on the initial gains")
    assert "are worse than them" in lost.warnings[0]


def test_the_pairs_use_the_tuners_statistic_so_ratios_match_the_reported_objectives():
    spec = _spec("cvar")
    # a tail heavier than the body: CVaR 0.8 and the mean give different ratios
    result, held = _comparison(spec, {RANDOM: ("noise", 0.9)})
    per = np.asarray(held.heldout_per_plant)
    for p in held.paired:
        j = [lab for lab, _ in ROWS].index(p["baseline"])
        want = float(robust_statistic(per[1], "cvar", 0.8) / robust_statistic(per[j], "cvar", 0.8))
        assert p["statistic"] == "cvar 0.8" and p["ratio"] == pytest.approx(want, rel=1e-12)
        v = held.heldout_objective
        assert p["ratio"] == pytest.approx(v[1] / v[j], rel=1e-12)
    noise = [p for p in held.paired if p["baseline"] == ROWS[RANDOM][0]][0]
    assert abs(noise["ratio"] - 0.9) > 1e-3  # 0.9 is the mean's ratio: another statistic
    k = int(np.ceil(0.2 * N))  # the worst ceil((1 - level) n) plants, counted apart
    tail = np.mean(np.sort(per[1])[-k:])
    assert held.heldout_objective[1] == pytest.approx(tail, rel=1e-12)


def test_one_seed_rows_say_so_and_tuning_json_holds_the_pairs(tmp_path):
    spec = _spec()
    labels = [lab for lab, _ in ROWS]
    one = {lab: [1.0] for lab in labels[2:]}
    result, held = _comparison(spec, {0: 0.5}, spread=one)
    text = _summary(tmp_path, spec, result, held)
    assert text.count("| one seed |") == len(labels) - 2
    assert "`jaxquad tune --seeds K` runs K seeds" in text
    path = tmp_path / "tuning.json"
    save_tuning(str(path), result, held)
    rows = json.loads(path.read_text())["comparison"]["paired"]
    assert [r["baseline"] for r in rows] == [labels[0], *labels[2:]]
    for r in rows:
        assert set(r) == {"baseline", "statistic", "ratio", "ci95", "verdict"}
        assert len(r["ci95"]) == 2 and r["verdict"] in ("better", "worse", "not distinguishable")
    _, back = load_tuning(str(path))
    assert back.paired == held.paired and back.seed_spread == one
    # three seeds: their range and median
    spread = {lab: [0.9, 0.7, 0.8] for lab in labels[2:]}
    _, many = _comparison(spec, {0: 0.5}, spread=spread)
    many = dataclasses.replace(many, seeds=3)
    text = _summary(tmp_path, spec, result, many)
    assert "| 3 seeds: 0.7-0.9 (median 0.8) |" in text
    assert "every stochastic search ran 3 seeds" in text


@pytest.mark.parametrize(
    "options, drawn",
    [
        ({}, False),  # the plain gradient from the initial gains: no random draw
        ({"init_candidates": 4}, True),  # a multi-start's random candidates
        ({"method": "multistart"}, True),  # a scrambled Sobol screen
        ({"method": "sep-cmaes"}, True),
        ({"method": "tpe-cmaes"}, True),
    ],
)
def test_only_a_tuner_that_draws_at_random_runs_more_seeds(options, drawn):
    from jaxquad.tuning.heldout import _stochastic_rows, stochastic_tuner

    spec = parse_tune_spec(tiny_tune_raw(**options))
    assert stochastic_tuner(spec) is drawn
    labels = [lab for lab, _ in ROWS]
    sets = _Sets(labels, [None] * len(labels), [0] * len(labels), [0.0] * len(labels))
    assert _stochastic_rows(spec, sets) == [1] * drawn + list(range(2, len(labels)))


@pytest.mark.parametrize(
    "ratio, head",
    [
        (1.1, "Goal met"),
        (1.4, "Goal not met"),
        (("noise", 1.25), "Goal not decided by these plants"),
    ],
)
def test_a_gradient_methods_goal_is_decided_by_the_pair_against_sep_cmaes(tmp_path, ratio, head):
    # the tuned gains against sep-CMA-ES given the tuner's wall time: an interval wholly
    # at or below 1.25 meets the goal, wholly above misses it, one across 1.25 decides
    # nothing; without that row (a derivative-free tuner) there is no such sentence
    spec = _spec()
    rows = ROWS[:8] + [("sep-CMA-ES, equal wall time (30 rollouts)", 30)] + ROWS[8:]
    t = _tuned()
    per = [t / 0.5, t] + [t * 1.5] * (len(rows) - 2)
    per[8] = noisy(t, ratio[1]) if isinstance(ratio, tuple) else t / ratio
    gains = [np.array([60.0, 1.0, 15.0, 5.0]) * (1 + 0.1 * i) for i in range(len(rows))]
    wall = [0.0, 10.0, 1.0, 9.0, 2.0, 20.0, 60.0, 10.5, 10.4, 4.0, 30.0]
    sets = _Sets([lab for lab, _ in rows], gains, [r for _, r in rows], wall)
    result = TuneResult(list(spec.keys), gains[1], [], rollouts=18, wall_s=10.0)
    held = judged(spec, result, sets, np.array(per))
    pair = next(p for p in held.paired if p["baseline"] == rows[8][0])
    lo, hi = pair["ci95"]
    assert held.gradient_goal.startswith(head + " (a gradient method within 1.25x")
    assert f"ratio {pair['ratio']:.4g} (95 % CI {lo:.4g}-{hi:.4g}" in held.gradient_goal
    assert "in the same 10.0 s" in held.gradient_goal
    if head == "Goal not decided by these plants":
        assert lo <= 1.25 < hi
    assert held.gradient_goal in _summary(tmp_path, spec, result, held)
    _, plain = _comparison(spec, {0: 0.5})
    assert plain.gradient_goal == ""
