"""Tracking and control indices accumulated online, in the scan carry (SPEC 9).

No trajectory is needed: each plant step adds its rectangle-rule term ``f(t_k) * dt``
(k = 0..n-1, t_k = k dt) to a running sum, so a sweep of 10^5 variants holds a few dozen
scalars per variant, not a trajectory.

Per channel: ISE, IAE, ITSE, ITAE, MSE = ISE/T, control effort int u^2 dt, peak |u|,
chattering = total variation of u per second, and ``chatter_hz``: the oscillation frequency
of u after the first second, estimated online as (number of slope reversals)/(2 * duration).
A slope change smaller than 1e-5 of |u| is ignored, so round-off on a constant input is not
counted as chattering. u is the input the plant receives (after the mixer and rotor limits).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

#: Chattering frequency is measured after this time [s] (SPEC 9: "after the first second").
CHATTER_AFTER = 1.0
_REVERSAL_DEADBAND = 1e-5


class ChannelAccumulator(NamedTuple):
    """Running sums of one channel (scalars; ``(N,)`` under vmap)."""

    ISE: float
    IAE: float
    ITSE: float
    ITAE: float
    effort: float
    peak_u: float
    variation: float
    reversals: float
    last_u: float
    last_slope_sign: float


class ChannelIndices(NamedTuple):
    """Final indices of one channel. Units: e in m or rad, u in N or N m, t in s."""

    ISE: float
    IAE: float
    ITSE: float
    ITAE: float
    MSE: float
    effort: float
    peak_u: float
    chattering: float
    chatter_hz: float


INDEX_NAMES = ChannelIndices._fields


def init_channel(dtype) -> ChannelAccumulator:
    """All sums at zero."""
    zero = jnp.zeros((), dtype)
    return ChannelAccumulator(*([zero] * len(ChannelAccumulator._fields)))


def update_channel(acc: ChannelAccumulator, e, u, t, dt, alive) -> ChannelAccumulator:
    """Add the rectangle-rule terms of plant step t_k.

    Args:
        acc: sums so far. e: tracking error r - y at t_k. u: input applied over
        [t_k, t_k + dt). t: t_k [s]. dt: plant step [s].
        alive: False once the variant has diverged; its sums then stay frozen.
    """
    w = jnp.where(alive, dt, 0.0)
    e2, ae, au = e * e, jnp.abs(e), jnp.abs(u)
    started = (t > 0) & alive
    du = jnp.where(started, u - acc.last_u, 0.0)
    significant = jnp.abs(du) > _REVERSAL_DEADBAND * jnp.maximum(jnp.abs(u), jnp.abs(acc.last_u))
    slope = jnp.where(significant, jnp.sign(du), 0.0)
    reversal = (slope != 0) & (slope == -acc.last_slope_sign) & (t >= CHATTER_AFTER)
    return ChannelAccumulator(
        ISE=acc.ISE + w * e2,
        IAE=acc.IAE + w * ae,
        ITSE=acc.ITSE + w * t * e2,
        ITAE=acc.ITAE + w * t * ae,
        effort=acc.effort + w * u * u,
        peak_u=jnp.where(alive, jnp.maximum(acc.peak_u, au), acc.peak_u),
        variation=acc.variation + jnp.abs(du),
        reversals=acc.reversals + jnp.where(reversal, 1.0, 0.0),
        last_u=jnp.where(alive, u, acc.last_u),
        last_slope_sign=jnp.where(slope != 0, slope, acc.last_slope_sign),
    )


def finalize_channel(acc: ChannelAccumulator, T: float) -> ChannelIndices:
    """Turn sums into indices over the horizon T [s]."""
    window = T - CHATTER_AFTER
    hz = acc.reversals / (2.0 * window) if window > 0 else 0.0 * acc.reversals
    return ChannelIndices(
        ISE=acc.ISE,
        IAE=acc.IAE,
        ITSE=acc.ITSE,
        ITAE=acc.ITAE,
        MSE=acc.ISE / T,
        effort=acc.effort,
        peak_u=acc.peak_u,
        chattering=acc.variation / T,
        chatter_hz=hz,
    )
