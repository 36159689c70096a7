"""Elementary functions of spec values with the same float64 bits on every CPU (given the same
C library and scipy build).

numpy picks the kernels of ``exp``, ``log``, ``power``, ``sin`` and ``cos`` (so also
``np.logspace``, and scipy code built on them such as ``stats.truncnorm.ppf``) when it is
imported, by the CPU it finds: on an AVX-512 machine about 5 % of float64 results differ in
the last bit from those of a machine without it, which calls the C library. A grid axis, a
Monte Carlo sample or a tuner's start drawn from a spec must not depend on the machine (a
committed table is reproduced to the last bit in a fresh clone:
``tests/test_committed_reports.py``), so the spec layer, the tuner and the a-priori bounds
compute them here, element by element with the C library's scalar functions: ~0.1 us an
element, the same bits wherever that library is the same.
"""

from __future__ import annotations

import math

import numpy as np


def _each(fn, x) -> np.ndarray:
    """``fn`` (a scalar function of float) applied to every element of ``x``; float64, x's
    shape (a 0-d array for a scalar)."""
    a = np.asarray(x, dtype=np.float64)
    return np.asarray(np.frompyfunc(fn, 1, 1)(a), dtype=np.float64)


def _as_numpy(fn, pole: float | None = None):
    """``fn`` with numpy's answers where the math module raises instead: inf for a result too
    large for a float, -inf at ``pole`` (log's 0, log1p's -1) and NaN for another
    argument outside the domain (inf to a sine); a diverging tuner's gains or a zero gain
    give inf or -inf as numpy did, never an error."""

    def safe(v: float) -> float:
        try:
            return fn(v)
        except OverflowError:
            return math.inf
        except ValueError:
            return -math.inf if v == pole else math.nan

    return safe


_EXP = _as_numpy(math.exp)
_LOG = _as_numpy(math.log, pole=0.0)
_LOG1P = _as_numpy(math.log1p, pole=-1.0)
_COS = _as_numpy(math.cos)
_SIN = _as_numpy(math.sin)
_POW10 = _as_numpy(lambda e: math.pow(10.0, e))


def exp(x) -> np.ndarray:
    """e^x, element by element (inf past float64's range, as numpy); x's shape."""
    return _each(_EXP, x)


def log(x) -> np.ndarray:
    """Natural logarithm, element by element (-inf at 0, NaN below it, as numpy); x's shape."""
    return _each(_LOG, x)


def cos(x) -> np.ndarray:
    """Cosine of x [rad], element by element (NaN at +-inf, as numpy); x's shape."""
    return _each(_COS, x)


def sin(x) -> np.ndarray:
    """Sine of x [rad], element by element (NaN at +-inf, as numpy); x's shape."""
    return _each(_SIN, x)


def logspace(start: float, stop: float, num: int) -> np.ndarray:
    """``np.logspace(start, stop, num)`` (10^start .. 10^stop, exponents evenly spaced) with
    every power from the C library (inf past float64's range); (num,) float64."""
    return _each(_POW10, np.linspace(start, stop, num))


def truncnorm_ppf(u, lo: float, hi: float) -> np.ndarray:
    """Inverse CDF of the standard normal truncated to [lo, hi] at u in (0, 1); u's shape.

    In logarithms, so that a window tens of standard deviations out keeps its digits where
    Phi itself would underflow: with a = log Phi(lo), b = log Phi(hi), the CDF's value is
    p = Phi(hi) (1 - (1 - u)(1 - e^(a - b))) and x = Phi^-1(p), from scipy's ``log_ndtr`` and
    ``ndtri_exp`` (scalar C code, no CPU dispatch) where p <= 1/2; above, the same from the
    upper tail's masses 1 - Phi (the window mirrored), which are then the small ones."""
    from scipy import special  # scipy on first use: a spec without this distribution skips it

    u = np.asarray(u, dtype=np.float64)

    def lower_tail(v, a: float, b: float) -> np.ndarray:
        """log of Phi(b') (1 - v (1 - e^(a' - b'))) for log-CDFs a' <= b' of a window."""
        return b + _each(_LOG1P, v * math.expm1(a - b))

    log_p = lower_tail(1.0 - u, float(special.log_ndtr(lo)), float(special.log_ndtr(hi)))
    log_q = lower_tail(u, float(special.log_ndtr(-hi)), float(special.log_ndtr(-lo)))
    below = log_p <= math.log(0.5)
    x = np.where(
        below,
        special.ndtri_exp(np.where(below, log_p, math.log(0.5))),
        -special.ndtri_exp(np.where(below, math.log(0.5), log_q)),
    )
    return np.clip(x, lo, hi)
