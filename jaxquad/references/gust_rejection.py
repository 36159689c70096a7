"""Gust-rejection indices of a position hold, accumulated in the carry.

The window opens at the disturbance's start t_d: the earliest ``wind.gust.<axis>.start``
among the gusts with a non-zero amplitude, or t_d = 0 when no gust blows (a mean wind,
turbulence or a force disturbance then counts from the start of the flight). On the
position error e = p_ref - p [m] of the state entering each plant step t_k >= t_d
(k = 0..n-1, the samples of the tracking indices), with |e| its Euclidean norm:

* ``peak_deviation`` [m]: max |e| over the window, the number a gust-rejection test quotes;
  NaN when no plant step is in the window (a gust that starts after the horizon);
* ``recovery_time`` [s]: from t_d to the first plant step after the last one in the window
  with |e| > ``band`` (``Settings.recovery_band``), i.e. until the error is back inside the
  band for good (resolution: one plant step); 0 when |e| never leaves the band after t_d.
  NaN means *not recovered*: still outside the band at the last plant step, a variant that
  failed, or an empty window.

Each is updated while the variant is alive (a failed variant's peak stays as it was at the
failure). The table columns are ``pos.peak_deviation``, ``pos.recovery_time`` and
``pos.t_gust`` (t_d [s], so that t_d + recovery_time is when it recovered).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

#: The indices (table columns ``pos.<name>``, objective terms ``[objective.pos] <name>``).
GUST_INDICES = ("peak_deviation", "recovery_time")
#: The position references whose flights carry them.
GUST_REFERENCES = ("hold",)
#: The pseudo-channel of the indices in table columns, ``[report]`` and objectives.
CHANNEL = "pos"
#: ``Settings.recovery_band`` / ``[report] recovery_band`` / ``--recovery-band`` default [m].
RECOVERY_BAND = 0.1


class GustAccumulator(NamedTuple):
    """The running gust-rejection state (scalar leaves)."""

    t_from: Any  # t_d: start of the window [s]
    peak2: Any  # max |e|^2 in the window so far [m^2] (NaN: no step in it yet)
    t_out: Any  # last time in the window with |e| > band [s] (NaN: none)


class GustIndices(NamedTuple):
    """The finished indices: peak_deviation [m], recovery_time [s], t_gust (t_d) [s]."""

    peak_deviation: Any
    recovery_time: Any
    t_gust: Any


def disturbance_start(wind, dtype):
    """t_d [s]: the earliest start of a gust with a non-zero amplitude (``Params.wind``), 0
    without one."""
    gusts = (wind.gust.x, wind.gust.y, wind.gust.z)
    starts = [jnp.where(g.amp != 0, g.start, jnp.inf) for g in gusts]
    first = jnp.minimum(jnp.minimum(starts[0], starts[1]), starts[2])
    return jnp.asarray(jnp.where(jnp.isfinite(first), first, 0.0), dtype)


def init_gust(params, dtype) -> GustAccumulator:
    """The accumulator of a flight under ``params`` (its window from its gusts)."""
    nan = jnp.full((), jnp.nan, dtype)
    return GustAccumulator(disturbance_start(params.wind, dtype), nan, nan)


def update_gust(acc: GustAccumulator, ex, ey, ez, t, band: float, taken) -> GustAccumulator:
    """Add the plant step at time t [s] with position errors ex, ey, ez [m] (alive:
    ``taken``); band [m]: the recovery band."""
    d2 = ex * ex + ey * ey + ez * ez  # squared: no square root (nor its NaN gradient at 0)
    in_window = taken & (t >= acc.t_from)
    outside = in_window & (d2 > band * band)
    return GustAccumulator(
        t_from=acc.t_from,
        peak2=jnp.where(in_window, jnp.fmax(acc.peak2, d2), acc.peak2),
        t_out=jnp.where(outside, t, acc.t_out),
    )


def finish_gust(acc: GustAccumulator, dt, t_last, flew_to_end) -> GustIndices:
    """The indices; dt: plant step [s]; t_last: the time of the last plant step [s];
    flew_to_end: False for a failed variant (never recovered: NaN)."""
    seen = ~jnp.isnan(acc.peak2)
    positive = seen & (acc.peak2 > 0)
    # the double where keeps the gradient of a zero peak finite (sqrt' is infinite at 0)
    peak = jnp.where(positive, jnp.sqrt(jnp.where(positive, acc.peak2, 1.0)), 0.0)
    back = jnp.where(jnp.isnan(acc.t_out), acc.t_from, acc.t_out + dt)
    recovered = seen & flew_to_end & (back <= t_last + 0.5 * dt)
    nan = jnp.full_like(acc.peak2, jnp.nan)
    return GustIndices(
        peak_deviation=jnp.where(seen, peak, nan),
        recovery_time=jnp.where(recovered, back - acc.t_from, nan),
        t_gust=acc.t_from,
    )
