"""Elementary functions of spec values that give the same float64 bits on every x86-64 CPU.

numpy picks the kernels of ``exp``, ``log``, ``power``, ``sin`` and ``cos`` (so also
``np.logspace``, and scipy code built on them such as ``stats.truncnorm.ppf``) when it is
imported, by the CPU it finds: on an AVX-512 machine about 5 % of float64 results differ in
the last bit from those of a machine without it, which calls the C library. A grid axis, a
Monte Carlo sample or a tuner's start drawn from a spec must not depend on the machine (a
committed table is reproduced to the last bit in a fresh clone:
``tests/test_committed_reports.py``), so the spec layer, the tuner and the a-priori bounds
compute them here, element by element with the C library's scalar functions: ~0.1 us an element, the same bits wherever
that library is the same.
"""

from __future__ import annotations

import math

import numpy as np


def _each(fn, x) -> np.ndarray:
    """``fn`` (a scalar function of float) applied to every element of ``x``; float64, x's
    shape (a 0-d array for a scalar)."""
    a = np.asarray(x, dtype=np.float64)
    return np.asarray(np.frompyfunc(fn, 1, 1)(a), dtype=np.float64)


def _as_numpy(fn, overflow: float):
    """``fn`` with numpy's answers where the math module raises instead: ``overflow`` for a
    result too large for a float, NaN for an argument outside the domain (inf to a sine); a
    diverging tuner's gains or a zero gain give inf or -inf as numpy did, never an error."""

    def safe(v: float) -> float:
        try:
            return fn(v)
        except OverflowError:
            return overflow
        except ValueError:
            return math.nan

    return safe


def _log_scalar(v: float) -> float:
    return -math.inf if v == 0.0 else math.log(v)  # numpy's log(0); log(v < 0) is NaN below


_EXP = _as_numpy(math.exp, math.inf)
_LOG = _as_numpy(_log_scalar, math.nan)
_COS = _as_numpy(math.cos, math.nan)
_SIN = _as_numpy(math.sin, math.nan)
_POW10 = _as_numpy(lambda e: math.pow(10.0, e), math.inf)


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

    Phi^-1(Phi(lo) + u (Phi(hi) - Phi(lo))) with scipy's ``ndtr``/``ndtri`` (scalar C code,
    no CPU dispatch) where that probability is at most 1/2, and the same from the upper tail's
    masses (1 - Phi) where it is above: there 1 - Phi is small and keeps its digits."""
    from scipy import special  # scipy on first use: a spec without this distribution skips it

    u = np.asarray(u, dtype=np.float64)
    p = special.ndtr(lo) + u * (special.ndtr(hi) - special.ndtr(lo))
    q = special.ndtr(-hi) + (1.0 - u) * (special.ndtr(-lo) - special.ndtr(-hi))
    x = np.where(p <= 0.5, special.ndtri(np.minimum(p, 0.5)), -special.ndtri(np.minimum(q, 0.5)))
    return np.clip(x, lo, hi)
