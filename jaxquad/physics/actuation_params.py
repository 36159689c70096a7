"""The parameters of what goes wrong between the mixer and the airframe: a rotor fault
(``Params.fault``) and a payload step (``Params.payload``), their allowed ranges, the keys'
descriptions, the check that the vehicle flown keeps a positive mass and inertias, and when
a run needs either.

The plug-ins themselves are in :mod:`jaxquad.physics.actuation`. The rotors' efficiencies and
their fall time constant (``plant.eta1..4``, ``plant.tau_fall``) are the true vehicle's
(:class:`~jaxquad.physics.vehicle.Plant`); a run needs the actuation part for them too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from jaxquad.errors import ConfigError
from jaxquad.physics.param_base import FINITE, NON_NEGATIVE, Feature, Part, Range, pytree, whole


@pytree
@dataclass(frozen=True)
class RotorFault:
    """A rotor fault: from time ``t`` [s] on, rotor ``rotor`` (1..4) makes ``fraction`` (in
    [0, 1]; 0: no thrust at all) of its thrust and drag torque. ``fraction = 1`` (default):
    no fault."""

    rotor: Any = 1.0
    t: Any = 0.0
    fraction: Any = 1.0


@pytree
@dataclass(frozen=True)
class Payload:
    """A payload picked up (positive) or dropped (negative) at time ``t`` [s]: the true mass
    changes by ``m`` [kg] and the inertias by ``Ixx``, ``Iyy``, ``Izz`` [kg m^2]. The model
    (the controller) does not know. Zero (default): no change."""

    t: Any = 0.0
    m: Any = 0.0
    Ixx: Any = 0.0
    Iyy: Any = 0.0
    Izz: Any = 0.0


def uses_actuation(params) -> bool:
    """True when a rotor is not nominal: an efficiency below 1, a fault, or a fall time
    constant of its own (concrete values)."""
    p = params.plant
    effs = (p.eta1, p.eta2, p.eta3, p.eta4, params.fault.fraction)
    return any(np.any(np.asarray(v) != 1) for v in effs) or np.any(np.asarray(p.tau_fall) != -1)


def uses_payload(params) -> bool:
    """True when the payload changes the mass or an inertia (concrete values)."""
    q = params.payload
    return any(np.any(np.asarray(v) != 0) for v in (q.m, q.Ixx, q.Iyy, q.Izz))


#: The plant's quantities a payload changes, and their units.
_TOTALS = {"m": ("mass", "kg"), "Ixx": ("inertia Ixx", "kg m^2"),
           "Iyy": ("inertia Iyy", "kg m^2"), "Izz": ("inertia Izz", "kg m^2")}  # fmt: skip


def check_totals(params, dtype=np.float64) -> None:
    """Refuse a payload step that leaves the true vehicle with a mass or an inertia <= 0
    from ``payload.t`` on (``plant.m + payload.m`` and the same for each inertia, in
    ``dtype``, for every variant): the vehicle flown must exist at every time."""
    for k, (what, unit) in _TOTALS.items():
        base, step = np.broadcast_arrays(
            np.asarray(getattr(params.plant, k), float),
            np.asarray(getattr(params.payload, k), float),
        )
        base, step = base.ravel(), step.ravel()
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            total = (base.astype(dtype) + step.astype(dtype)).astype(float)
        bad = ~(total > 0)
        if bad.any():
            i = int(np.argmax(bad))
            where = f" (variant {i})" if total.size > 1 else ""
            raise ConfigError(
                f"payload.{k}",
                f"value {float(step[i])!r}{where} leaves a true {what} plant.{k} + payload.{k} "
                f"= {float(total[i]):g} {unit} from payload.t on; allowed: payload.{k} > "
                f"-plant.{k} = {-float(base[i]):g} (positive at every time)",
            )


_FAULT_KEYS = {
    "rotor": ("-", "the rotor that fails (1..4)"),
    "t": ("s", "time of the rotor fault"),
    "fraction": ("-", "thrust fraction the rotor keeps from then on (1: no fault, 0: none)"),
}
_PAYLOAD_KEYS = {
    "t": ("s", "time of the payload step"),
    "m": ("kg", "mass added (negative: dropped) at the payload step"),
    "Ixx": ("kg m^2", "inertia about body x added at the payload step"),
    "Iyy": ("kg m^2", "inertia about body y added at the payload step"),
    "Izz": ("kg m^2", "inertia about body z added at the payload step"),
}

# Checks against the horizon (a fault or payload time in [0, T]) are in
# jaxquad.sim.features.check_horizon.
FAULT = Part(
    field="fault",
    cls=RotorFault,
    ranges={
        "rotor": Range(lambda v: (v >= 1) & (v <= 4) & whole(v), "one of 1, 2, 3, 4"),
        "t": NON_NEGATIVE,
        "fraction": Range(lambda v: (v >= 0) & (v <= 1), "in [0, 1]"),
    },
    features=(
        Feature(
            "actuation",
            uses_actuation,
            ("fault.", "plant.eta1", "plant.eta2", "plant.eta3", "plant.eta4", "plant.tau_fall"),
        ),
    ),
    describe=lambda names: _FAULT_KEYS[names[-1]],
)
PAYLOAD = Part(
    field="payload",
    cls=Payload,
    # changes of the mass and inertias: any sign, as long as the totals stay positive
    ranges={"t": NON_NEGATIVE, **{k: FINITE for k in ("m", "Ixx", "Iyy", "Izz")}},
    features=(Feature("payload", uses_payload, ("payload.",)),),
    describe=lambda names: _PAYLOAD_KEYS[names[-1]],
    check=check_totals,
)
