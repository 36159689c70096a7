"""The tuner's derivative-free baselines (CMA-ES, TPE) on a cheap objective, and the sentence
answering the target against CMA-ES. Nothing here runs a rollout: the true-law evaluation is
replaced by a quadratic of the log-gain offsets (tests/test_tuning.py flies them); the
target's paired comparisons are hand-made."""

import math

import numpy as np
import pytest

from jaxquad.paired import Paired, judge
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.tuning import baselines as tune_baselines
from jaxquad.tuning.baselines import cmaes_search, population_size, tpe_search
from jaxquad.tuning.heldout import cmaes_target
from jaxquad.tuning.objective import initial_log_gains

SEARCHES = [cmaes_search, tpe_search]


def _spec():
    return parse_tune_spec(
        {
            "law": "equivalent",
            "reference": "attitude",
            "T": 0.3,
            "x64": True,
            "seed": 3,
            "tune": {"channels": ["z", "phi"], "gains": ["lambda", "alpha"]},
            "objective": {"z": {"ITAE": 1.0}},
            "montecarlo": {
                "samples": 3,
                "fields": {
                    "plant.m": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}
                },
            },
        }
    )


#: the cheap objective's minimum, as log-gain offsets from the initial gains (inside the box)
OPTIMUM = np.array([0.7, -1.2, 0.4, 1.5])


@pytest.fixture
def calls(monkeypatch):
    """Replace the true-law evaluation by a quadratic of the offsets; record every call's
    gain sets. Candidates with offset[0] > 3 give NaN (as a run that produced NaN would)."""
    spec = _spec()
    log_g0 = initial_log_gains(spec)
    seen = []

    def fake(spec_, sets, plants, devices=None):
        assert spec_ is spec and len(plants["plant.m"]) == 3
        seen.append(np.array(sets))
        x = np.log(sets) - log_g0
        values = np.sum((x - OPTIMUM) ** 2, axis=1)
        return np.where(x[:, 0] > 3.0, np.nan, values)

    monkeypatch.setattr(tune_baselines, "evaluate", fake)
    plants = {"plant.m": np.array([0.9, 1.0, 1.1])}
    return spec, plants, seen


@pytest.mark.parametrize("search", SEARCHES)
@pytest.mark.parametrize("budget", [3, 302, 3 * 8 * 5])
def test_a_baseline_spends_the_budget_exactly_in_batches_of_one_shape(calls, search, budget):
    spec, plants, seen = calls
    res = search(spec, budget, plants, seed=1)
    candidates = budget // 3
    assert res.rollouts == 3 * candidates  # every candidate the budget buys, no more
    lam = population_size(len(spec.keys))
    assert lam == 8
    # one batch shape for every call (the last, shorter batch padded): one compiled program
    assert {s.shape for s in seen} == {(lam, 4)}
    assert len(seen) == math.ceil(candidates / lam) == len(res.best_so_far)
    # inside the random-search box, and the best is the best of what was evaluated
    box = np.log(spec.options.random_search_box)
    x = np.log(np.concatenate(seen)) - initial_log_gains(spec)
    assert np.all(np.abs(x) <= box + 1e-12)
    values = np.sum((x - OPTIMUM) ** 2, axis=1)
    assert res.objective == pytest.approx(values[x[:, 0] <= 3].min(), rel=1e-12)
    assert res.best_so_far == sorted(res.best_so_far, reverse=True)


@pytest.mark.parametrize("search", SEARCHES)
def test_a_baseline_is_reproducible_by_seed_and_finds_the_minimum(calls, search):
    spec, plants, _ = calls
    a = search(spec, 3 * 400, plants, seed=5)
    b = search(spec, 3 * 400, plants, seed=5)
    c = search(spec, 3 * 400, plants, seed=6)
    np.testing.assert_array_equal(a.gains, b.gains)
    assert a.best_so_far == b.best_so_far
    assert not np.array_equal(a.gains, c.gains)
    # 400 candidates in 4 dimensions: near the quadratic's minimum, far better than the
    # initial gains (objective 4.94 there) and than the first batch
    assert a.objective < 0.05 * float(np.sum(OPTIMUM**2)) and a.objective < a.best_so_far[0]
    x = np.log(a.gains) - initial_log_gains(spec)
    np.testing.assert_allclose(x, OPTIMUM, atol=0.3)


