"""The parameters of the airspeed-dependent aerodynamics (``Params.aero``), their allowed
ranges, the keys' descriptions and when a run needs the aerodynamic wrench.

The model itself is :mod:`jaxquad.physics.aerodynamics` (RotorPy's lumped model, Folk et al.
2023); docs/realism.md ("Aerodynamics") gives the equations and where published values of
each coefficient come from. Every coefficient is 0 by default: no aerodynamic wrench, and
the compiled loop is the plain model's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from jaxquad.physics.param_base import NON_NEGATIVE, Feature, Part, pytree


@pytree
@dataclass(frozen=True)
class Aero:
    """Coefficients of the lumped aerodynamic wrench, RotorPy's names (all >= 0; 0: off).

    Attributes:
        c_Dx, c_Dy, c_Dz: parasitic (frame) drag along body x, y, z [N s^2/m^2]: the force
            D = -|v_a| diag(c_Dx, c_Dy, c_Dz) v_a, v_a the body-frame airspeed.
        k_d: in-plane rotor drag, the H-force [N/(m/s)/(rad/s)]: rotor i adds
            -w_i k_d (the in-plane components of its hub's airspeed).
        k_z: induced drag (inflow) along the rotor axis [N/(m/s)/(rad/s)]: rotor i adds
            -w_i k_z (the axial component of its hub's airspeed).
        k_flap: blade-flapping moment [N m/(m/s)/(rad/s)]: rotor i adds the body moment
            -k_flap w_i (v_i x e3), v_i its hub's airspeed.
        k_h: translational lift [N s^2/m^2]: rotor i's thrust grows by
            k_h (v_ix^2 + v_iy^2), the square of its hub's in-plane airspeed (RotorPy's
            form: independent of the rotor's speed and efficiency).
    """

    c_Dx: Any = 0.0
    c_Dy: Any = 0.0
    c_Dz: Any = 0.0
    k_d: Any = 0.0
    k_z: Any = 0.0
    k_flap: Any = 0.0
    k_h: Any = 0.0


def uses_aero(params) -> bool:
    """True when any aerodynamic coefficient is non-zero (concrete values)."""
    a = params.aero
    coefficients = (a.c_Dx, a.c_Dy, a.c_Dz, a.k_d, a.k_z, a.k_flap, a.k_h)
    return any(np.any(np.asarray(v) != 0) for v in coefficients)


_KEYS = {
    "c_Dx": ("N s^2/m^2", "parasitic drag along body x, quadratic in the airspeed"),
    "c_Dy": ("N s^2/m^2", "parasitic drag along body y, quadratic in the airspeed"),
    "c_Dz": ("N s^2/m^2", "parasitic drag along body z, quadratic in the airspeed"),
    "k_d": ("N/(m/s)/(rad/s)", "rotor drag (H-force): in-plane, per rotor speed and hub airspeed"),
    "k_z": ("N/(m/s)/(rad/s)", "induced drag: along the rotor axis, per rotor speed and airspeed"),
    "k_flap": ("N m/(m/s)/(rad/s)", "blade-flapping moment, per rotor speed and in-plane airspeed"),
    "k_h": ("N s^2/m^2", "translational lift: each rotor's thrust + k_h (its in-plane airspeed)^2"),
}

AERO = Part(
    field="aero",
    cls=Aero,
    ranges={k: NON_NEGATIVE for k in _KEYS},
    features=(Feature("aero", uses_aero, ("aero.",)),),
    describe=lambda names: _KEYS[names[-1]],
)
