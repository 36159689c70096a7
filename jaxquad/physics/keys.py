"""Every settable key of the parameter tree, with its unit, default, allowed range and meaning.

What ``jaxquad keys [PREFIX]`` prints and :func:`describe_keys` returns: the same dotted keys
``--set``, sweep specs and tuning specs accept (``gains.z.lambda``, ``plant.m``, ...).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad.key_table import WIDTH, format_rows
from jaxquad.physics.param_base import leaf_paths, public_name
from jaxquad.physics.param_keys import get
from jaxquad.physics.params import PART_OF, Params, allowed_range
from jaxquad.physics.state import STATE_UNITS

_VEHICLE = {
    "m": ("kg", "mass"),
    "l": ("m", "arm length"),
    "Ixx": ("kg m^2", "inertia about body x"),
    "Iyy": ("kg m^2", "inertia about body y"),
    "Izz": ("kg m^2", "inertia about body z"),
    "Jr": ("kg m^2", "rotor inertia (gyroscopic term)"),
    "b": ("N s^2", "lift coefficient (thrust = b w^2)"),
    "d": ("N m s^2", "rotor drag coefficient (yaw torque = d w^2)"),
    **{f"k{i}": ("N s/m", f"translational drag along {a}") for i, a in zip((1, 2, 3), "xyz")},
    **{f"k{i}": ("N m s^2", f"aerodynamic friction about {a}") for i, a in zip((4, 5, 6), "xyz")},
    "g": ("m/s^2", "gravity"),
    "frame": (
        "-",
        'rotor layout: 0 = "+" (rotors on the body axes), 1 = "x" (on the diagonals, at 45 '
        'degrees); --set and specs also take the names "+" and "x"',
    ),
    "w_max": ("rad/s", "rotor speed limit (inf: none)"),
    "tau_motor": ("s", "first-order motor time constant (0: no lag); of a rising speed"),
    "tau_fall": ("s", "motor time constant of a falling speed (-1: = tau_motor)"),
    **{f"eta{i}": ("-", f"thrust efficiency of rotor {i} (1: nominal)") for i in range(1, 5)},
}
_GAINS = {
    "lambda": ("law units", "super-twisting proportional gain (on |sigma|^(1/2)) [st-*]"),
    "alpha": ("law units", "super-twisting integral gain [st-*]"),
    "c": ("1/s", "sliding-surface slope (sigma = c e + de) [st-*, smc, smc-sat]"),
    "u_max": (
        "law units",
        "limit of the law's output: U_M of the saturation logic [st-*], the output limit "
        "with anti-windup [pid] (inf: off)",
    ),
    "K": ("normalised", "switching gain, v = -K sign(sigma) [smc, smc-sat]"),
    "width": ("sigma units", "boundary-layer width, v = -K sat(sigma/width) [smc-sat]"),
    "kp": ("1/s^2", "proportional gain on e [pid]"),
    "ki": ("1/s^3", "integral gain on e [pid]"),
    "kd": ("1/s", "derivative gain on the filtered de [pid]"),
    "tau_d": ("s", "derivative-filter time constant (0: none) [pid]"),
    "omega": ("normalised", "adaptation rate of the gain [st-adaptive]"),
    "gamma": ("normalised", "adaptation rate factor of the gain [st-adaptive]"),
    "mu": ("sigma units", "half-width of the sliding set where the gain shrinks [st-adaptive]"),
    "lam_min": ("normalised", "floor of the adaptive gain [st-adaptive]"),
    "epsilon": (
        "-",
        "integral gain tied to the adaptive one, beta = 2 epsilon lambda + beta0 [st-adaptive]",
    ),
    "beta0": ("normalised", "constant part of the integral gain [st-adaptive]"),
}
_REF = {
    "x": ("m", "held position, world x (hold)"),
    "y": ("m", "held position, world y (hold)"),
    "z": ("m", "altitude set-point (hover, step, hold)"),
    "phi": ("rad", "roll set-point (step)"),
    "theta": ("rad", "pitch set-point (step)"),
    "psi": ("rad", "yaw set-point (step), held heading (hold)"),
    "v": ("m/s", "drift speed of oblique-helix-v"),
    "leg_T": ("s", "duration of each waypoint leg"),
}
_OUTER = {
    "kp_xy": ("1/s^2", "outer loop: horizontal position gain (pd, pid)"),
    "kd_xy": ("1/s", "outer loop: horizontal velocity gain (pd, pid)"),
    "ki_xy": ("1/s^3", "outer loop: integral gain on horizontal position (pid)"),
    "lambda_xy": ("m^(1/2)/s^(3/2)", "outer loop: super-twisting proportional gain (st)"),
    "alpha_xy": ("m/s^3", "outer loop: super-twisting integral gain (st)"),
    "c_xy": ("1/s", "outer loop: sliding-variable slope, sigma = de + c e (st)"),
    "i_max": ("m/s^2", "outer loop: bound of the integral term's acceleration (pid, st)"),
    "kp_z": ("1/s^2", "outer loop: altitude gain (commanded acceleration)"),
    "kd_z": ("1/s", "outer loop: vertical velocity gain"),
    "tilt_max": ("rad", "outer loop: limit of the angle set-points"),
    "wn": ("rad/s", "command filter natural frequency"),
    "zeta": ("-", "command filter damping ratio"),
}


def _describe(key: str) -> tuple[str, str]:
    """(unit, meaning) of a public dotted key: the vehicle's, gains', references' and outer
    loop's here, an optional part's from its :class:`~jaxquad.physics.param_base.Part`."""
    parts = key.split(".")
    group, last = parts[0], parts[-1]
    if group in ("plant", "model"):
        unit, meaning = _VEHICLE[last]
        who = "true vehicle" if group == "plant" else "controller's nominal model"
        return unit, f"{meaning} ({who})"
    if group == "gains":
        unit, meaning = _GAINS[last]
        return unit, f"{parts[1]} channel: {meaning}"
    if group == "ref":
        if parts[1].startswith("wp"):
            return "m", f"waypoint {parts[1][2:]}, {last} coordinate"
        return _REF[last]
    if group == "init":
        return STATE_UNITS[last], f"initial {last}"
    if group == "outer":
        return _OUTER[last]
    if group in PART_OF:  # an optional part describes its own keys
        return PART_OF[group].describe(parts[1:])
    if key == "eps":
        return "sigma units", "width of the smooth surrogate law (tuning only)"
    raise KeyError(key)


def describe_unit(key: str) -> str:
    """The unit of a public dotted key (``"m/s"`` for ``wind.mean.x``); ``"-"`` if none."""
    return _describe(key)[0]


def describe_keys(prefix: str = "", params: Params | None = None) -> pd.DataFrame:
    """Every settable key starting with ``prefix``: columns key, default, unit, allowed,
    meaning (one row per leaf, in the tree's order). ``law units``: N or N m under the paper
    law, the normalised channel's units (those of dsigma/dt) under the equivalent law.
    ``params``: the tree whose values are the defaults shown (default :class:`Params()`; a
    vehicle preset's, :func:`jaxquad.physics.presets.vehicle_params`)."""
    params = Params() if params is None else params
    rows = []
    for path in leaf_paths(params):
        key = public_name(path)
        if not key.startswith(prefix):
            continue
        unit, meaning = _describe(key)
        rows.append(
            {
                "key": key,
                "default": float(np.asarray(get(params, path))),
                "unit": unit,
                "allowed": allowed_range(path),
                "meaning": meaning,
            }
        )
    return pd.DataFrame(rows, columns=["key", "default", "unit", "allowed", "meaning"])


def format_keys(table: pd.DataFrame, width: int = WIDTH) -> str:
    """:func:`describe_keys` (or :func:`jaxquad.sim.settings_keys.describe_settings`) as text
    that fits ``width`` columns (:func:`jaxquad.key_table.format_rows`)."""
    return format_rows(table.to_dict("records"), width)
