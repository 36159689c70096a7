"""A hint to XLA's fusion: compute a value once and let its consumers read it.

XLA's CPU backend fuses elementwise work into loops, one per output array, and copies every
*cheap* producer (products, sums, selects, and also sines and cosines) into each consumer
that reads it. With ~60 scalar-leaf outputs per control step, each one recomputed the RK4
stages and the trigonometry it depends on: the step held 80 sines and cosines where 24 are
needed (see benchmarks/README.md). ``lax.optimization_barrier`` is dropped before fusion on
this backend, but an *expensive* operation, a division, is never duplicated. So

    once(x) = x / (1 + 0 * x)

which equals x bit for bit for every finite x (0 * x is +-0, so the divisor is exactly 1; XLA
does not fold 0 * x for floats, because of NaN), turns x into a buffer its consumers read.
For x = +-inf or NaN it gives NaN, which the failure check treats like inf (non-finite);
subnormal x is flushed to zero, as by all of XLA's CPU arithmetic. (Off the CPU ``once`` is the
identity, so a non-finite value there stays inf: a diverged variant's frozen numbers may then
read inf where the CPU reads NaN; its flag, time and reason are the same.)
The derivative is the identity (a custom JVP keeps the hint out of the gradient).
"""

from __future__ import annotations

import jax


@jax.custom_jvp
def once(x):
    """x, materialised once per step (see the module docstring); shape and dtype of x.

    Applied on the CPU, where it was measured; elsewhere it is the identity: GPU fusion
    builds large kernels that recompute cheap producers, and a forced buffer there costs a
    kernel launch and a round trip through memory per value (not measured yet: no GPU has
    been lent to this project so far). ``platform_dependent`` picks by the platform the
    computation is compiled for, not the default backend.
    """
    return jax.lax.platform_dependent(x, cpu=lambda v: v / (1 + 0 * v), default=lambda v: v)


@once.defjvp
def _once_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    return once(x), dx
