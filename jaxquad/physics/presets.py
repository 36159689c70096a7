"""Vehicle presets: published airframes as values of the parameter tree.

A preset sets the true vehicle (``plant.*``) and the controller's model (``model.*``) alike,
the actuator limits its source gives (``plant.w_max``, ``plant.tau_motor``) and gains that
fly it; every key a user gives (``--set``, a spec's ``[fixed]``, grid and Monte Carlo
fields) is applied after it and overrides either. ``paper`` (Table II, the default) sets
nothing: it is :class:`~jaxquad.physics.params.Params` as it is, so every result flown
without a preset is unchanged.

The numbers, their sources, how each was derived and what the mapping onto jaxquad's model
leaves out are in ``docs/vehicles.md``; the essentials:

* The Crazyflie and the Hummingbird are X frames: ``plant.frame`` and ``model.frame`` are
  ``"x"`` (:mod:`jaxquad.physics.frame`), the rotors on the diagonals at the source's arm
  ``l = arm`` (RotorPy's ``d``, its ``rotor_pos``), and the mixer spreads a roll or pitch
  torque over all four rotors. ``paper`` stays ``"+"``.
* RotorPy gives parasitic drag only as quadratic coefficients (c_Dx.. [N/(m/s)^2]) and no
  rotational friction, so the presets' linear drag k1..k6 are 0, not invented; the
  airspeed-dependent aerodynamics belong to ``aero.*`` leaves, set in each preset's
  :attr:`Vehicle.aero` (RotorPy's values for both presets, the Hummingbird's translational
  lift k_h included).
* Gains: the equivalent-control laws act on the normalised loop (units of dsigma), so the
  super-twisting gains of Table I do not depend on mass or inertia; flown on both presets
  they converge unchanged. What does change is the actuator: a motor time constant tau
  longer than 1/30 s limits how fast a loop may be. The defaults of ``pid`` place its loop
  at a triple pole s = -10 rad/s (kp 300, ki 1000, kd 30 = 3w^2, w^3, 3w with w = 10), and
  ``smc``'s switching gain K = 10 belongs to the same time scale; a preset with
  tau_motor > 1/30 s scales both by s = 1 / (30 tau_motor), i.e. w = 1 / (3 tau_motor)
  (:func:`lag_scaled_gains`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from jaxquad.errors import ConfigError
from jaxquad.physics.frame import FRAMES
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.physics.state import CHANNELS

#: The preset every run flies unless told otherwise.
DEFAULT_VEHICLE = "paper"

#: Leaves of the true vehicle that the model does not have (actuator limits).
PLANT_ONLY = ("w_max", "tau_motor")


@dataclass(frozen=True)
class Vehicle:
    """One preset (module docstring).

    Attributes:
        name: what ``--vehicle`` and ``vehicle = "..."`` take.
        title: the airframe in a few words.
        source: authors, title, table or file, year: where the numbers come from.
        frame: ``"+"`` or ``"x"``: the source's rotor layout, flown as it is (set on
            ``plant.frame`` and ``model.frame``).
        arm: the source's distance from the centre to a rotor axis [m] (``l``).
        vehicle: values of the model's leaves (names of :class:`Model`: ``m``, ``l``, ...,
            SI units), set on ``plant.*`` and ``model.*`` alike.
        plant: actuator leaves of the true vehicle only (``w_max`` [rad/s], ``tau_motor``
            [s]).
        gains: dotted ``gains.*`` keys the preset sets (its controllers' gains).
        aero: dotted ``aero.*`` keys of the airspeed-dependent aerodynamics
            (:mod:`jaxquad.physics.aerodynamics`), from the source (``docs/realism.md``,
            "Aerodynamics"); their non-zero values turn ``Settings.aero`` on.
        notes: how each number that is not copied from the source was derived.
    """

    name: str
    title: str
    source: str
    frame: str
    arm: float
    vehicle: Mapping[str, float] = field(default_factory=dict)
    plant: Mapping[str, float] = field(default_factory=dict)
    gains: Mapping[str, float] = field(default_factory=dict)
    aero: Mapping[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def values(self) -> dict[str, float]:
        """Every dotted key the preset sets, canonical (``plant.m``, ``model.m``, ...,
        ``gains.z.kp``): what :func:`vehicle_params` applies to the default tree."""
        out = {}
        for group in ("plant", "model"):
            out.update({f"{group}.{k}": float(v) for k, v in self.vehicle.items()})
            out[f"{group}.frame"] = FRAMES[self.frame]
        out.update({f"plant.{k}": float(v) for k, v in self.plant.items()})
        out.update({k: float(v) for k, v in self.gains.items()})
        out.update({k: float(v) for k, v in self.aero.items()})
        return out


#: Time constant [s] up to which the default gains' time scale (10 rad/s) is kept.
TAU_FAST = 1.0 / 30.0


def lag_scaled_gains(tau_motor: float) -> dict[str, float]:
    """The gains a motor time constant ``tau_motor`` [s] needs (module docstring): none for
    tau_motor <= 1/30 s; else ``pid`` at a triple pole w = 1 / (3 tau_motor) (kp = 3 w^2
    [1/s^2], ki = w^3 [1/s^3], kd = 3 w [1/s]) and ``smc``/``smc-sat``'s switching gain
    K = 10 s (s = 1 / (30 tau_motor), the defaults' time scale shrunk alike), in every
    channel."""
    if tau_motor <= TAU_FAST:
        return {}
    s = TAU_FAST / tau_motor  # the time-scale factor, < 1
    w = 10.0 * s  # = 1 / (3 tau_motor)
    per_channel = {"kp": 3.0 * w * w, "ki": w**3, "kd": 3.0 * w, "K": 10.0 * s}
    return {f"gains.{ch}.{g}": v for ch in CHANNELS for g, v in per_channel.items()}


_ROTORPY = (
    "Folk, Paulos & Kumar, 'RotorPy: A Python-based Multirotor Simulator with Aerodynamics "
    "for Education and Research' (arXiv 2306.04485, 2023), file "
)

# RotorPy's crazyflie_params.py (spencerfolk/rotorpy; tau_m from pull request #35, 2026)
_CF_ARM = 0.043  # d [m], rotors at d (+-1/sqrt 2, +-1/sqrt 2, 0)
_CF_TAU = 0.072  # tau_m [s]
CRAZYFLIE = Vehicle(
    name="crazyflie",
    title="Bitcraze Crazyflie 2.x (30 g nano quadrotor, X frame)",
    source=_ROTORPY
    + "rotorpy/vehicles/crazyflie_params.py: mass, inertia, arm, k_eta, k_m (RotorPy "
    "cites Förster, 'System Identification of the Crazyflie 2.0 Nano Quadrocopter', ETH "
    "Zurich bachelor thesis, 2015), rotor_speed_max; tau_m = 0.072 s from Eschmann, "
    "Albani & Loianno, 'Data-Driven System Identification of Quadrotors Subject to Motor "
    "Delays' (arXiv 2404.07837, IROS 2024), as RotorPy adopted it",
    frame="x",
    arm=_CF_ARM,
    vehicle={
        "m": 0.03,  # mass [kg]
        "l": _CF_ARM,  # arm d [m], centre to each rotor (X frame)
        "Ixx": 1.43e-5,  # [kg m^2]
        "Iyy": 1.43e-5,
        "Izz": 2.89e-5,
        "Jr": 0.0,  # not given by the source
        "b": 2.3e-8,  # k_eta [N s^2] (N/(rad/s)^2)
        "d": 7.8e-10,  # k_m [N m s^2]
        **{f"k{i}": 0.0 for i in range(1, 7)},  # source: no linear drag (c_D* = 0 there)
        "g": 9.81,
    },
    plant={"w_max": 2500.0, "tau_motor": _CF_TAU},
    gains=lag_scaled_gains(_CF_TAU),
    # RotorPy's crazyflie_params.py (the version with tau_m = 0.072 s): c_Dx = c_Dy = c_Dz =
    # 0, k_d = 10.2506e-7, k_z = 7.553e-7 (cited to Förster 2015), k_h = 0, k_flap = 0
    aero={"aero.k_d": 10.2506e-7, "aero.k_z": 7.553e-7},
    notes=(
        "frame 'x', l = d = 0.043 m: RotorPy's rotor_pos, d (+-1/sqrt 2, +-1/sqrt 2, 0)",
        "b = k_eta = 2.3e-8 N s^2 (RotorPy: inferred from 14.5 g thrust at 2500 rad/s)",
        "d = k_m = 7.8e-10 N m s^2 (yaw moment coefficient)",
        "Jr = 0: the source gives no rotor inertia, so the gyroscopic term is left out "
        "rather than guessed (plant.Jr sweeps it)",
        "k1..k3 = 0: RotorPy's parasitic drag is quadratic and 0 for the Crazyflie; "
        "k4..k6 = 0: no rotational friction given",
        "w_max = rotor_speed_max = 2500 rad/s; tau_motor = tau_m = 0.072 s",
        "gains: super-twisting Table I unchanged (flown: converges); pid and smc scaled "
        "for tau_motor = 0.072 s > 1/30 s: w = 1/(3 tau) = 4.63 rad/s",
    ),
)

# RotorPy's hummingbird_params.py (spencerfolk/rotorpy)
_HB_ARM = 0.17  # d [m], rotors at d (+-1/sqrt 2, +-1/sqrt 2, 0)
_HB_TAU = 0.005  # tau_m [s]
HUMMINGBIRD = Vehicle(
    name="hummingbird",
    title="AscTec Hummingbird (0.5 kg, 0.34 m rotor to rotor, X frame)",
    source=_ROTORPY
    + "rotorpy/vehicles/hummingbird_params.py: mass, inertia, arm, k_eta, k_m, tau_m, "
    "rotor_speed_max (RotorPy cites a University of New Mexico ECE thesis, "
    "digitalrepository.unm.edu ece_etds 1189, and IEEE Xplore document 7991501)",
    frame="x",
    arm=_HB_ARM,
    vehicle={
        "m": 0.5,
        "l": _HB_ARM,
        "Ixx": 3.65e-3,
        "Iyy": 3.68e-3,
        "Izz": 7.03e-3,
        "Jr": 0.0,
        "b": 5.57e-6,  # k_eta
        "d": 1.36e-7,  # k_m
        **{f"k{i}": 0.0 for i in range(1, 7)},
        "g": 9.81,
    },
    plant={"w_max": 1500.0, "tau_motor": _HB_TAU},
    gains=lag_scaled_gains(_HB_TAU),
    # RotorPy's hummingbird_params.py: c_Dx = c_Dy = 0.5e-2, c_Dz = 1e-2 N/(m/s)^2,
    # k_d = 1.19e-4, k_z = 2.32e-4, k_flap = 0 (rotor_radius = 0.10 m); k_h = 3.39e-3
    # N/(m/s)^2 in the version that lists it (its older commits ce0fac1, 4d7fca1 have none)
    aero={
        "aero.c_Dx": 0.5e-2,
        "aero.c_Dy": 0.5e-2,
        "aero.c_Dz": 1e-2,
        "aero.k_d": 1.19e-4,
        "aero.k_z": 2.32e-4,
        "aero.k_h": 3.39e-3,
    },
    notes=(
        "frame 'x', l = d = 0.17 m: RotorPy's rotor_pos, d (+-1/sqrt 2, +-1/sqrt 2, 0)",
        "b = k_eta = 5.57e-6 N s^2; d = k_m = 1.36e-7 N m s^2",
        "Jr = 0: the source gives no rotor inertia",
        "k1..k3 = 0: the source's parasitic drag is quadratic (c_Dx = c_Dy = 0.005, "
        "c_Dz = 0.01 N/(m/s)^2), for aero.*; k4..k6 = 0: no rotational friction given",
        "w_max = rotor_speed_max = 1500 rad/s; tau_motor = tau_m = 0.005 s",
        "gains: the defaults (tau_motor <= 1/30 s); every controller flown: converges",
    ),
)

PAPER = Vehicle(
    name="paper",
    title="the paper's vehicle (Table II: 0.5 kg, 0.5 m arm, '+' frame)",
    source="'Trajectory Control of Quadcopter by Designing Second Order SMC Controller', "
    "Table II (vehicle) and Table I (gains); no identified airframe behind it. "
    "docs/model.md section 4",
    frame="+",
    arm=0.5,
    notes=("the defaults of the parameter tree, unchanged; no rotor-speed limit or lag",),
)

#: Every preset by name, in the order ``jaxquad vehicles`` lists them.
VEHICLES: dict[str, Vehicle] = {v.name: v for v in (PAPER, CRAZYFLIE, HUMMINGBIRD)}


def check_vehicle(name, where: str = "vehicle") -> Vehicle:
    """The preset called ``name``; :class:`ConfigError` naming ``where`` and the allowed
    names for anything else."""
    if not isinstance(name, str) or name not in VEHICLES:
        raise ConfigError(where, f"unknown vehicle {name!r}; allowed: {', '.join(VEHICLES)}")
    return VEHICLES[name]


def vehicle_lines(name: str) -> list[str]:
    """The markdown line a report's "What was run" gives the vehicle: none for ``paper``
    (the default, so the reports of the paper's vehicle read as they always did)."""
    if name == DEFAULT_VEHICLE:
        return []
    v = check_vehicle(name)
    return [f"* vehicle `{v.name}`: {v.title} (preset; values and sources: docs/vehicles.md)"]


def vehicle_params(name: str = DEFAULT_VEHICLE, base: Params | None = None) -> Params:
    """The parameter tree of preset ``name``: ``base`` (default :class:`Params()`) with every
    value the preset sets (:meth:`Vehicle.values`). ``vehicle_params("paper")`` is
    ``Params()``. Raises :class:`ConfigError` (field ``vehicle``) for an unknown name."""
    base = Params() if base is None else base
    return with_values(base, check_vehicle(name).values())