def test_cmaes_converges_on_a_quadratic(calls):
    # CMA-ES adapts its step size and covariance: on a bowl it converges, not just gets near
    spec, plants, _ = calls
    assert cmaes_search(spec, 3 * 400, plants, seed=5).objective < 1e-4


def test_a_budget_below_one_candidate_is_refused(calls):
    spec, plants, _ = calls
    with pytest.raises(ValueError, match="buys no candidate on 3 training plants"):
        cmaes_search(spec, 2, plants, seed=0)


def _pair(lo: float, hi: float, ratio: float) -> Paired:
    """A hand-made paired comparison tuned / CMA-ES over 64 plants, its verdict judged."""
    return Paired("CMA-ES", "mean", ratio, (lo, hi), judge(lo, hi), 64)


def test_the_target_sentence_is_decided_by_the_paired_verdict():
    better, covers, worse = _pair(0.7, 0.9, 0.8), _pair(0.99, 1.01, 1.002), _pair(1.1, 1.3, 1.2)
    cma = [(0.05, 1280, better), (0.03, 3840, covers), (0.02, 12800, worse)]  # 1x, 3x, 10x
    # judged at 3x, the fewest rollouts that are at least three times the tuner's: +0.2 %
    # whose interval covers 1 is not ranked, it is not distinguishable, and the target met
    met = cmaes_target(0.03006, 1280, cma)
    assert met.startswith("Target met: with 1280 rollouts (1/3 of CMA-ES's 3840) the tuned gains")
    assert "reach CMA-ES's held-out objective (not distinguishable from it)" in met
    assert "(95 % CI 0.99-1.01 over 64 plants): not distinguishable" in met
    assert "+0.2%" not in met
    assert "With 1280 rollouts CMA-ES reached 0.05; the tuned gains (1280 rollouts) " in met
    assert "against it: ratio 0.8 (95 % CI 0.7-0.9 over 64 plants): better" in met
    assert "With 12800 rollouts CMA-ES reached 0.02;" in met and "1.3 over 64 plants): worse" in met
    # the same numbers with an interval above 1 at 3x: not met; below 1: met, beaten
    short = cmaes_target(0.036, 1280, [(0.03, 3840, worse)])
    assert short.startswith("Target not met: with 1280 rollouts (1/3 of CMA-ES's 3840)")
    assert "fall short of CMA-ES's held-out objective: 0.036 vs 0.03, paired ratio 1.2" in short
    beat = cmaes_target(0.025, 1280, [(0.03, 3840, better)])
    assert beat.startswith("Target met") and "beat CMA-ES's held-out objective" in beat
    # without a 3x run, the next larger one judges; 3839 is not three times 1280
    only = [(0.02, 3839, worse), (0.04, 12800, covers)]
    assert cmaes_target(0.03, 1280, only).startswith(
        "Target met: with 1280 rollouts (1/10 of CMA-ES's 12800)"
    )
    # a run that produced no finite objective judges nothing
    assert cmaes_target(0.03, 1280, [(math.inf, 3840, worse), (0.04, 12800, better)]).startswith(
        "Target met: with 1280 rollouts (1/10"
    )
    none = cmaes_target(0.04, 1280, [(0.02, 1280, worse)])
    assert none.startswith("No CMA-ES run had at least three times the tuner's 1280 rollouts")
    assert "against it: ratio 1.2 (95 % CI 1.1-1.3 over 64 plants): worse" in none
