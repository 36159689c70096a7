"""Gaussian measurement noise on every state component (``Params.noise``: the std of each)."""

from __future__ import annotations

from dataclasses import dataclass

import jax

from jaxquad.physics.state import State


@dataclass(frozen=True)
class GaussianNoise:
    """s + std * z per component, z ~ N(0, 1) drawn from ``fold_in(key, k)`` at sample k."""

    def init(self, params, dtype):
        return ()

    def measure(self, state, s: State, k, params, key):
        z = jax.random.normal(jax.random.fold_in(key, k), (len(s),), s.x.dtype)
        seen = State(*(si + std * z[i] for i, (si, std) in enumerate(zip(s, params.noise))))
        return seen, state
