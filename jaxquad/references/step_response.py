"""Step-response indices of the channels of a step reference, accumulated in the carry.

For a channel whose reference jumps at t = 0 from its initial output y0 to a constant r
(amplitude A = r - y0, its sign s), with the definitions of python-control's ``step_info``
on y - y0 (steady state A):

* ``overshoot`` [%]: 100 max(max_t s (y - y0) - |A|, 0) / |A|;
* ``rise_time`` [s]: from the first time s (y - y0) >= 0.1 |A| to the first time it is
  >= 0.9 |A| (10-90 %);
* ``settling_time`` [s]: the first plant step after the last one where |y - r| >= 0.02 |A|
  (2 % band); NaN if the output is outside the band at the last step or the variant failed.

Every index is NaN for a channel without a step (A = 0) and for one that never reaches the
level it needs. Each is updated at every plant step from the state entering it, while the
variant is alive (a failed variant's indices stay as they were at the failure).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from jaxquad.physics.state import Channels

#: The indices, per channel: table columns ``z.overshoot``, ...
STEP_INDICES = ("overshoot", "rise_time", "settling_time")
RISE, SETTLE = (0.1, 0.9), 0.02


class StepAccumulator(NamedTuple):
    """One channel's running step-response state (scalar leaves)."""

    y0: Any  # output at t = 0
    peak: Any  # max s (y - y0) so far
    t10: Any  # first time s (y - y0) >= 0.1 |A| (NaN: not yet)
    t90: Any  # first time s (y - y0) >= 0.9 |A|
    t_out: Any  # last time |y - r| >= 0.02 |A|


class StepIndices(NamedTuple):
    """A channel's finished step-response indices."""

    overshoot: Any
    rise_time: Any
    settling_time: Any


def init_step(y0, dtype) -> StepAccumulator:
    """The accumulator of a channel starting at output ``y0``."""
    nan = jnp.full((), jnp.nan, dtype)
    y0 = jnp.asarray(y0, dtype)
    return StepAccumulator(y0, jnp.zeros((), dtype), nan, nan, nan)


def update_step(acc: StepAccumulator, r, y, t, taken) -> StepAccumulator:
    """Add the plant step at time t [s] of output y under reference r (alive: ``taken``)."""
    a = r - acc.y0
    s = jnp.sign(a)
    rise = s * (y - acc.y0)
    reached = [taken & jnp.isnan(first) & (rise >= level * jnp.abs(a))
               for first, level in ((acc.t10, RISE[0]), (acc.t90, RISE[1]))]  # fmt: skip
    outside = taken & (jnp.abs(y - r) >= SETTLE * jnp.abs(a))
    return StepAccumulator(
        y0=acc.y0,
        peak=jnp.where(taken, jnp.maximum(acc.peak, rise), acc.peak),
        t10=jnp.where(reached[0], t, acc.t10),
        t90=jnp.where(reached[1], t, acc.t90),
        t_out=jnp.where(outside, t, acc.t_out),
    )


def finish_step(acc: StepAccumulator, r, dt, t_last, flew_to_end) -> StepIndices:
    """The indices of a channel under the constant reference r; dt: plant step [s]; t_last:
    the time of the last plant step [s]; flew_to_end: False for a failed variant (never
    settled: its settling time is NaN)."""
    a = jnp.abs(r - acc.y0)
    step = a > 0
    nan = jnp.full_like(a, jnp.nan)
    overshoot = 100.0 * jnp.maximum(acc.peak - a, 0.0) / jnp.where(step, a, 1.0)
    settled = jnp.where(jnp.isnan(acc.t_out), 0.0, acc.t_out + dt)
    return StepIndices(
        overshoot=jnp.where(step, overshoot, nan),
        rise_time=jnp.where(step, acc.t90 - acc.t10, nan),
        settling_time=jnp.where(step & flew_to_end & (settled <= t_last + 0.5 * dt), settled, nan),
    )


def init_channels(params, dtype) -> Channels:
    """Step accumulators of the four channels, from the initial state ``params.init``."""
    i = params.init
    return Channels(*(init_step(v, dtype) for v in (i.z, i.phi, i.theta, i.psi)))
