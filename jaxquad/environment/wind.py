"""Wind: a mean wind, Dryden turbulence and discrete 1-cosine gusts (``Params.wind``).

The air's velocity in the world frame is v_wind(t) = mean + turbulence + gusts(t). It acts
on the plant through translational drag, which acts on the airspeed: the plant's force
-k (v - v_wind) is its still-air drag -k v (:func:`jaxquad.physics.dynamics.vector_field`)
plus the wrench k v_wind added here, so k1..k3 keep their meaning and still air changes
nothing. The rotational drag is unchanged (the vehicle is small against the gusts' scales).
With ``Settings.aero`` the aerodynamics of the airspeed (:mod:`jaxquad.physics.aerodynamics`)
read the same velocity (:meth:`Wind.air`) and add their wrench to this one.

Turbulence (:mod:`jaxquad.environment.dryden`) advances every :data:`TURBULENCE_PERIOD` and is
held in between (its bandwidth, V/L, is far below that rate); its noise is drawn from the
variant's key folded with the sample index (and a tag that keeps it apart from measurement
noise), so a variant's wind never depends on its batch or chunk. Gusts are evaluated at
each control sample; the air's velocity is held over the sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad._xla import hash_rng
from jaxquad.environment import dryden
from jaxquad.environment.base import Wrench

#: The wind's stream tag in :func:`jaxquad._xla.hash_rng.normals`.
WIND_STREAM = 1
#: Time between turbulence updates [s] (held in between). 100 Hz is ~100 times the Dryden
#: corner frequency V/L at the smallest scale (3 m, 20 m/s: ~1 Hz), and each update's
#: random draws cost ~a third of a plant step (benchmarks/README.md, item 26).
TURBULENCE_PERIOD = 0.01


def gust(g, t):
    """Velocity [m/s] of one 1-cosine gust (:class:`~jaxquad.environment.wind_params.Gust`) at t [s]."""
    phase = (t - g.start) / g.duration
    inside = (phase >= 0.0) & (phase <= 1.0)
    return jnp.where(inside, 0.5 * g.amp * (1.0 - jnp.cos(2.0 * jnp.pi * phase)), 0.0)


class WindState(NamedTuple):
    """The wind's carry: the shaping filters' coefficients (constant over the run, computed
    once in ``init``) and states, and the air's velocity (x, y, z) [m/s] held over the
    current control sample."""

    filter: dryden.Filter | None  # None without turbulence (``Settings.turbulence`` off)
    turbulence: dryden.Gusts | None
    velocity: tuple


def _draws(key, k, dtype):
    """Five unit normal draws of sample k (k = -1: the initial state), from the cheap
    counter hash of :mod:`jaxquad._xla.hash_rng` (Threefry here cost ~2x the plant step)."""
    return hash_rng.normals(key, k + 1, WIND_STREAM, 5, dtype)


@dataclass(frozen=True)
class Wind:
    """The wind environment (``Settings.wind``); ``dt_ctrl``: the control sample time [s].

    The air's velocity is evaluated once per control sample and held over it (zero-order
    hold, like the controller's input): the turbulence's bandwidth and a gust's 1/duration
    are far below any control rate, and evaluating a gust's cosine at every RK4 stage cost
    a third of the step (benchmarks/README.md, item 26)."""

    dt_ctrl: float
    turbulence: bool = True  # Settings.turbulence: the Dryden filters run (else none)

    @property
    def every(self) -> int:
        """Control samples per turbulence update (static): one update per
        :data:`TURBULENCE_PERIOD`, or per sample when the controller is slower."""
        return max(1, int(round(TURBULENCE_PERIOD / self.dt_ctrl)))

    def init(self, params, key, dtype) -> WindState:
        if not self.turbulence:  # a mean wind and gusts only: nothing to filter
            return WindState(None, None, _air(params, None, None, jnp.zeros((), dtype)))
        w = params.wind
        h = jnp.asarray(self.every * self.dt_ctrl, dtype)
        f = dryden.make_filter(w.turbulence, w.mean, h)
        g = dryden.stationary_state(f, _draws(key, -1, dtype))
        return WindState(f, g, _air(params, f, g, jnp.zeros((), dtype)))

    def update(self, state: WindState, k, t, dt, params, key) -> WindState:
        if not self.turbulence:
            return WindState(None, None, _air(params, None, None, t + dt))
        nxt = k + 1  # the sample whose wind this is

        def advance(g):
            n = _draws(key, nxt // self.every, g.u.dtype)
            return dryden.advance(g, state.filter, n)

        # k is the scan's counter, the same for every variant: under vmap this stays a
        # conditional, so the draws and the filter run once per update, not every sample
        g = jax.lax.cond(nxt % self.every == 0, advance, lambda g: g, state.turbulence)
        return WindState(state.filter, g, _air(params, state.filter, g, t + dt))

    def air(self, state: WindState) -> tuple:
        """The air's velocity (x, y, z) [m/s] held over the current control sample, for the
        aerodynamics of the airspeed (``Settings.aero``)."""
        return state.velocity

    def wrench(self, t, s, state: WindState, params) -> Wrench:
        vx, vy, vz = state.velocity
        p = params.plant
        zero = jnp.zeros_like(vx)
        return Wrench(p.k1 * vx, p.k2 * vy, p.k3 * vz, zero, zero, zero)


def _air(params, f: dryden.Filter, g: dryden.Gusts, t) -> tuple:
    """The air's velocity (x, y, z) [m/s] at time t: mean + turbulence (none when ``g`` is
    None) + gusts."""
    w = params.wind
    tx = ty = tz = 0.0
    if g is not None:
        tx, ty, tz = dryden.velocity(g, f)
    return (
        w.mean.x + tx + gust(w.gust.x, t),
        w.mean.y + ty + gust(w.gust.y, t),
        w.mean.z + tz + gust(w.gust.z, t),
    )
