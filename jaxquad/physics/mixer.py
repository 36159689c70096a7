"""Rotors and mixing (SPEC 3, eqs 2.11-2.13).

Rotor i makes thrust F_i = b w_i^2 and drag torque d w_i^2; c = d/b. The forward map is
u1 = F1 + F2 + F3 + F4, u4 = c (F1 - F2 + F3 - F4), and the roll and pitch torques
u2 = sum y_i F_i, u3 = -sum x_i F_i of the rotor layout (:mod:`jaxquad.physics.frame`):

    "+" (frame 0):  u2 = l (F4 - F2),                 u3 = l (F3 - F1)
    "x" (frame 1):  u2 = s (F1 - F2 - F3 + F4),       u3 = s (F3 + F4 - F1 - F2),  s = l/sqrt 2

On the "+" a pure roll or pitch torque uses one pair of rotors; on the "x" all four, each
by a quarter (the map's rows are orthogonal, so its inverse is its transpose over 4 and is
the least-squares allocation).

The controller's mixer inverts it with the *model's* l, b, d and frame (what the flight
software knows), turns forces into speed commands sqrt(max(F_i, 0)/b) clipped to
[0, w_max], and the rotors realise thrust and torques with the *plant's* constants and
frame. With model = plant and no clipping, the realised input equals the commanded one.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxquad.physics.frame import SQRT1_2, X
from jaxquad.physics.state import Channels, Input, Rotors
from jaxquad.physics.vehicle import Model


def forces_from_inputs(u: Channels, v: Model):
    """Invert the mixing map of ``v.frame``: rotor forces F1..F4 [N] that produce
    u = (u1..u4)."""
    # (products with reciprocals of the constants: a vector division costs ~10 products)
    total = u.z
    roll = u.phi * (1.0 / v.l)  # "+": F4 - F2
    pitch = u.theta * (1.0 / v.l)  # "+": F3 - F1
    yaw = u.psi * (v.b / v.d)  # (F1 + F3) - (F2 + F4)
    odd = 0.5 * (total + yaw)  # F1 + F3
    even = 0.5 * (total - yaw)  # F2 + F4
    # F1 - F3 and F4 - F2: "x" from u2 / s = (F1 - F3) + (F4 - F2) and
    # u3 / s = (F4 - F2) - (F1 - F3); "+" as above (where: the "+" operands exactly)
    x = v.frame == X
    d13 = jnp.where(x, (roll - pitch) * SQRT1_2, -pitch)
    d42 = jnp.where(x, (roll + pitch) * SQRT1_2, roll)
    return (0.5 * (odd + d13), 0.5 * (even - d42), 0.5 * (odd - d13), 0.5 * (even + d42))


def _safe_sqrt(x):
    """sqrt(x) for x >= 0 whose derivative at 0 is 0, not inf (so gradients stay finite
    when a rotor is commanded to stop)."""
    positive = x > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def rotor_commands(u: Channels, model: Model, w_max) -> Rotors:
    """Rotor speed commands [rad/s] for the commanded inputs, clipped to [0, w_max]."""
    inv_b = 1.0 / model.b
    return Rotors(
        *(
            jnp.minimum(_safe_sqrt(jnp.maximum(f, 0.0) * inv_b), w_max)
            for f in forces_from_inputs(u, model)
        )
    )


def realised_input(w: Rotors, p: Model, efficiency: Rotors | None = None) -> Input:
    """Thrust, torques and residual rotor speed that rotor speeds w realise on the plant
    (its l, b, d and frame).

    ``efficiency``: each rotor's thrust and drag-torque factor
    (:func:`jaxquad.physics.actuation.efficiencies`; None: nominal rotors). The residual
    speed Wr is of the speeds: a weak propeller still spins."""
    f1, f2, f3, f4 = (p.b * wi * wi for wi in w)
    if efficiency is not None:
        f1, f2, f3, f4 = (f * e for f, e in zip((f1, f2, f3, f4), efficiency))
    # "+": roll and pitch; "x" from them, u2 = (l (F4 - F2) - l (F3 - F1)) / sqrt 2 and
    # u3 = (l (F4 - F2) + l (F3 - F1)) / sqrt 2 (where: the "+" operands exactly)
    roll, pitch = p.l * (f4 - f2), p.l * (f3 - f1)
    x = p.frame == X
    return Input(
        u1=f1 + f2 + f3 + f4,
        u2=jnp.where(x, (roll - pitch) * SQRT1_2, roll),
        u3=jnp.where(x, (roll + pitch) * SQRT1_2, pitch),
        u4=(p.d / p.b) * (f1 - f2 + f3 - f4),
        Wr=w.w1 - w.w2 + w.w3 - w.w4,
    )


def motor_lag(w: Rotors, w_cmd: Rotors, tau, dt) -> Rotors:
    """Rotor speeds after dt of first-order lag towards w_cmd (exact for a held command).

    ``tau = 0`` gives the command itself (exp(-dt/0) = 0), so the lag needs no static switch.
    """
    keep = jnp.exp(-dt / jnp.maximum(tau, 1e-30))
    return Rotors(*(c + keep * (wi - c) for wi, c in zip(w, w_cmd)))


def rpm(w):
    """rad/s -> revolutions per minute."""
    return w * (60.0 / (2.0 * jnp.pi))
