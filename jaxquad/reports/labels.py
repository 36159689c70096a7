"""Axis and colour-bar labels with units: ``plant.m [kg]``, ``z.ISE [m² s]``."""

from __future__ import annotations

from jaxquad.spec.values import public_key

_UNITS = {
    "m": "kg",
    "l": "m",
    "Ixx": "kg m²",
    "Iyy": "kg m²",
    "Izz": "kg m²",
    "Jr": "kg m²",
    "b": "N s²",
    "d": "N m s²",
    "k1": "N s/m",
    "k2": "N s/m",
    "k3": "N s/m",
    "k4": "N m s²",
    "k5": "N m s²",
    "k6": "N m s²",
    "g": "m/s²",
    "w_max": "rad/s",
    "tau_motor": "s",
    "c": "1/s",
    "const": "N or N m",
    "amp": "N or N m",
    "freq": "Hz",
    "phase": "rad",
    "eps": "-",
    "dt_ctrl": "s",
}
_STATE_UNITS = {
    "x": "m",
    "y": "m",
    "z": "m",
    "phi": "rad",
    "theta": "rad",
    "psi": "rad",
    "dx": "m/s",
    "dy": "m/s",
    "dz": "m/s",
    "dphi": "rad/s",
    "dtheta": "rad/s",
    "dpsi": "rad/s",
}
_INDEX_UNITS = {
    "ISE": "{e}² s",
    "IAE": "{e} s",
    "ITSE": "{e}² s²",
    "ITAE": "{e} s²",
    "MSE": "{e}²",
    "effort": "{u}² s",
    "peak_u": "{u}",
    "chattering": "{u}/s",
    "chatter_hz": "Hz",
    "final_error": "{e}",
}


def axis_label(key: str, law: str = "st-equivalent") -> str:
    """``plant.m`` -> ``plant.m [kg]``; gains get the units of the controller ``law``
    (SPEC 6): the input's under ``st-paper``, the normalised loop's under the others."""
    key = public_key(key)
    parts = key.split(".")
    last = parts[-1]
    if parts[0] == "gains" and last in ("lambda", "alpha", "u_max"):
        ch = parts[1]
        paper = law in ("paper", "st-paper")
        unit = ("N" if ch == "z" else "N m") if paper else "normalised"
    elif parts[0] in ("init", "noise", "ref"):
        unit = _STATE_UNITS.get(last, "")
    elif parts[0] in ("wind", "sensor", "fault", "payload"):
        from jaxquad.physics.keys import describe_unit

        unit = describe_unit(key)
    else:
        unit = _UNITS.get(last, "")
    return f"{key} [{unit}]" if unit else key


def index_label(col: str) -> str:
    """``z.ISE`` -> ``z.ISE [m² s]``."""
    if col == "peak_rpm":
        return "peak rotor speed [rpm]"
    ch, name = col.split(".", 1)
    e = "m" if ch in ("x", "y", "z") else "rad"
    u = "N" if ch == "z" else "N m"
    unit = _INDEX_UNITS.get(name, "").format(e=e, u=u)
    return f"{col} [{unit}]" if unit else col
