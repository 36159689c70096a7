"""What the realism model leaves out: fixed text the realism README lists, not a conclusion
from its data (docs/realism.md, docs/vehicles.md)."""

#: What the model leaves out (docs/realism.md, "Aerodynamics"; docs/vehicles.md), and which
#: configurations it affects: a list of the model's limits, not a conclusion from the data.
MODEL_LIMITS = (
    "every configuration: no ground effect, vortex ring state, rotor-rotor or rotor-frame "
    "interaction; one air velocity for all four hubs (the wind does not vary over the "
    "vehicle); the body rates are taken as the Euler rates (p, q, r) = (dphi, dtheta, dpsi); "
    "thrust and rotor torque change with the inflow only by translational lift (k_h, "
    "RotorPy's form; b and d constant) and stay along body z (no rotor tilt); one latency "
    "for every channel",
    "`paper` without aerodynamics: the wind acts only through the linear drag "
    "-k (v - v_wind) of Table II (k1..k3), which makes no moment, so the wind reaches the "
    "attitude only through the position loop's commands",
    "`paper` with aerodynamics: the coefficients are the Hummingbird's (RotorPy, its "
    "translational lift k_h included), not identified on the paper's airframe, at the "
    "paper's '+' hubs, and they add to Table II's linear drag; the drags act at the centre "
    "of mass (no centre of pressure), blade flapping k_flap = 0",
    "`crazyflie`: an X frame flown as built (RotorPy's rotor positions); RotorPy's parasitic "
    "drag, k_h and k_flap are 0 for it, and its rotor inertia Jr is not given (0)",
)
