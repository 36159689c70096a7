"""Constant + sinusoidal forces and torques (``Params.disturbance``: one Wave per component)."""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp

from jaxquad.environment.base import Wrench
from jaxquad.environment.disturbance_params import Disturbance, Wave


def wave(w: Wave, t):
    """Value of a :class:`~jaxquad.environment.disturbance_params.Wave` at time t [s]."""
    return w.const + w.amp * jnp.sin(2.0 * jnp.pi * w.freq * t + w.phase)


def wave_wrench(d: Disturbance, t) -> Wrench:
    """The wrench of a :class:`~jaxquad.environment.disturbance_params.Disturbance` at time t [s]."""
    return Wrench(
        wave(d.fx, t), wave(d.fy, t), wave(d.fz, t), wave(d.tx, t), wave(d.ty, t), wave(d.tz, t)
    )


@dataclass(frozen=True)
class WaveDisturbance:
    """Deterministic and stateless: each component const + amp sin(2 pi freq t + phase)."""

    def init(self, params, key, dtype):
        return ()

    def update(self, state, k, t, dt, params, key):
        return state

    def wrench(self, t, s, state, params) -> Wrench:
        return wave_wrench(params.disturbance, t)
