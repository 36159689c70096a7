"""A realistic sensor for the four controlled channels (``Params.sensor``, ``Settings.sensing``).

For each channel's output y (z, phi, theta, psi) and its rate dy, at control sample k:

1. reading: r = Q(y + bias + noise), Q the quantiser of step ``quant`` (none at 0), the
   noise ``noise.<state>`` (Gaussian, when ``Settings.noise``, from the counter hash of
   :mod:`jaxquad._xla.hash_rng`); the same for dy with ``rate_bias``,
   ``rate_quant``;
2. sample and hold: a new reading every ``period`` control samples (k = 0, period, ...),
   the last one held in between;
3. latency: the controller sees the held reading of ``sensor.latency + sensor.<ch>.latency``
   samples ago (a delay line
   of ``Settings.latency_buffer`` readings in the carry). Before the first delayed reading
   arrives it sees the first one, as if the sensor had read the initial state before t = 0;
4. rates: measured (as above), or, with ``Settings.rates = "differentiator"``, estimated from
   the delayed output by a filtered difference s/(tau_diff s + 1), discretised by backward
   Euler: d_k = (tau d_{k-1} + y_k - y_{k-1}) / (tau + dt), d_0 = 0.

The horizontal position and velocity (x, y, dx, dy), which only position references read,
get the Gaussian noise only (and, with angle references, none).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxquad._xla import hash_rng
from jaxquad._xla.fusion import once
from jaxquad.physics.state import CHANNEL_OUTPUT, CHANNELS, STATE_FIELDS, Channels, State


class Reading(NamedTuple):
    """A channel's measured output y and rate dy."""

    y: Any
    dy: Any


class SensorState(NamedTuple):
    """The sensor's carry.

    Attributes:
        held: the last reading of each channel (sample and hold), :class:`Channels` of
            :class:`Reading`.
        line: the delay line of ``Settings.latency_buffer`` = L readings like ``held``
            (``()`` when L = 0): see :class:`DelayLine`.
        diff: the differentiator's previous output y and estimate, per channel (``()``
            when the rates are measured).
    """

    held: Channels
    line: Any
    diff: Any


def quantise(v, step):
    """v rounded to a multiple of ``step`` (``step = 0``: v unchanged)."""
    on = step > 0
    q = jnp.where(on, step, 1.0)
    return jnp.where(on, q * jnp.round(v / q), v)


@dataclass(frozen=True)
class DelayLine:
    """The last L held readings, in one of two layouts (static, by L).

    Short lines (L <= :data:`SHIFT_MAX`) are a tuple of L scalar pytrees shifted by one each
    sample, read by a chain of selects; long ones are rings (each leaf an (L,) array, sample k
    writing slot k mod L), read by one gather whatever L is. The chain is ~15 % faster at
    L = 5, the ring ~7x at L = 60 (benchmarks/README.md, item 25).
    """

    size: int

    @property
    def ring(self) -> bool:
        return self.size > SHIFT_MAX

    def init(self, reading):
        if self.ring:
            return jax.tree.map(lambda v: jnp.zeros((self.size,), v.dtype), reading)
        return (reading,) * self.size

    def read(self, line, now, k, n):
        """The reading of n samples ago at sample k (a traced whole number, 0 <= n <= L and
        n <= k; 0: ``now``)."""
        if self.ring:
            slot = jnp.mod(k - n.astype(k.dtype), self.size)
            return jax.tree.map(lambda a, b: jnp.where(n == 0, a, b[slot]), now, line)
        out = now
        for j, past in enumerate(line, start=1):
            out = jax.tree.map(lambda a, b, j=j: jnp.where(n == j, a, b), past, out)
        return out

    def write(self, line, value, k):
        """The line after sample k's held reading ``value``."""
        if self.ring:
            slot = jnp.mod(k, self.size)
            return jax.tree.map(
                lambda r, v: jax.lax.dynamic_update_index_in_dim(r, v, slot, 0), line, value
            )
        return (value, *line[:-1])

    def channel(self, line, ch: str):
        """One channel's part of the line."""
        if self.ring:
            return getattr(line, ch)
        return tuple(getattr(entry, ch) for entry in line)


#: The longest delay line kept as shifted scalars (see :class:`DelayLine`).
SHIFT_MAX = 8


