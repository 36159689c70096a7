"""A hint to XLA's fusion: compute a value once and let its consumers read it.

XLA's CPU backend fuses elementwise work into loops, one per output array, and copies every
*cheap* producer (products, sums, selects, and also sines and cosines) into each consumer
that reads it. With ~60 scalar-leaf outputs per control step, each one recomputed the RK4
stages and the trigonometry it depends on: the step held 80 sines and cosines where 24 are
needed (see benchmarks/README.md). ``lax.optimization_barrier`` is dropped before fusion on
this backend, but an operation XLA rates *expensive* is never duplicated, and a division is
one. So

    once(x) = x / one(x),   one(x) = bitcast_float(((bitcast_int(x) | 1) & 1) * bits_of_1.0)

one(x) is 1 for every bit pattern of x, but XLA does not fold ``(i | 1) & 1``, so the
division stays and x becomes a buffer its consumers read; LLVM, compiling the fused loop,
does fold it (its known-bits analysis sees the constant 1, and x / 1.0 is x in IEEE
arithmetic), and the division disappears: the buffer costs one store, no arithmetic. x comes
back bit for bit, inf, NaN and subnormals included (benchmarks/README.md, item 10, for the
alternatives measured). Off the CPU ``once`` is the identity.

The derivative is the identity, and the tangent carries the same hint (a custom JVP:
``d once(x) = dx / one(x)``, linear in dx), so forward and reverse mode materialise the
tangents and cotangents of these values once too.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _opaque_one(v):
    """1 in v's dtype, computed from v's bits (``(i | 1) & 1`` times the bit pattern of 1.0) so
    that XLA cannot see it is 1 while LLVM can; same shape as v."""
    if v.dtype not in (jnp.float32, jnp.float64):
        raise TypeError(f"once: float32 or float64 values only, got {v.dtype}")
    as_int, one_bits = (
        (jnp.int64, 0x3FF0000000000000) if v.dtype == jnp.float64 else (jnp.int32, 0x3F800000)
    )
    i = jax.lax.bitcast_convert_type(v, as_int)
    return jax.lax.bitcast_convert_type(((i | 1) & 1) * one_bits, v.dtype)


def _one_for(v):
    """The divisor of the hint: opaque 1 on the CPU, a plain 1 (folded by XLA) elsewhere."""
    return jax.lax.platform_dependent(v, cpu=_opaque_one, default=jnp.ones_like)


@jax.custom_jvp
def once(x):
    """x, materialised once per step (see the module docstring); shape and dtype of x
    (float32 or float64).

    Applied on the CPU, where it was measured; elsewhere it is the identity: GPU fusion
    builds large kernels that recompute cheap producers, and a forced buffer there costs a
    kernel launch and a round trip through memory per value (not measured yet: no GPU has
    been lent to this project so far). ``platform_dependent`` picks by the platform the
    computation is compiled for, not the default backend.
    """
    x = jnp.asarray(x)
    return x / _one_for(x)


@once.defjvp
def _once_jvp(primals, tangents):
    # The tangent gets the same hint, as a division by the (primal) opaque 1: linear in dx,
    # so reverse mode transposes it into the same hint on the cotangent: the backward pass then
    # reads shared cotangents instead of recomputing them in every consumer (benchmarks/README.md,
    # item 11, with its cost on one device).
    (x,), (dx,) = primals, tangents
    x = jnp.asarray(x)
    return once(x), dx / _one_for(x)
