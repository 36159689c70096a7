"""The sensor interface: the measured state the controller sees at each control sample.

A sensor is a frozen dataclass (static: part of the compiled loop) with two pure methods,
written for one vehicle:

* ``init(params, dtype)``: its state at t = 0 (a pytree of scalars, e.g. a delay buffer;
  ``()`` if it has none);
* ``measure(state, s, k, params, key)``: the measurement at control sample k of the true state
  s, and the sensor's next state. Randomness comes only from ``key`` (the variant's key) and
  k, through ``jax.random.fold_in``, so a variant's measurements never depend on the batch or
  chunk it runs in.

A new sensor model: a module in this package and an entry in :mod:`jaxquad.sensing.registry`.
"""

from __future__ import annotations

from dataclasses import dataclass

from jaxquad.physics.state import State


@dataclass(frozen=True)
class PerfectSensor:
    """The controller sees the true state (no noise, no delay)."""

    def init(self, params, dtype):
        return ()

    def measure(self, state, s: State, k, params, key):
        return s, state
