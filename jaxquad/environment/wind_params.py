"""The parameters of the wind (``Params.wind``: mean, Dryden turbulence, 1-cosine gusts), their
allowed ranges, the keys' descriptions and when a run needs the wind and its turbulence.

The plug-in itself is :mod:`jaxquad.environment.wind` (the turbulence's filters:
:mod:`jaxquad.environment.dryden`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import jax
import numpy as np

from jaxquad.physics.param_base import (
    FINITE,
    NON_NEGATIVE,
    POSITIVE,
    Feature,
    Part,
    Range,
    pytree,
)


@pytree
@dataclass(frozen=True)
class Vec3:
    """A world-frame vector: x, y, z components (z up)."""

    x: Any = 0.0
    y: Any = 0.0
    z: Any = 0.0


@pytree
@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence, MIL-F-8785C low-altitude form (:mod:`jaxquad.environment.dryden`).

    Attributes:
        w20: wind speed at 20 ft (6.1 m) [m/s], which sets the intensities (sigma_w = 0.1 w20,
            sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, h in ft); 0 (default) is
            no turbulence.
        altitude: the altitude the length scales and intensities are taken at [m], in
            [3.048, 304.8] (10 to 1000 ft, where the low-altitude form holds).
        v_min: the least speed [m/s] at which the frozen field is carried past the vehicle
            (Taylor's hypothesis with V = max(|wind.mean|, v_min): a hovering vehicle sees the
            field blown past it by the mean wind).
    """

    w20: Any = 0.0
    altitude: Any = 10.0
    v_min: Any = 1.0


@pytree
@dataclass(frozen=True)
class Gust:
    """A discrete 1-cosine gust on one world axis: amp/2 (1 - cos(2 pi (t - start) /
    duration)) for start <= t <= start + duration, zero otherwise (peak ``amp`` [m/s] at
    mid-duration). ``start`` [s], ``duration`` [s] > 0."""

    start: Any = 0.0
    duration: Any = 1.0
    amp: Any = 0.0


@pytree
@dataclass(frozen=True)
class Gusts:
    """One :class:`Gust` per world axis."""

    x: Gust = field(default_factory=Gust)
    y: Gust = field(default_factory=Gust)
    z: Gust = field(default_factory=Gust)


@pytree
@dataclass(frozen=True)
class Wind:
    """The air's velocity [m/s] in the world frame: mean + Dryden turbulence + gusts
    (:mod:`jaxquad.environment.wind`). Translational drag acts on the airspeed (v - v_wind).
    Still air by default."""

    mean: Vec3 = field(default_factory=Vec3)
    turbulence: Turbulence = field(default_factory=Turbulence)
    gust: Gusts = field(default_factory=Gusts)


def uses_wind(params) -> bool:
    """True when the air moves: a mean wind, turbulence or a gust amplitude (concrete)."""
    w = params.wind
    moving = (w.mean, w.turbulence.w20, w.gust.x.amp, w.gust.y.amp, w.gust.z.amp)
    return any(np.any(np.asarray(v) != 0) for v in jax.tree.leaves(moving))


def uses_turbulence(params) -> bool:
    """True when the Dryden turbulence is not zero (concrete ``wind.turbulence.w20``)."""
    return bool(np.any(np.asarray(params.wind.turbulence.w20) != 0))


RANGES = {
    **{f"mean.{a}": FINITE for a in "xyz"},
    "turbulence.w20": NON_NEGATIVE,
    "turbulence.altitude": Range(
        lambda v: (v >= 3.048) & (v <= 304.8),
        "in [3.048, 304.8] (10 to 1000 ft, the low-altitude form)",
    ),
    "turbulence.v_min": POSITIVE,
    **{f"gust.{a}.start": NON_NEGATIVE for a in "xyz"},
    **{f"gust.{a}.duration": POSITIVE for a in "xyz"},
    **{f"gust.{a}.amp": FINITE for a in "xyz"},
}

_KEYS = {
    "w20": ("m/s", "Dryden turbulence: wind speed at 20 ft (0: none); sets the intensities"),
    "altitude": ("m", "Dryden turbulence: altitude of the length scales and intensities"),
    "v_min": ("m/s", "Dryden turbulence: least speed the frozen field passes the vehicle at"),
    "start": ("s", "start of the 1-cosine gust"),
    "duration": ("s", "duration of the 1-cosine gust"),
    "amp": ("m/s", "peak speed of the 1-cosine gust (0: none)"),
}


def describe(names: list[str]) -> tuple[str, str]:
    """(unit, meaning) of ``wind.mean.<axis>``, ``wind.turbulence.<name>`` or
    ``wind.gust.<axis>.<name>``."""
    if names[0] == "mean":
        return "m/s", f"mean wind, world {names[-1]} component"
    unit, meaning = _KEYS[names[-1]]
    if names[0] == "turbulence":
        return unit, meaning
    return unit, f"{meaning} along world {names[1]}"


WIND = Part(
    field="wind",
    cls=Wind,
    ranges=RANGES,
    features=(
        Feature("wind", uses_wind, ("wind.",)),
        # the Dryden filters run only when the turbulence is (or may be) non-zero: a mean wind
        # alone then reaches the vehicle through drag only, as the model says
        Feature("turbulence", uses_turbulence, ("wind.turbulence.",)),
    ),
    describe=describe,
)
