"""Small pytrees of scalar leaves: the vehicle state, plant inputs, rotor speeds, channels.

Every field is one scalar for one vehicle. Under ``jax.vmap`` each field becomes one
contiguous ``(N,)`` array, which is what lets XLA fuse the step into long vector loops
(a stacked 12-vector layout is much slower: benchmarks/README.md, item 19). Never ``jnp.stack`` these inside
the step; convert with :func:`as_array` only at the edges (plots, tests).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class State(NamedTuple):
    """Rigid-body state, in the order of SPEC section 1.

    Positions in m, angles in rad (z-y-x Euler: phi about body x, theta about body y,
    psi about z), velocities in m/s, angular rates in rad/s.
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    phi: float = 0.0
    theta: float = 0.0
    psi: float = 0.0
    dx: float = 0.0
    dy: float = 0.0
    dz: float = 0.0
    dphi: float = 0.0
    dtheta: float = 0.0
    dpsi: float = 0.0


class Input(NamedTuple):
    """What the plant receives over one integration step (held constant, zero-order hold).

    u1: total thrust [N]; u2, u3, u4: torques about x, y, z [N m];
    Wr: residual rotor speed w1 - w2 + w3 - w4 [rad/s] (gyroscopic term, eq 2.7).
    """

    u1: float
    u2: float
    u3: float
    u4: float
    Wr: float


class Rotors(NamedTuple):
    """Rotor speeds w1..w4 [rad/s]."""

    w1: float
    w2: float
    w3: float
    w4: float


class Channels(NamedTuple):
    """One value per controlled channel, in the order z, phi, theta, psi (u1..u4)."""

    z: float
    phi: float
    theta: float
    psi: float


CHANNELS = Channels._fields
STATE_FIELDS = State._fields
#: The unit of each State component.
STATE_UNITS = {
    **dict.fromkeys(("x", "y", "z"), "m"),
    **dict.fromkeys(("phi", "theta", "psi"), "rad"),
    **dict.fromkeys(("dx", "dy", "dz"), "m/s"),
    **dict.fromkeys(("dphi", "dtheta", "dpsi"), "rad/s"),
}

#: The output of each controlled channel and its rate, as State field names.
CHANNEL_OUTPUT = Channels(
    z=("z", "dz"), phi=("phi", "dphi"), theta=("theta", "dtheta"), psi=("psi", "dpsi")
)


def channel_outputs(s: State) -> tuple[Channels, Channels]:
    """The measured outputs y and their rates dy of the four channels."""
    return (Channels(s.z, s.phi, s.theta, s.psi), Channels(s.dz, s.dphi, s.dtheta, s.dpsi))


def as_array(tree) -> np.ndarray:
    """Stack a NamedTuple of equally shaped leaves on a new last axis (for plots and tests)."""
    return np.stack([np.asarray(v) for v in tree], axis=-1)
