"""Position references (3D trajectories) with derivatives by automatic differentiation.

A position reference is ``p(t, ref) -> Path(x, y, z)`` [m]; velocities, accelerations and the
yaw along the path come from the function itself (``jax.jvp``), never from typed formulas.

* ``helix`` (eq 3.18 as a position): x = 4 sin t, y = 5 cos t, z = 2 + t.
* ``oblique-helix`` (eq 3.19 as printed): x = 5 t, y = 5 cos t, z = t. It is a *planar*
  curve (x = 5 z: it lies in the plane x - 5 z = 0), a sinusoid drawn in a tilted plane,
  not a helix.
* ``oblique-helix-v``: a genuinely oblique helix, x = 4 sin t + v t, y = 5 cos t, z = t
  (``ref.v`` [m/s], default 1): the circle of the helix drifts along x.
* ``waypoints``: a smooth path through ``ref.wp0 .. ref.wp3`` (x, y, z each), one minimum-jerk
  segment per leg of ``ref.leg_T`` seconds (s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5: zero
  velocity and acceleration at every waypoint), holding the last point afterwards.
* ``hold``: the still point (``ref.x``, ``ref.y``, ``ref.z``) at the heading ``ref.psi``
  [rad] (:data:`HEADINGS`), for disturbance rejection (gusts, wind): its flights also get
  the indices of :mod:`jaxquad.references.gust_rejection`.

Under ``yaw = "constant"`` the heading set-point is the reference's own constant heading
(:func:`constant_heading`): ``ref.psi`` for ``hold``, 0 for the paths.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from jaxquad.references.derivatives import with_derivatives as time_derivatives


class Path(NamedTuple):
    """A position [m] in the world frame."""

    x: float
    y: float
    z: float


def helix(t, ref) -> Path:
    return Path(4.0 * jnp.sin(t), 5.0 * jnp.cos(t), 2.0 + t)


def oblique_helix(t, ref) -> Path:
    return Path(5.0 * t, 5.0 * jnp.cos(t), t)


def oblique_helix_v(t, ref) -> Path:
    return Path(4.0 * jnp.sin(t) + ref.v * t, 5.0 * jnp.cos(t), t)


def waypoints(t, ref) -> Path:
    pts = [ref.wp0, ref.wp1, ref.wp2, ref.wp3]
    legs = len(pts) - 1
    leg = jnp.clip(jnp.floor(t / ref.leg_T), 0, legs - 1)
    tau = jnp.clip(t / ref.leg_T - leg, 0.0, 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    out = []
    for axis in range(3):
        start = sum(jnp.where(leg == i, pts[i][axis], 0.0) for i in range(legs))
        end = sum(jnp.where(leg == i, pts[i + 1][axis], 0.0) for i in range(legs))
        out.append(start + s * (end - start))
    return Path(*out)


def hold(t, ref) -> Path:
    zero = 0.0 * t
    return Path(ref.x + zero, ref.y + zero, ref.z + zero)


POSITION_REFERENCES: dict[str, Callable] = {
    "helix": helix,
    "oblique-helix": oblique_helix,
    "oblique-helix-v": oblique_helix_v,
    "waypoints": waypoints,
    "hold": hold,
}

#: References with a heading of their own, ``psi(t, ref)`` [rad] (constant in t): flown
#: under ``yaw = "constant"``; a still point has no path heading, so ``yaw = "path"`` is
#: refused for them (:class:`~jaxquad.sim.settings.Settings`).
HEADINGS: dict[str, Callable] = {
    "hold": lambda t, ref: ref.psi + 0.0 * t,
}


def constant_heading(kind: str, t, ref):
    """The heading set-point [rad] of ``kind`` under ``yaw = "constant"``: its own
    (:data:`HEADINGS`), else 0."""
    fn = HEADINGS.get(kind)
    return jnp.zeros_like(t) if fn is None else fn(t, ref)


def with_derivatives(kind: str, t, ref):
    """(p, dp, ddp): position, velocity and acceleration of the path at time t."""
    fn = POSITION_REFERENCES[kind]
    return time_derivatives(lambda tt: fn(tt, ref), t)
