"""The environment interface: external forces and torques acting on the plant.

An environment is a frozen dataclass (static: part of the compiled loop) with three pure
methods, written for one vehicle:

* ``init(params, key, dtype)``: its state at t = 0 (a pytree of scalars, e.g. the states of
  turbulence shaping filters; ``()`` if it has none);
* ``update(state, k, t, dt, params, key)``: its state at the next control sample (t: the time
  of sample k [s], dt: the control sample time [s]). Randomness comes only from the variant's
  ``key`` folded with k, so a variant's environment never depends on its batch or chunk;
* ``wrench(t, s, state, params)``: the :class:`Wrench` at time t and plant state s, evaluated
  by the plant at every RK4 stage (a function of t between control samples).

A new wind or disturbance model: a module in this package and an entry in
:mod:`jaxquad.environment.registry`. The plant (:func:`jaxquad.physics.dynamics.vector_field`)
takes the wrench as a function ``(t, s) -> Wrench``.
"""

from __future__ import annotations

from typing import Any, NamedTuple


class Wrench(NamedTuple):
    """External forces fx, fy, fz [N] in the world frame and torques tx, ty, tz [N m] about
    the body axes."""

    fx: Any
    fy: Any
    fz: Any
    tx: Any
    ty: Any
    tz: Any
