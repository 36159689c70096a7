"""The paired comparison of two gain sets, controllers or methods flown on the same plants:
a 95 % percentile-bootstrap interval over the plants of the ratio candidate statistic /
reference statistic, and its verdict (:func:`paired_ratio` -> :class:`Paired`).

The resampling is :func:`scipy.stats.bootstrap` with ``paired=True`` (a resample draws plants,
each with both its values, so what the two sets share on a plant cancels) and
``vectorized=True``; the statistic is recomputed in every resample, and the seed is fixed
(:data:`SEED`), so a report reproduces to the last digit. A statistic is a function
``f(x, axis)`` reducing the plant axis: :func:`mean`, :func:`cvar`, :func:`quantile`, :func:`worst`
and :func:`failure_rate` below, or any numpy reduction that takes ``axis``.

A root module (as :mod:`jaxquad.portable`): the tuner (:mod:`jaxquad.tuning`), the studies
and the reports all judge comparisons with it, and it imports nothing of jaxquad.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import stats

#: The bootstrap's seed: the same data give the same interval.
SEED = 20_240_040
#: Resamples per interval (scipy's default).
RESAMPLES = 9999
#: At most this many resampled values (plants x resamples x channels) in memory at once.
BATCH_VALUES = 4_000_000
#: The three verdicts, for a statistic where lower is better (for ``higher_is_better``,
#: ``better`` still means the candidate is the better one).
VERDICTS = ("better", "worse", "not distinguishable")

Statistic = Callable[..., np.ndarray]


@dataclass(frozen=True)
class Paired:
    """One paired comparison (:func:`paired_ratio`).

    Attributes:
        baseline: what the candidate was compared against (a label).
        statistic: the statistic's name (e.g. ``"cvar 0.9"``, ``"p95 of summed ITAE"``).
        ratio: candidate statistic / reference statistic on all plants (dimensionless; 1 for
            two zero or two infinite statistics, inf for a zero reference only).
        ci95: (lo, hi), the 95 % percentile-bootstrap interval of the ratio over plants;
            (0, inf) with fewer than two plants (nothing to resample).
        verdict: ``better``, ``worse`` or ``not distinguishable`` (:func:`judge`).
        plants: the number of common plants.
    """

    baseline: str
    statistic: str
    ratio: float
    ci95: tuple[float, float]
    verdict: str
    plants: int

    def as_dict(self) -> dict:
        """The JSON row: ``{baseline, statistic, ratio, ci95: [lo, hi], verdict}``."""
        return {
            "baseline": self.baseline,
            "statistic": self.statistic,
            "ratio": self.ratio,
            "ci95": [self.ci95[0], self.ci95[1]],
            "verdict": self.verdict,
        }

    def text(self) -> str:
        """``ratio 0.998 (95 % CI 0.990-1.006 over 64 plants): not distinguishable``."""
        lo, hi = self.ci95
        return (
            f"ratio {_num(self.ratio)} (95 % CI {_num(lo)}-{_num(hi)} over {self.plants} "
            f"plants): {self.verdict}"
        )


def _num(x: float) -> str:
    return f"{x:.4g}" if math.isfinite(x) else "inf"


def judge(lo: float, hi: float, higher_is_better: bool = False) -> str:
    """The verdict of an interval of candidate / reference: ``better`` when it lies wholly
    on the candidate's good side of 1, ``worse`` on the other, else ``not distinguishable``
    (an interval that touches or covers 1, or collapsed onto it)."""
    if hi < 1:
        return "worse" if higher_is_better else "better"
    if lo > 1:
        return "better" if higher_is_better else "worse"
    return "not distinguishable"


def ratio(num, den) -> np.ndarray:
    """num / den elementwise for non-negative statistics, with no NaN: 1 where both are
    equal (two zeros, two infinities), inf for a positive over zero, 0 for a finite over
    inf."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = num / den
    return np.where(num == den, 1.0, out)