#: The sensor's stream tag in :func:`jaxquad._xla.hash_rng.normals`.
SENSOR_STREAM = 2


def _noisy(s: State, k, params, key, noise: bool, position: bool) -> State:
    """s with the Gaussian noise ``noise.<state>``: the draws of the cheap counter hash
    (:mod:`jaxquad._xla.hash_rng`), not those of
    :class:`~jaxquad.sensing.noise.GaussianNoise` (Threefry), so the same seed gives other
    (equally distributed) noise with the realistic sensor on."""
    if not noise:
        return s
    names = STATE_FIELDS if position else _CHANNEL_STATES
    z = hash_rng.normals(key, k, SENSOR_STREAM, len(names), s.x.dtype)
    std = params.noise._asdict()
    return s._replace(**{n: getattr(s, n) + std[n] * zi for n, zi in zip(names, z)})


#: The states the controlled channels read (their outputs and rates).
_CHANNEL_STATES = tuple(name for ch in CHANNELS for name in getattr(CHANNEL_OUTPUT, ch))


@dataclass(frozen=True)
class RealisticSensor:
    """Latency, sample and hold, bias, quantisation, noise and optionally differentiated
    rates (see the module docstring). Static: ``latency_buffer`` (the delay line's length),
    ``noise``, ``differentiator``, ``dt_ctrl`` [s] and ``position`` (whether x, y and their
    rates are read: position references; else they get no noise draws)."""

    latency_buffer: int
    noise: bool
    differentiator: bool
    dt_ctrl: float
    position: bool = True

    def init(self, params, dtype) -> SensorState:
        zero = jnp.zeros((), dtype)
        reading = Channels(*([Reading(zero, zero)] * 4))
        line = DelayLine(self.latency_buffer)
        return SensorState(
            held=reading,
            line=line.init(reading) if self.latency_buffer else (),
            diff=reading if self.differentiator else (),
        )

    def measure(self, state: SensorState, s: State, k, params, key):
        noisy = _noisy(s, k, params, key, self.noise, self.position)
        dtype = s.x.dtype
        line = DelayLine(self.latency_buffer)
        kf = k.astype(dtype)
        held, seen = [], []
        for ch in CHANNELS:
            cfg = getattr(params.sensor, ch)
            y_name, dy_name = getattr(CHANNEL_OUTPUT, ch)
            reading = Reading(
                quantise(getattr(noisy, y_name) + cfg.bias, cfg.quant),
                quantise(getattr(noisy, dy_name) + cfg.rate_bias, cfg.rate_quant),
            )
            fresh = jnp.mod(kf, cfg.period) == 0
            hold = jax.tree.map(
                lambda new, old, fresh=fresh: jnp.where(fresh, new, old),
                reading,
                getattr(state.held, ch),
            )
            held.append(hold)
            if self.latency_buffer:
                latency = jnp.minimum(params.sensor.latency + cfg.latency, kf)
                hold = line.read(line.channel(state.line, ch), hold, k, latency)
            seen.append(hold)
        held = Channels(*held)
        next_line = line.write(state.line, held, k) if self.latency_buffer else ()
        seen, diff = self._rates(Channels(*seen), state.diff, k, params)
        values = dict(zip(STATE_FIELDS, noisy))
        for ch in CHANNELS:
            y_name, dy_name = getattr(CHANNEL_OUTPUT, ch)
            values[y_name], values[dy_name] = getattr(seen, ch)
        nxt = SensorState(held, next_line, diff)
        # once: the controller reads each seen value in many places; XLA would otherwise
        # recompute the quantiser, hold and delay line in each of them
        return State(**{n: once(v) for n, v in values.items()}), nxt

    def _rates(self, seen: Channels, diff, k, params):
        """The seen readings with their rates replaced by the differentiator's estimate (when
        on), and the differentiator's next state."""
        if not self.differentiator:
            return seen, diff
        first = k == 0
        out = []
        for ch in CHANNELS:
            tau = getattr(params.sensor, ch).tau_diff
            now, prev = getattr(seen, ch), getattr(diff, ch)
            step = jnp.where(first, 0.0, now.y - prev.y)
            rate = (tau * jnp.where(first, 0.0, prev.dy) + step) / (tau + self.dt_ctrl)
            out.append(Reading(now.y, rate))
        out = Channels(*out)
        return out, out
