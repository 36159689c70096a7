"""The vehicle's constants (SPEC 4, Table II): the nominal :class:`Model` the controller was
designed with and the true :class:`Plant`, which adds the actuator knobs. Both are parts of
the parameter tree (:mod:`jaxquad.physics.params`); their ranges are there too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from jaxquad.physics.param_base import pytree


@pytree
@dataclass(frozen=True)
class Model:
    """Physical constants of a quadrotor (SPEC 4, Table II). SI units throughout.

    Attributes:
        m: mass [kg]. l: arm length [m], centre of mass to each rotor's hub (for either
        frame). Ixx, Iyy, Izz: principal inertias [kg m^2].
        Jr: rotor inertia [kg m^2]. b: lift coefficient [N s^2]. d: rotor drag coefficient
        [N m s^2]. k1, k2, k3: translational drag [N s/m] (eq 2.15). k4, k5, k6: rotational
        aerodynamic friction [N m s^2] (eq 2.10). g: gravity [m/s^2].
        frame: the rotor layout, 0 = ``"+"`` (rotors on the body axes, the paper's) or
            1 = ``"x"`` (on the diagonals); :mod:`jaxquad.physics.frame`. The model's is
            the mixer's, the plant's the one the rotors act through.
    """

    m: Any = 0.5
    l: Any = 0.5
    Ixx: Any = 0.005
    Iyy: Any = 0.005
    Izz: Any = 0.01
    Jr: Any = 2.8385e-5
    b: Any = 2.9e-5
    d: Any = 3e-7
    k1: Any = 0.3729
    k2: Any = 0.3729
    k3: Any = 0.3729
    k4: Any = 5.56e-4
    k5: Any = 5.56e-4
    k6: Any = 5.56e-4
    g: Any = 9.81
    frame: Any = 0.0


@pytree
@dataclass(frozen=True)
class Plant(Model):
    """The true vehicle: Table II plus actuator knobs (SPEC 3).

    Attributes:
        w_max: rotor speed limit [rad/s]; ``inf`` (default, the paper) means no limit.
        tau_motor: first-order motor time constant [s] (of a rising speed, and of a falling
            one unless ``tau_fall`` says otherwise); 0 (default) means no lag.
        tau_fall: time constant of a falling rotor speed [s] (a motor brakes slower or
            faster than it spins up); -1 (default): the same as ``tau_motor``.
        eta1..eta4: thrust efficiency of each rotor, in (0, 1] (manufacturing spread, a worn
            propeller): rotor i makes eta_i b w_i^2 of thrust and eta_i d w_i^2 of drag
            torque. 1 (default) is the nominal rotor. The mixer does not know them.
    """

    w_max: Any = math.inf
    tau_motor: Any = 0.0
    tau_fall: Any = -1.0
    eta1: Any = 1.0
    eta2: Any = 1.0
    eta3: Any = 1.0
    eta4: Any = 1.0