def paired_ratio(
    candidate,
    reference,
    statistic: Statistic,
    name: str,
    baseline: str = "",
    higher_is_better: bool = False,
    resamples: int = RESAMPLES,
    seed: int = SEED,
) -> Paired:
    """The candidate's ``statistic`` over the reference's, paired over common plants.

    Args:
        candidate, reference: per-plant values, shape (n,) or (C, n) (C channels first,
            plants last), plant i of one the same plant as plant i of the other; non-negative
            (inf allowed, e.g. a diverged flight's cost), never NaN.
        statistic: ``f(x, axis)`` -> the statistic with the plant axis ``axis`` reduced (and
            any channel axis 0 too): for x of shape (C, ..., n) it returns (...). Must be
            non-negative.
        name: the statistic's name in the row; baseline: the reference's label.
        higher_is_better: the statistic rewards larger values (default: lower is better).
        resamples, seed: the bootstrap's resamples and seed.

    Percentiles are taken of r / (1 + r), a monotone map of the ratio r onto [0, 1] (numpy
    interpolates two infinite ratios to NaN), and mapped back. Identical values on every
    plant give ratio 1, interval [1, 1], ``not distinguishable``.
    """
    c, r = _checked(candidate, "candidate"), _checked(reference, "reference")
    if c.shape != r.shape:
        raise ValueError(f"candidate {c.shape} and reference {r.shape}: not the same plants")
    n = c.shape[-1]
    point = float(ratio(_stat(statistic, c, name), _stat(statistic, r, name)))
    if np.array_equal(c, r):
        return Paired(baseline, name, 1.0, (1.0, 1.0), VERDICTS[2], n)
    if n < 2:
        return Paired(baseline, name, point, (0.0, math.inf), VERDICTS[2], n)

    def squashed(a, b, axis):
        q = ratio(statistic(a, axis=axis), statistic(b, axis=axis))
        with np.errstate(invalid="ignore"):  # inf / inf, replaced
            return np.where(np.isinf(q), 1.0, q / (1.0 + q))

    res = stats.bootstrap(
        (c, r),
        squashed,
        n_resamples=resamples,
        batch=max(1, BATCH_VALUES // c.size),
        vectorized=True,
        paired=True,
        axis=-1,
        confidence_level=0.95,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    lo, hi = (float(_unsquash(v)) for v in res.confidence_interval)
    return Paired(baseline, name, point, (lo, hi), judge(lo, hi, higher_is_better), n)


def _unsquash(q: float) -> float:
    return math.inf if q >= 1.0 else q / (1.0 - q)


def _checked(values, what: str) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.ndim not in (1, 2) or a.shape[-1] == 0:
        raise ValueError(f"{what}: shape {a.shape}, expected (n,) or (C, n) with n >= 1")
    if np.isnan(a).any():
        raise ValueError(f"{what}: {int(np.isnan(a).sum())} NaN value(s); drop those plants")
    return a


def _stat(statistic: Statistic, x: np.ndarray, name: str) -> float:
    value = float(statistic(x, axis=-1))
    if not value >= 0:
        raise ValueError(f"statistic {name!r} is {value}: a ratio needs a non-negative one")
    return value


def mean(x, axis=-1):
    """The mean over the plants."""
    return np.mean(x, axis=axis)


def cvar(level: float) -> Statistic:
    """CVaR at ``level``: the mean of the worst ceil((1 - level) n) of n plants, as
    :func:`jaxquad.tuning.objective.robust_statistic` (at least one plant)."""

    def f(x, axis=-1):
        x = np.moveaxis(np.asarray(x), axis, -1)
        k = max(1, math.ceil((1.0 - level) * x.shape[-1]))
        return np.mean(np.sort(x, axis=-1)[..., -k:], axis=-1)

    return f


def quantile(q: float, summed: bool = False) -> Statistic:
    """The ``q`` quantile over the plants (linear interpolation, as pandas'); ``summed``:
    of the sum over the channels (axis 0) on each plant."""

    def f(x, axis=-1):
        x = np.asarray(x)
        return _linear_quantile(x.sum(axis=0) if summed else x, q, axis)

    return f


def _linear_quantile(x: np.ndarray, q: float, axis: int) -> np.ndarray:
    """numpy's default (linear) quantile, with infinite costs kept infinite: numpy's lerp
    gives NaN for inf - inf and for 0 * inf, even at an exact order statistic."""
    s = np.sort(np.moveaxis(x, axis, -1), axis=-1)
    h = (s.shape[-1] - 1) * q
    lo = int(math.floor(h))
    a, b, frac = s[..., lo], s[..., min(lo + 1, s.shape[-1] - 1)], h - lo
    with np.errstate(invalid="ignore"):
        return np.where((frac == 0) | (a == b), a, a + frac * (b - a))


def worst(x, axis=-1):
    """The largest value over the plants (the worst plant's cost)."""
    return np.max(x, axis=axis)


def failure_rate(x, axis=-1):
    """The share of plants whose value is non-zero (a 0/1 failure indicator)."""
    return np.mean(np.asarray(x) != 0, axis=axis)


def sign_test(candidate, reference, higher_is_better: bool = False, level: float = 0.95) -> dict:
    """The two-sided exact sign test of paired values: how often the candidate is the better
    of a pair, against a fair coin (:func:`scipy.stats.binomtest`, p = 1/2), ties dropped.

    Valid at any n (it is exact, not an asymptotic or resampling interval), for independent
    pairs, whatever the distribution of their differences. Its smallest two-sided p over n
    untied pairs is 2 / 2**n, so below ``needed`` untied pairs (6 at ``level`` 0.95) no result
    can be decisive; :func:`paired_ratio`'s percentile bootstrap has no such floor and at a
    handful of pairs calls verdicts this test could never establish.

    Args:
        candidate, reference: values of shape (n,), pair i of one with pair i of the other;
            never NaN (inf allowed: it compares).
        higher_is_better: larger values are the better ones (default: lower is better).
        level: the confidence a verdict needs (a verdict where p < 1 - level).

    Returns:
        ``{"test", "better", "worse", "ties", "untied", "p", "needed", "verdict"}``: the
        test's name, the counts of pairs where the candidate is better, worse, equal, the
        untied count, the two-sided p (1 with no untied pair), the fewest untied pairs that
        can reach ``level`` and ``better`` / ``worse`` / ``not distinguishable``.
    """
    c, r = _checked(candidate, "candidate"), _checked(reference, "reference")
    if c.ndim != 1 or c.shape != r.shape:
        raise ValueError(f"candidate {c.shape} and reference {r.shape}: not one (n,) of pairs")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level: value {level!r} is out of range; allowed: 0 < level < 1")
    above, below = int(np.sum(c > r)), int(np.sum(c < r))
    better, worse = (above, below) if higher_is_better else (below, above)
    untied = better + worse
    p = float(stats.binomtest(better, untied).pvalue) if untied else 1.0
    needed = 1
    while stats.binomtest(needed, needed).pvalue >= 1.0 - level:
        needed += 1
    verdict = VERDICTS[2]
    if p < 1.0 - level:
        verdict = VERDICTS[0] if better > worse else VERDICTS[1]
    return {
        "test": "two-sided exact sign test",
        "better": better,
        "worse": worse,
        "ties": len(c) - untied,
        "untied": untied,
        "p": p,
        "needed": needed,
        "verdict": verdict,
    }
