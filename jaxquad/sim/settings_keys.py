"""``jaxquad keys settings``: the settings a spec sets at its top level and the static grid
axes, as a table (the engine's leaves are :func:`jaxquad.physics.keys.describe_keys`)."""

from __future__ import annotations

import dataclasses

import pandas as pd

from jaxquad.control.registry import CONTROLLERS
from jaxquad.references.registry import REFERENCES
from jaxquad.sim.settings import Settings


def describe_settings() -> pd.DataFrame:
    """The settings a spec sets at its top level, and the static grid axes
    (``settings.controller``, ``settings.dt_ctrl``: one compiled loop per value), with their
    defaults, units, allowed values and meaning (columns as :func:`describe_keys`)."""
    defaults = {f.name: f.default for f in dataclasses.fields(Settings)}
    rows = [
        ("settings.controller", defaults["controller"], "-", ", ".join(CONTROLLERS),
         "grid axis: the controllers flown (one compiled loop each); top level: controller"),
        ("settings.dt_ctrl", "= dt", "s", "a multiple of dt, > 0",
         "grid axis: controller sample times (one compiled loop each); top level: dt_ctrl"),
        ("reference", defaults["reference"], "-", ", ".join(REFERENCES), "reference to track"),
        ("T", defaults["T"], "s", "> 0, a multiple of dt", "horizon"),
        ("dt", defaults["dt"], "s", "> 0", "plant RK4 step"),
        ("aero_moment", defaults["aero_moment"], "-", "signed, paper", "form of the drag moment"),
        ("x64", defaults["x64"], "-", "true, false", "float64 instead of float32"),
        ("stability", defaults["stability"], "-", "true, false",
         "record the extrema of condition (3.4) along every run"),
        ("yaw", defaults["yaw"], "-", "constant, path", "position references: yaw set-point"),
        ("start", defaults["start"], "-", "trajectory, rest",
         "position references: start on the path or at rest"),
        ("max_position_error", defaults["max_position_error"], "m", "> 0",
         "position references: failure when |p - p_ref| exceeds this"),
    ]  # fmt: skip
    return pd.DataFrame(rows, columns=["key", "default", "unit", "allowed", "meaning"])
