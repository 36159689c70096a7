"""Time derivatives of reference signals by forward-mode automatic differentiation."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def with_derivatives(f, t):
    """(f(t), df/dt, d2f/dt2) of a function of time ``f`` (any pytree of scalars), by nested
    ``jax.jvp``: a new reference needs only its values, never hand-typed derivatives."""

    def value_and_rate(tt):
        return jax.jvp(f, (tt,), (jnp.ones_like(tt),))

    (v, dv), (_, ddv) = jax.jvp(value_and_rate, (t,), (jnp.ones_like(t),))
    return v, dv, ddv
