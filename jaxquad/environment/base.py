"""The environment interface: external forces and torques acting on the plant.

An environment is a frozen dataclass (static: part of the compiled loop) with three pure
methods, written for one vehicle:

* ``init(params, key, dtype)``: its state at t = 0 (a pytree of scalars, e.g. the states of
  turbulence shaping filters; ``()`` if it has none);
* ``update(state, k, t, dt, params, key)``: its state at the next control sample (t: the time
  of sample k [s], dt: the control sample time [s]). Randomness comes only from the variant's
  ``key`` folded with k, so a variant's environment never depends on its batch or chunk;
* ``wrench(t, s, state, params)``: the :class:`Wrench` at time t and plant state s, evaluated
  by the plant at every RK4 stage (a function of t between control samples);
* optionally ``air(state)``: the air's velocity (x, y, z) in the world frame [m/s] over the
  current control sample, which the aerodynamics of the airspeed read
  (:mod:`jaxquad.physics.aerodynamics`, ``Settings.aero``); an environment without it, or
  returning None, moves no air.

A new wind or disturbance model: a module in this package and an entry in
:mod:`jaxquad.environment.registry`. The plant (:func:`jaxquad.physics.dynamics.vector_field`)
takes the wrench as a function ``(t, s) -> Wrench``.
"""

from __future__ import annotations

from typing import Any, NamedTuple


def air_velocity(env, state):
    """The air's velocity (x, y, z) [m/s, world frame] that environment ``env`` (with state
    ``state``) makes, or None for still air (no environment, or one that moves no air)."""
    air = getattr(env, "air", None)
    return None if air is None else air(state)


class Wrench(NamedTuple):
    """External forces fx, fy, fz [N] in the world frame and torques tx, ty, tz [N m] about
    the body axes."""

    fx: Any
    fy: Any
    fz: Any
    tx: Any
    ty: Any
    tz: Any
