"""Statistical certificates of a failure probability from Monte Carlo counts.

With k failures in n independent samples, the exact one-sided Clopper-Pearson bound at
confidence c is the p_u with P(Binomial(n, p_u) <= k) = 1 - c: "with confidence c,
P(failure) <= p_u" (p_u = 1 when k = n). :func:`samples_needed` inverts it: the fewest
samples with at most k failures that certify P(failure) <= risk; for k = 0 that is the
closed form ceil(ln(1 - c) / ln(1 - risk)).

The bound is computed from the binomial tail by root finding (scipy.stats.binom), so that the
tests can check it against the beta-quantile form, beta.ppf(c, k + 1, n - k).

:func:`samples_for_half_width` sizes an estimate instead of a certificate: the fewest samples
whose two-sided Wilson score interval (the sweep reports' interval) at an anticipated rate p
has a half-width of at most h, about z^2 p (1 - p) / h^2 (the normal approximation).
"""

from __future__ import annotations

import math

from scipy.optimize import brentq
from scipy.stats import binom, norm

from jaxquad.errors import ConfigError


def _check(confidence: float, name: str = "confidence") -> None:
    if not (isinstance(confidence, (int, float)) and 0 < confidence < 1):
        raise ConfigError(name, f"value {confidence!r} is out of range; allowed: 0 < {name} < 1")


def clopper_pearson_upper(failures: int, n: int, confidence: float = 0.99) -> float:
    """The exact one-sided upper confidence bound of a failure probability (module doc)."""
    _check(confidence)
    if n <= 0 or not 0 <= failures <= n:
        raise ConfigError("failures", f"need 0 <= failures <= n and n >= 1 (got {failures}, {n})")
    if failures == n:
        return 1.0
    alpha = 1.0 - confidence
    if failures == 0:  # P(X = 0) = (1 - p)^n = alpha
        return 1.0 - alpha ** (1.0 / n)
    return brentq(lambda p: binom.cdf(failures, n, p) - alpha, 0.0, 1.0, xtol=1e-15, rtol=1e-14)


#: Smallest risk :func:`samples_needed` plans for: below it the sample sizes (~4.6/risk at
#: 99 %) pass 1e12 and the binomial tails lose their accuracy; 1 - risk rounds to 1 in
#: float64 below ~1e-16 (the division by zero of ln(1 - risk)).
MIN_RISK = 1e-12
#: Most observed failures a plan lists (one line and one bisection each).
MAX_FAILURES = 100


def samples_needed(risk: float, confidence: float = 0.99, failures: int = 0) -> int:
    """The fewest Monte Carlo samples that, with at most ``failures`` failures observed,
    certify P(failure) <= ``risk`` at ``confidence`` (Clopper-Pearson)."""
    _check(risk, "risk")
    _check(confidence)
    if risk < MIN_RISK:
        raise ConfigError(
            "risk", f"value {risk!r} is out of range; allowed: {MIN_RISK:g} <= risk < 1"
        )
    if not isinstance(failures, int) or isinstance(failures, bool) or failures < 0:
        raise ConfigError("failures", f"value {failures!r} is out of range; allowed: integer >= 0")
    alpha = 1.0 - confidence

    def certifies(n: int) -> bool:
        # p_u(n) <= risk exactly when P(Binomial(n, risk) <= k) <= 1 - c (the tail falls
        # with p): one tail per probe instead of a root search for p_u
        return failures < n and binom.cdf(failures, n, risk) <= alpha

    # the zero-failure size is a lower bound for any k; the bound falls with n, so bisect
    lo = max(1, math.ceil(math.log(alpha) / math.log1p(-risk)))
    if certifies(max(lo, failures + 1)):
        return max(lo, failures + 1)
    return smallest_meeting(certifies, lo, max(lo, failures + 1))


def smallest_meeting(meets, lo: int, hi: int) -> int:
    """The smallest n > ``lo`` with ``meets(n)``, for a ``meets`` false up to some n and true
    from there on (``meets(lo)`` false or ``lo`` a lower bound): ``hi`` doubled until it
    meets, then bisection."""
    while not meets(hi):
        lo, hi = hi, 2 * hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if meets(mid):
            hi = mid
        else:
            lo = mid
    return hi


#: Narrowest half-width :func:`samples_for_half_width` plans for: about 1e12 samples at 95 %.
MIN_HALF_WIDTH = 1e-6
#: Widest: half the unit interval (any n >= 1 meets it).
MAX_HALF_WIDTH = 0.5


def wilson_interval(failures: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = failures / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def z_two_sided(confidence: float) -> float:
    """z of a two-sided interval: the standard normal's (1 + confidence) / 2 quantile."""
    return float(norm.ppf(0.5 + confidence / 2))


def normal_samples(half_width: float, rate: float | None = None, confidence: float = 0.95):
    """The normal approximation's sample size z^2 p (1 - p) / h^2 (a float, not rounded;
    ``rate`` None: p = 0.5), which :func:`samples_for_half_width` approaches for small h."""
    p = 0.5 if rate is None else rate
    z = z_two_sided(confidence)
    return z * z * p * (1 - p) / half_width**2


def wilson_half_width(n: int, rate: float, confidence: float = 0.95) -> float:
    """Half-width of the two-sided Wilson score interval of a binomial rate observed as
    ``rate`` (a fraction in [0, 1]) in ``n`` >= 1 samples at ``confidence``:
    ``z sqrt(p (1 - p) / n + z^2 / (4 n^2)) / (1 + z^2 / n)``, z the standard normal's
    (1 + confidence) / 2 quantile. Falls strictly with n for every p, largest at p = 0.5."""
    z = z_two_sided(confidence)
    p = rate
    return z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)


def samples_for_half_width(
    half_width: float, rate: float | None = None, confidence: float = 0.95
) -> int:
    """The fewest samples n whose two-sided Wilson interval (:func:`wilson_half_width`) at
    ``confidence`` has a half-width <= ``half_width`` (a fraction, in [:data:`MIN_HALF_WIDTH`,
    :data:`MAX_HALF_WIDTH`]) when the observed rate is ``rate`` (in [0, 1]; None: the worst
    case 0.5, so n serves any rate). Found by bisection over n (the half-width falls with n);
    near z^2 p (1 - p) / h^2 for small h and p away from 0 and 1."""
    _check(confidence)
    if not (
        isinstance(half_width, (int, float)) and MIN_HALF_WIDTH <= half_width <= MAX_HALF_WIDTH
    ):
        raise ConfigError(
            "half_width",
            f"value {half_width!r} is out of range; allowed: {MIN_HALF_WIDTH:g} <= half_width "
            f"<= {MAX_HALF_WIDTH:g}",
        )
    p = 0.5 if rate is None else rate
    if not (isinstance(p, (int, float)) and 0 <= p <= 1):
        raise ConfigError("rate", f"value {rate!r} is out of range; allowed: 0 <= rate <= 1")

    def meets(n: int) -> bool:
        return wilson_half_width(n, p, confidence) <= half_width

    return smallest_meeting(meets, 0, 1)
