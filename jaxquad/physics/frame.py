"""The rotor layout (``plant.frame``, ``model.frame``): where the four rotors sit.

Both layouts put the hubs in the plane of the centre of mass at the arm ``l`` from it, and
number them as RotorPy does (``rotorpy/vehicles/*_params.py``, ``rotor_pos``); rotors 1 and
3 turn one way, 2 and 4 the other (``rotor_directions = [1, -1, 1, -1]``, jaxquad's
u4 = c (F1 - F2 + F3 - F4)). Body axes x forward, y left, z up (along the thrust):

* ``"+"`` (leaf value 0, the paper's): on the body axes,
  r_1 = (l, 0), r_2 = (0, -l), r_3 = (-l, 0), r_4 = (0, l);
* ``"x"`` (leaf value 1, the Crazyflie's and the Hummingbird's): on the diagonals, the "+"
  turned by 45 degrees about z, r_1 = (s, s), r_2 = (s, -s), r_3 = (-s, -s), r_4 = (-s, s)
  with s = l / sqrt 2.

The torques of the rotors' thrusts F_i are u2 = sum y_i F_i (roll) and u3 = -sum x_i F_i
(pitch): :mod:`jaxquad.physics.mixer` writes both layouts' maps and inverses out, and
:mod:`jaxquad.physics.aerodynamics` takes the hubs from :func:`rotor_positions`.

The leaf is a number so that it is a parameter like any other (a grid axis over both
layouts compiles once); :data:`FRAMES` names its two values and :func:`frame_value` reads a
name where a user may write one (``--set plant.frame=x``, a spec's ``[fixed]`` and
``[grid]``).
"""

from __future__ import annotations

import math

import jax.numpy as jnp

from jaxquad.errors import ConfigError

#: The layouts by name and the leaf value of each.
FRAMES = {"+": 0.0, "x": 1.0}
PLUS, X = FRAMES["+"], FRAMES["x"]
#: The allowed values as users read them (``jaxquad keys``, range errors).
ALLOWED = 'one of 0 ("+"), 1 ("x")'
SQRT1_2 = 1.0 / math.sqrt(2.0)


def is_frame_key(key: str) -> bool:
    """Whether the dotted key is a rotor layout (``plant.frame``, ``model.frame``)."""
    return key.rsplit(".", 1)[-1] == "frame"


def frame_value(key: str, value):
    """The leaf value of ``value`` for the layout key ``key``: a name of :data:`FRAMES` (``"+"``,
    ``"x"``, any case) as its number, anything else as given (its range is checked with the
    other leaves'). Raises :class:`ConfigError` naming ``key`` for another string."""
    if not isinstance(value, str):
        return value
    name = value.strip().lower()
    if name in FRAMES:
        return FRAMES[name]
    raise ConfigError(key, f"unknown frame {value!r}; allowed: {ALLOWED}")


def frame_name(value) -> str:
    """The name (``"+"`` or ``"x"``) of a concrete leaf value."""
    v = float(value)
    for name, number in FRAMES.items():
        if v == number:
            return name
    raise ValueError(f"frame {v!r} is not one of {ALLOWED}")


def rotor_positions(frame, l):
    """The hubs' body-frame positions ((x_1, y_1), ..., (x_4, y_4)) [m] of layout ``frame``
    (0: "+", 1: "x"; scalar or batched) at arm ``l`` [m] (module docstring); z_i = 0.

    Written as (c, e), (e, -c), (-c, -e), (-e, c), with c = l, e = 0 for "+" and
    c = e = l / sqrt 2 for "x": the "+" coordinates are l and exact zeros."""
    x = frame == X
    c = jnp.where(x, l * SQRT1_2, l)
    e = jnp.where(x, l * SQRT1_2, 0.0)
    return ((c, e), (e, -c), (-c, -e), (-e, c))
