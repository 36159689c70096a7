"""Sine and cosine of one angle together, vectorisable: the plant's trigonometry.

Why not ``jnp.sin``/``jnp.cos``: on XLA's CPU backend each costs about 7 cycles per element
(measured: 14 us for 5,000 float32 values against 0.3 us for a multiply), and the RK4 step
needs six per stage, so they took more than half of a step. Both functions of one angle
share their range reduction, and what is left is two short polynomials that the compiler
vectorises: about ten times cheaper for the pair (benchmarks/README.md).

Method (Cody and Waite; the polynomials are those of Cephes ``sinf``/``cosf`` for float32
and of fdlibm ``__kernel_sin``/``__kernel_cos`` for float64):

    k = round(x / (pi/2)),   r = x - k pi/2   (pi/2 split in three parts, so r is exact
                                               to rounding while |k| stays moderate)
    sin r, cos r by minimax polynomials on |r| <= pi/4, then the quadrant k mod 4 swaps
    and negates them.

Accuracy (tests/test_trig.py against numpy): within 2 ulp of ``numpy.sin``/``numpy.cos``
for |x| <= 1e4 in float32 and |x| <= 1e6 in float64, far beyond any attitude the failure
check lets through (|phi|, |theta| < pi/2). inf and NaN give NaN, like ``numpy``.
Derivatives are exact: d sin = cos dx, d cos = -sin dx (custom JVP).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

# pi/2 = _PIO2[0] + _PIO2[1] + _PIO2[2]; the leading parts have few significant bits, so
# k * part is exact and the reduction loses nothing for moderate k.
_PIO2 = {
    jnp.dtype(jnp.float32): (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8),
    jnp.dtype(jnp.float64): (1.57079632673412561417e+00, 6.07710050630396597660e-11,
                             2.02226624879595063154e-21),
}
_SIN = {   # sin r = r + r^3 (S1 + z (S2 + ...)), z = r^2
    jnp.dtype(jnp.float32): (-1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4),
    jnp.dtype(jnp.float64): (-1.66666666666666324348e-01, 8.33333333332248946124e-03,
                             -1.98412698298579493134e-04, 2.75573137070700676789e-06,
                             -2.50507602534068634195e-08, 1.58969099521155010221e-10),
}
_COS = {   # cos r = 1 - z/2 + z^2 (C1 + z (C2 + ...))
    jnp.dtype(jnp.float32): (4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5),
    jnp.dtype(jnp.float64): (4.16666666666666019037e-02, -1.38888888888741095749e-03,
                             2.48015872894767294178e-05, -2.75573143513906633035e-07,
                             2.08757232129817482790e-09, -1.13596475577881948265e-11),
}


def _horner(z, coefficients):
    acc = jnp.asarray(coefficients[-1], z.dtype)
    for a in coefficients[-2::-1]:
        acc = a + z * acc
    return acc


@jax.custom_jvp
def sincos(x):
    """(sin x, cos x) for a float32 or float64 array (or scalar) x [rad]; same shape."""
    x = jnp.asarray(x)
    if x.dtype not in _PIO2:
        x = x.astype(jnp.float32)
    dt = x.dtype
    k = jnp.round(x * jnp.asarray(2.0 / jnp.pi, dt))
    p1, p2, p3 = _PIO2[dt]
    r = ((x - k * p1) - k * p2) - k * p3
    z = r * r
    s = r + r * z * _horner(z, _SIN[dt])
    c = 1.0 - 0.5 * z + z * z * _horner(z, _COS[dt])
    # quadrant: k mod 4 (computed on the float, so no integer overflow for huge x)
    q = k - 4.0 * jnp.floor(k * 0.25)
    swap = (q == 1.0) | (q == 3.0)
    sin_x = jnp.where(swap, c, s)
    cos_x = jnp.where(swap, s, c)
    sin_x = jnp.where(q >= 2.0, -sin_x, sin_x)
    cos_x = jnp.where((q == 1.0) | (q == 2.0), -cos_x, cos_x)
    return sin_x, cos_x


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)
