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

The derivative is the identity's, and the tangent carries the same hint, by plain autodiff:
one(x) is made of integer operations, which carry no tangent, so ``d once(x) = dx / one(x)``
(linear in dx), and forward and reverse mode materialise the tangents and cotangents of
these values once too. A custom JVP would give the same program (the optimised HLO of the
rollout and of the tuner's gradient is the same instruction for instruction), and the
rollout calls ``once`` ~2,000 times per trace: each custom-JVP call, and a
``platform_dependent`` with its two branches, was traced for nothing
(benchmarks/README.md, item 32).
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


def once(x):
    """x, materialised once per step (see the module docstring); shape and dtype of x
    (float32 or float64).

    Applied when the default backend is the CPU, where it was measured; elsewhere it is the
    identity: GPU fusion builds large kernels that recompute cheap producers, and a forced
    buffer there costs a kernel launch and a round trip through memory per value (not
    measured yet: no GPU has been lent to this project so far). The choice is made when
    tracing, so a computation placed explicitly on the CPU of a machine whose default backend
    is an accelerator goes without the hint: slower, never different.
    """
    x = jnp.asarray(x)
    if jax.default_backend() != "cpu":
        return x
    return x / _opaque_one(x)
