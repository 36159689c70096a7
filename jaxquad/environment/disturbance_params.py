"""The parameters of the constant + sinusoid disturbance (``Params.disturbance``), their
allowed ranges, the keys' descriptions and when a run needs the disturbance at all.

The plug-in itself is :mod:`jaxquad.environment.disturbance`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jaxquad.physics.param_base import NON_NEGATIVE, Feature, Part, pytree

#: The components of the disturbance: world-frame forces, then body torques.
COMPONENTS = ("fx", "fy", "fz", "tx", "ty", "tz")


@pytree
@dataclass(frozen=True)
class Wave:
    """A constant plus a sinusoid: const + amp * sin(2 pi freq t + phase).

    Units of const and amp are those of the quantity (N or N m); freq in Hz, phase in rad.
    """

    const: Any = 0.0
    amp: Any = 0.0
    freq: Any = 0.0
    phase: Any = 0.0


@pytree
@dataclass(frozen=True)
class Disturbance:
    """External disturbance on the plant: forces fx, fy, fz [N] in the world frame, torques
    tx, ty, tz [N m] about the body axes, each a :class:`Wave`. Zero by default."""

    fx: Wave = field(default_factory=Wave)
    fy: Wave = field(default_factory=Wave)
    fz: Wave = field(default_factory=Wave)
    tx: Wave = field(default_factory=Wave)
    ty: Wave = field(default_factory=Wave)
    tz: Wave = field(default_factory=Wave)


def uses_disturbance(params) -> bool:
    """True when any disturbance amplitude or constant is non-zero (concrete values)."""
    d = params.disturbance
    return any(
        np.any(np.asarray(getattr(w, k)) != 0)
        for w in (d.fx, d.fy, d.fz, d.tx, d.ty, d.tz)
        for k in ("const", "amp")
    )


_WAVE = {
    "const": "constant part",
    "amp": "sinusoid amplitude",
    "freq": "sinusoid frequency",
    "phase": "sinusoid phase",
}


def describe(names: list[str]) -> tuple[str, str]:
    """(unit, meaning) of ``disturbance.<component>.<name>``."""
    component, last = names
    force = component.startswith("f")
    unit = {"freq": "Hz", "phase": "rad"}.get(last, "N" if force else "N m")
    frame = "world-frame force" if force else "body torque"
    return unit, f"{_WAVE[last]} of the {frame} {component}"


DISTURBANCE = Part(
    field="disturbance",
    cls=Disturbance,
    ranges={f"{c}.freq": NON_NEGATIVE for c in COMPONENTS},
    features=(Feature("disturbance", uses_disturbance, ("disturbance.",)),),
    describe=describe,
)
