"""Reference signals for the four channels and their derivatives (SPEC 8).

A reference is a function ``r(t, ref) -> Channels`` of time [s] and the set-point leaves
``ref`` (:class:`~jaxquad.physics.params.RefParams`). Its first and second time derivatives come
from the function itself by forward-mode automatic differentiation, never from hand-typed
formulas, so a new reference needs only its values.

* ``attitude`` (eq 3.17): z_d = 0.5 + t; phi_d = theta_d = psi_d = 0.174 sin t.
* ``hover``: z_d = ref.z, level, psi_d = 0 (constant).
* ``step``: constant set-points (ref.z, ref.phi, ref.theta, ref.psi) from t = 0.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from jaxquad.physics.params import RefParams
from jaxquad.physics.state import Channels


def attitude(t, ref: RefParams) -> Channels:
    """Eq 3.17: altitude ramp and 0.174 rad sinusoids on the three angles."""
    del ref
    a = 0.174 * jnp.sin(t)
    return Channels(z=0.5 + t, phi=a, theta=a, psi=a)


def hover(t, ref: RefParams) -> Channels:
    """Hold altitude ``ref.z`` [m], level, heading 0."""
    zero = 0.0 * t
    return Channels(z=ref.z + zero, phi=zero, theta=zero, psi=zero)


def step(t, ref: RefParams) -> Channels:
    """Constant set-points ``ref.z`` [m], ``ref.phi``, ``ref.theta``, ``ref.psi`` [rad]."""
    zero = 0.0 * t
    return Channels(z=ref.z + zero, phi=ref.phi + zero, theta=ref.theta + zero, psi=ref.psi + zero)


def helix_literal(t, ref: RefParams) -> Channels:
    """Eq 3.18 as printed: metres fed to *angle* references (phi_d = 4 sin t, psi_d = 5 cos t,
    z_d = 2 + t). Leaves the angle bounds (2.1) at once: a labelled reproduction only."""
    zero = 0.0 * t
    return Channels(z=2.0 + t, phi=4.0 * jnp.sin(t), theta=zero, psi=5.0 * jnp.cos(t))


def oblique_helix_literal(t, ref: RefParams) -> Channels:
    """Eq 3.19 as printed: theta_d = 5 t, psi_d = 5 cos t, z_d = t (leaves (2.1))."""
    zero = 0.0 * t
    return Channels(z=t, phi=zero, theta=5.0 * t, psi=5.0 * jnp.cos(t))


REFERENCES: dict[str, Callable] = {
    "attitude": attitude,
    "hover": hover,
    "step": step,
    "helix-literal": helix_literal,
    "oblique-helix-literal": oblique_helix_literal,
}


def with_derivatives(kind: str, t, ref: RefParams):
    """Reference value and its first two time derivatives at time t.

    Args:
        kind: a name in :data:`REFERENCES` (static).
        t: time [s], scalar.
        ref: set-point leaves.

    Returns:
        (r, dr, ddr): three :class:`Channels`.
    """
    fn = REFERENCES[kind]

    def value_and_rate(tt):
        return jax.jvp(lambda s: fn(s, ref), (tt,), (jnp.ones_like(tt),))

    (r, dr), (_, ddr) = jax.jvp(value_and_rate, (t,), (jnp.ones_like(t),))
    return r, dr, ddr
