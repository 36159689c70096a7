"""The paired comparison (:mod:`jaxquad.paired`) against what it must be: identical gain sets
are not distinguishable with ratio 1 exactly, a clear shift is better or worse, swapping the
two inverts the ratio and its interval, and the interval agrees with an independent
numpy bootstrap of the same statistic over resampled plants."""

import math

import numpy as np
import pytest

from jaxquad import paired
from jaxquad.paired import cvar, judge, mean, paired_ratio, quantile


def _plants(n=64, seed=0):
    return np.random.default_rng(seed).lognormal(0.0, 0.5, n)


def test_identical_sets_are_not_distinguishable_with_ratio_one():
    x = _plants()
    p = paired_ratio(x, x.copy(), mean, "mean", baseline="initial")
    assert (p.ratio, p.ci95, p.verdict) == (1.0, (1.0, 1.0), "not distinguishable")
    assert p.as_dict() == {
        "baseline": "initial",
        "statistic": "mean",
        "ratio": 1.0,
        "ci95": [1.0, 1.0],
        "verdict": "not distinguishable",
    }


def test_a_clear_shift_is_better_and_swapped_it_is_worse_with_the_inverted_interval():
    x = _plants()
    noise = np.random.default_rng(1).normal(0.0, 0.02, x.size)
    y = x * (0.8 + noise)  # 20 % lower on every plant, a little noise
    p = paired_ratio(y, x, cvar(0.9), "cvar 0.9")
    q = paired_ratio(x, y, cvar(0.9), "cvar 0.9")
    assert p.verdict == "better" and q.verdict == "worse"
    assert p.ci95[1] < 1 < q.ci95[0]
    assert q.ratio == pytest.approx(1 / p.ratio, rel=1e-12)
    assert q.ci95 == pytest.approx((1 / p.ci95[1], 1 / p.ci95[0]), rel=1e-9)


def test_noise_on_common_plants_is_not_distinguishable_and_the_text_says_so():
    x = _plants(64)
    y = x * np.random.default_rng(2).normal(1.0, 0.05, x.size)  # no shift, 5 % noise
    p = paired_ratio(y, x, mean, "mean", baseline="random search")
    assert p.ci95[0] < 1 < p.ci95[1] and p.verdict == "not distinguishable"
    assert p.text().endswith("over 64 plants): not distinguishable")


def test_the_interval_agrees_with_an_independent_numpy_bootstrap():
    x = _plants(80, 3)
    y = x * np.random.default_rng(4).normal(0.95, 0.05, x.size)
    p = paired_ratio(y, x, mean, "mean")
    rng = np.random.default_rng(5)
    idx = rng.integers(0, x.size, (20000, x.size))
    r = y[idx].mean(axis=1) / x[idx].mean(axis=1)
    lo, hi = np.percentile(r, [2.5, 97.5])
    assert p.ratio == pytest.approx(y.mean() / x.mean(), rel=1e-12)
    # two Monte Carlo estimates of the same percentiles: agree to well within the width
    width = hi - lo
    assert abs(p.ci95[0] - lo) < 0.1 * width and abs(p.ci95[1] - hi) < 0.1 * width


def test_channels_summed_per_plant_before_the_quantile():
    rng = np.random.default_rng(6)
    ref = rng.lognormal(0.0, 0.3, (4, 50))
    cand = ref.copy()
    cand[0] *= 0.5  # one channel halved: the summed statistic falls
    p = paired_ratio(cand, ref, quantile(0.95, summed=True), "p95 of summed ITAE")
    expect = np.quantile(cand.sum(axis=0), 0.95) / np.quantile(ref.sum(axis=0), 0.95)
    assert p.ratio == pytest.approx(expect, rel=1e-12) and p.verdict == "better"


def test_infinite_costs_and_bad_input():
    x = _plants(20)
    y = x.copy()
    y[:6] = math.inf  # six diverged plants: almost every resample holds one (1 - 0.7^20)
    p = paired_ratio(y, x, cvar(0.9), "cvar 0.9")
    assert p.ratio == math.inf and p.verdict == "worse"
    with pytest.raises(ValueError, match="NaN"):
        paired_ratio(np.array([1.0, np.nan]), np.array([1.0, 1.0]), mean, "mean")
    with pytest.raises(ValueError, match="not the same plants"):
        paired_ratio(np.ones(3), np.ones(4), mean, "mean")


@pytest.mark.parametrize(
    "lo, hi, higher, verdict",
    [
        (0.9, 0.99, False, "better"),
        (1.01, 1.2, False, "worse"),
        (0.9, 1.0, False, "not distinguishable"),
        (0.9, 0.99, True, "worse"),
        (1.0, 1.0, False, "not distinguishable"),
    ],
)
def test_the_verdict_of_an_interval(lo, hi, higher, verdict):
    assert judge(lo, hi, higher) == verdict and verdict in paired.VERDICTS


def test_a_quantile_between_two_infinite_costs_is_infinite_and_the_worst_plant_counts():
    x = np.array([1.0, 2.0, 3.0, np.inf, np.inf])
    assert paired.quantile(0.95)(x) == np.inf and paired.quantile(0.5)(x) == 3.0
    assert paired.worst(x[:3]) == 3.0
    y = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    p = paired_ratio(x, y, quantile(0.95), "p95")
    assert p.ratio == math.inf


@pytest.mark.parametrize("q", [0.0, 0.25, 0.5, 0.9, 0.95, 1.0])
def test_the_quantile_equals_numpys_on_finite_costs(q):
    x = np.random.default_rng(9).lognormal(size=(3, 7, 41))
    np.testing.assert_allclose(quantile(q)(x, axis=-1), np.quantile(x, q, axis=-1), rtol=1e-12)
    np.testing.assert_allclose(
        quantile(q, summed=True)(x, axis=-1), np.quantile(x.sum(axis=0), q, axis=-1), rtol=1e-12
    )
