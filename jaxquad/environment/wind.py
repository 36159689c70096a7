"""Wind: a mean wind, Dryden turbulence and discrete 1-cosine gusts (``Params.wind``).

The air's velocity in the world frame is v_wind(t) = mean + turbulence + gusts(t). Its only
effect on the plant is through translational drag, which acts on the airspeed: the plant's
force -k (v - v_wind) is its still-air drag -k v (:func:`jaxquad.physics.dynamics.vector_field`)
plus the wrench k v_wind added here, so k1..k3 keep their meaning and still air changes
nothing. The rotational drag is unchanged (the vehicle is small against the gusts' scales).

Turbulence (:mod:`jaxquad.environment.dryden`) advances once per control sample and is held
in between (its bandwidth, V/L, is far below any control rate); its noise is drawn from the
variant's key folded with the sample index (and a tag that keeps it apart from measurement
noise), so a variant's wind never depends on its batch or chunk. Gusts are functions of the
time of each RK4 stage.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.environment import dryden
from jaxquad.environment.base import Wrench

#: Folded into a variant's key before the sample index: the wind's own stream of draws.
WIND_STREAM = 0x57494E44


def gust(g, t):
    """Velocity [m/s] of one 1-cosine gust (:class:`~jaxquad.physics.params.Gust`) at t [s]."""
    phase = (t - g.start) / g.duration
    inside = (phase >= 0.0) & (phase <= 1.0)
    return jnp.where(inside, 0.5 * g.amp * (1.0 - jnp.cos(2.0 * jnp.pi * phase)), 0.0)


class WindState(NamedTuple):
    """The wind's carry: the shaping filters' coefficients (constant over the run, computed
    once in ``init``) and states."""

    filter: dryden.Filter
    turbulence: dryden.Gusts


def _draws(key, k, dtype):
    """Five unit normal draws of sample k (k = -1: the initial state)."""
    stream = jax.random.fold_in(key, WIND_STREAM)
    return jax.random.normal(jax.random.fold_in(stream, k + 1), (5,), dtype)


@dataclass(frozen=True)
class Wind:
    """The wind environment (``Settings.wind``); ``dt_ctrl``: the control sample time [s],
    the turbulence's update period."""

    dt_ctrl: float

    def init(self, params, key, dtype) -> WindState:
        w = params.wind
        f = dryden.make_filter(w.turbulence, w.mean, jnp.asarray(self.dt_ctrl, dtype))
        return WindState(f, dryden.stationary_state(f, _draws(key, -1, dtype)))

    def update(self, state: WindState, k, t, dt, params, key) -> WindState:
        n = _draws(key, k, state.turbulence.u.dtype)
        return state._replace(turbulence=dryden.advance(state.turbulence, state.filter, n))

    def velocity(self, t, state: WindState, params):
        """The air's velocity (x, y, z) [m/s] at time t."""
        w = params.wind
        tx, ty, tz = dryden.velocity(state.turbulence, state.filter)
        return (
            w.mean.x + tx + gust(w.gust.x, t),
            w.mean.y + ty + gust(w.gust.y, t),
            w.mean.z + tz + gust(w.gust.z, t),
        )

    def wrench(self, t, s, state: WindState, params) -> Wrench:
        vx, vy, vz = self.velocity(t, state, params)
        p = params.plant
        zero = jnp.zeros_like(vx)
        return Wrench(p.k1 * vx, p.k2 * vy, p.k3 * vz, zero, zero, zero)
