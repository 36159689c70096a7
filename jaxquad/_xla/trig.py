"""Sine and cosine of one angle, vectorisable: the plant's trigonometry.

Why not ``jnp.sin``/``jnp.cos``: on XLA's CPU backend each costs several cycles per element,
and the RK4 step needs six per stage, so they took more than half of a step
(benchmarks/README.md, item 2). What is here is a range reduction and one short polynomial
per function, which the compiler vectorises (item 12).

Method (Cody and Waite reduction, one minimax polynomial on a half period):

    sin x = (-1)^k       S(x - k pi),           k = round(x / pi)
    cos x = (-1)^(m + 1) S(x - (m + 1/2) pi),   m = round(x / pi - 1/2)

Both reduced arguments are x - j pi/2 for an integer j (even for the sine, odd for the
cosine), computed with pi/2 split in three parts, so they are exact to rounding while |j|
stays moderate, and both lie in [-pi/2, pi/2], where S is an odd polynomial fitted to sin
(Remez, minimax relative error: 6.1e-9 for float32 with 4 coefficients, 2.8e-19 for float64
with 8, before rounding them to the dtype). The sign (-1)^k is k's lowest bit moved into the
result's sign bit. Unlike the classic reduction by pi/2 (two polynomials for each function
and a quadrant select between them) each output costs one reduction and one polynomial, and
the sine and cosine of an angle, each materialised by ``fusion.once`` in its own kernel,
share no work that either would have to repeat (the standard workload ran 3.88e7 -> 4.3e7
variant-steps/s in float32; benchmarks/README.md, item 12). The price is accuracy near the
peaks, where the polynomial's sum rounds at magnitude pi/2: the float32 cosine of a small
angle is within 1.7 ulp, not 1.0 as before (the result is clipped to [-1, 1]).

Accuracy (tests/test_trig.py): within 2 ulp of ``numpy.sin``/``numpy.cos`` for |x| <= 1e4
in float32 (largest error seen 1.77 ulp in 1.4e7 random arguments) and |x| <= 1e6 in
float64, where it is also within 2 ulp of the exact value (extended-precision reference;
largest error seen 1.72 ulp), away from the zeros x ~ k pi, where the error is absolute,
~|x| eps^2 (the three-part pi/2); far beyond any attitude the failure check lets through
(|phi|, |theta| < pi/2). inf and NaN give NaN, like ``numpy``; |sin|, |cos| <= 1.
Derivatives are exact: d sin = cos dx, d cos = -sin dx (custom JVP).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad._xla.fusion import once

# pi/2 = _PIO2[0] + _PIO2[1] + _PIO2[2]; the leading parts have few significant bits, so
# j * part is exact and the reduction loses nothing for moderate j.
_PIO2 = {
    jnp.dtype(jnp.float32): (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8),
    jnp.dtype(jnp.float64): (
        1.57079632673412561417e00,
        6.07710050630396597660e-11,
        2.02226624879595063154e-21,
    ),
}
# sin r = r + r^3 (S1 + z (S2 + ...)), z = r^2, |r| <= pi/2: minimax for the relative error
# (Remez exchange in 50-digit arithmetic; 6.1e-9 and 2.8e-19 before rounding to the dtype)
_SIN_HALF_PERIOD = {
    jnp.dtype(jnp.float32): (
        -0.16666659550428117,
        0.00833306624607189,
        -0.00019809602900828602,
        2.6057806353097327e-06,
    ),
    jnp.dtype(jnp.float64): (
        -0.16666666666666666,
        0.008333333333333194,
        -0.00019841269841209218,
        2.7557319211137305e-06,
        -2.505210687280485e-08,
        1.6058939706015458e-10,
        -7.642991492141503e-13,
        2.721174990054373e-15,
    ),
}
# the integer of the same width, for the sign bit
_BITS = {jnp.dtype(jnp.float32): (jnp.int32, 31), jnp.dtype(jnp.float64): (jnp.int64, 63)}


def _horner(z, coefficients):
    acc = jnp.asarray(coefficients[-1], z.dtype)
    for a in coefficients[-2::-1]:
        acc = a + z * acc
    return acc


def _reduced(x, j):
    """x - j pi/2 for an integral float j, rounded once (float64) or twice (float32); the
    products j * part are exact while |x| stays within the ranges of the module docstring."""
    p1, p2, p3 = _PIO2[x.dtype]
    t = x - j * p1  # exact
    if x.dtype == jnp.float32:
        # two roundings: the polynomial's own error dominates (the 2-sum below changed
        # nothing measurable in float32 and costs three operations per output)
        return (t - j * p2) - j * p3
    # float64: two roundings cost up to 2.4 ulp in the result; recovering the first one's
    # error (Fast2Sum) leaves one (largest error seen 1.72 ulp)
    b = j * p2
    hi = t - b
    return hi + (((t - hi) - b) - j * p3)


def _half_period_sine(x, j):
    """sin(x - j pi/2) for an integral float j that puts x - j pi/2 within [-pi/2, pi/2]."""
    r = _reduced(x, j)
    z = r * r
    s = r + (r * z) * _horner(z, _SIN_HALF_PERIOD[x.dtype])
    # near r = +-pi/2 (the peaks: the cosine of a small angle) the sum rounds at magnitude
    # 1.57 and came out as 1 + 1 ulp for ~0.3 % of float32 arguments; the clip keeps
    # |sin|, |cos| <= 1 (two operations; -2.5 % throughput, same-process A/B)
    return jnp.clip(s, -1.0, 1.0)


def _negate_if_odd(v, k):
    """v (-1)^k for an integral float k: k's lowest bit moved into v's sign bit (for
    |k| < 2^31; beyond, the reduction is meaningless anyway)."""
    as_int, top = _BITS[v.dtype]
    bits = jax.lax.bitcast_convert_type(v, as_int)
    return jax.lax.bitcast_convert_type(bits ^ (k.astype(as_int) << top), v.dtype)


@jax.custom_jvp
def sincos(x):
    """(sin x, cos x) for a float32 or float64 array (or scalar) x [rad]; same shape."""
    x = jnp.asarray(x)
    if x.dtype not in _PIO2:
        x = x.astype(jnp.float32)
    periods = x * jnp.asarray(1.0 / jnp.pi, x.dtype)
    k = jnp.round(periods)  # x = k pi + r
    m = jnp.round(periods - 0.5)  # x = (m + 1/2) pi + r
    sin_x = _negate_if_odd(_half_period_sine(x, 2.0 * k), k)
    cos_x = _negate_if_odd(_half_period_sine(x, 2.0 * m + 1.0), m + 1.0)
    return sin_x, cos_x


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    # both tangents (and in reverse mode both cotangent terms) read the sine and the cosine:
    # materialised once, the backward pass reads them instead of re-evaluating both
    # polynomials in every kernel that needs them (value_and_grad of the tuner 0.204 ->
    # 0.197 s, 1,000 plants x 2 s, same process; benchmarks/README.md, item 14)
    s, c = map(once, sincos(x))
    return (s, c), (c * dx, -s * dx)
