"""What can go wrong between the mixer and the airframe: rotor efficiency and faults, motors
that spin down at another rate than they spin up, and a payload the model does not know.

Pure functions of one vehicle at time t; :mod:`jaxquad.sim.stages` applies them per plant
step when ``Settings.actuation`` / ``Settings.payload`` are on.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from jaxquad.physics.actuation_params import Payload, RotorFault
from jaxquad.physics.state import Rotors
from jaxquad.physics.vehicle import Plant


def efficiencies(t, plant: Plant, fault: RotorFault) -> Rotors:
    """Thrust (and drag-torque) factor of each rotor at time t [s]: its efficiency eta_i,
    times the fault's ``fraction`` for the faulty rotor once t >= ``fault.t``."""
    etas = (plant.eta1, plant.eta2, plant.eta3, plant.eta4)
    struck = t >= fault.t
    return Rotors(
        *(
            eta * jnp.where(struck & (fault.rotor == i), fault.fraction, 1.0)
            for i, eta in enumerate(etas, start=1)
        )
    )


def motor_lag(w: Rotors, w_cmd: Rotors, tau_rise, tau_fall, dt) -> Rotors:
    """Rotor speeds after dt of first-order lag towards w_cmd, with time constant
    ``tau_rise`` while a rotor speeds up and ``tau_fall`` while it slows down (-1: the same
    as ``tau_rise``). Exact for a held command: the speed approaches it monotonically, so
    the direction does not change within the step."""
    fall = jnp.where(tau_fall < 0, tau_rise, tau_fall)
    out = []
    for wi, c in zip(w, w_cmd):
        tau = jnp.where(c >= wi, tau_rise, fall)
        keep = jnp.exp(-dt / jnp.maximum(tau, 1e-30))
        out.append(c + keep * (wi - c))
    return Rotors(*out)


def plant_at(t, plant: Plant, payload: Payload) -> Plant:
    """The true vehicle at time t [s]: mass and inertias changed by the payload from
    ``payload.t`` on."""
    on = t >= payload.t

    def step(v, dv):
        return v + jnp.where(on, dv, 0.0)

    return dataclasses.replace(
        plant,
        m=step(plant.m, payload.m),
        Ixx=step(plant.Ixx, payload.Ixx),
        Iyy=step(plant.Iyy, payload.Iyy),
        Izz=step(plant.Izz, payload.Izz),
    )
