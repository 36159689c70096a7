"""The rotor-fault and payload studies of ``jaxquad report realism``, on each preset of
:data:`VEHICLES` (nominal plant, float64, every control sample recorded).

* :func:`rotor_faults`: one rotor's thrust cut to a fraction at t_f (attitude reference);
  which channel leaves its bounds first (its error past :data:`OUT_OF_BOUNDS`) and when the
  vehicle fails.
* :func:`payload_steps`: a payload picked up and dropped in hover, unknown to the model,
  scaled with the vehicle (:data:`PAYLOAD_SHARE` of its mass at :data:`PAYLOAD_ARM` of its
  arm below the centre: the paper's +-0.2 kg at 0.1 m): the altitude's transient and the
  hover thrust before and after.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from jaxquad.physics.param_keys import with_values
from jaxquad.physics.presets import vehicle_params
from jaxquad.physics.state import CHANNELS
from jaxquad.sim.batch import simulate
from jaxquad.sim.failure import Reason
from jaxquad.sim.settings import Settings

#: The presets the fault and payload studies fly.
VEHICLES = ("paper", "crazyflie")
#: The controllers they fly (each with the preset's gains).
CONTROLLERS = ("st-equivalent", "smc", "pid", "st-implicit")
#: A channel is out of bounds when its tracking error exceeds this: 0.5 m of altitude, 0.5 rad
#: of attitude (far outside any tracking, well inside the angle bound of SPEC 8).
OUT_OF_BOUNDS = {"z": 0.5, "phi": 0.5, "theta": 0.5, "psi": 0.5}
#: Rotor 1 keeps these fractions of its thrust from FAULT_T [s] on, in a flight of FAULT_T_END [s].
FRACTIONS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.3, 0.0)
FAULT_ROTOR, FAULT_T, FAULT_T_END = 1, 2.0, 6.0
#: The payload picked up (+) and dropped (-), as a share of the vehicle's mass, its distance
#: below the centre as a share of the arm, the step's time and the flight's end [s].
PAYLOAD_SHARE, PAYLOAD_ARM = (0.4, -0.4), 0.2
PAYLOAD_T, PAYLOAD_T_END = 3.0, 8.0
#: The outcome columns every table jaxquad writes carries (one flight per row here).
OUTCOME_COLUMNS = ("outcome", "converged", "lost", "t_lost")


def _outcome(result) -> dict:
    """One flight's outcome columns (:meth:`jaxquad.sim.result.Result.to_dict`, at the default
    tolerance; an attitude or hover reference is never lost), t_lost NaN when not lost."""
    d = result.to_dict()
    row = {k: d[k] for k in OUTCOME_COLUMNS}
    row["t_lost"] = np.nan if row["t_lost"] is None else float(row["t_lost"])
    return row


def inputs() -> dict:
    """The studies' inputs (for the report's identity)."""
    return {
        "vehicles": VEHICLES,
        "controllers": CONTROLLERS,
        "bounds": OUT_OF_BOUNDS,
        "fault": (FRACTIONS, FAULT_ROTOR, FAULT_T, FAULT_T_END),
        "payload": (PAYLOAD_SHARE, PAYLOAD_ARM, PAYLOAD_T, PAYLOAD_T_END),
    }


def _first_out(traj, t_from: float) -> tuple[str, float]:
    """The channel whose error first exceeds :data:`OUT_OF_BOUNDS` after ``t_from``, and when (each
    channel's output is the state of its name: z, phi, theta, psi)."""
    t = np.asarray(traj.t)
    best = ("none", np.nan)
    for ch in CHANNELS:
        e = np.abs(np.asarray(getattr(traj.r, ch)) - np.asarray(getattr(traj.s, ch)))
        past = np.flatnonzero((t >= t_from) & ~(e <= OUT_OF_BOUNDS[ch]))
        if len(past) and (np.isnan(best[1]) or t[past[0]] < best[1]):
            best = (ch, float(t[past[0]]))
    return best


def rotor_faults(
    vehicle: str = "paper",
    fractions=FRACTIONS,
    controllers=CONTROLLERS,
    rotor: int = FAULT_ROTOR,
    t_fault: float = FAULT_T,
    T: float = FAULT_T_END,
) -> tuple[pd.DataFrame, dict]:
    """Rotor ``rotor`` keeps ``fraction`` of its thrust from ``t_fault`` [s] on (attitude
    reference, the preset ``vehicle``'s nominal plant, float64, horizon ``T`` [s]).

    Returns:
        (table: vehicle, controller, fraction, first channel out of bounds, t out [s],
        diverged, t_diverged [s], reason and :data:`OUTCOME_COLUMNS`; trajectories by
        (vehicle, controller, fraction)).
    """
    rows, trajs = [], {}
    base = vehicle_params(vehicle)
    for name in controllers:
        s = Settings(controller=name, T=T, x64=True, record_every=1, actuation=True)
        for fr in fractions:
            values = {"fault.rotor": float(rotor), "fault.t": t_fault, "fault.fraction": fr}
            r = simulate(with_values(base, values), s)
            ch, t_out = _first_out(r.trajectory, t_fault)
            rows.append(
                {
                    "vehicle": vehicle,
                    "controller": name,
                    "fraction": fr,
                    "first channel out of bounds": ch,
                    "t out [s]": t_out,
                    "diverged": bool(r.diverged),
                    "t_diverged [s]": float(r.t_diverged),
                    "reason": Reason(int(r.reason)).label,
                    **_outcome(r),
                }
            )
            trajs[(vehicle, name, fr)] = r.trajectory
    return pd.DataFrame(rows), trajs


def _payload_row(tr, dm: float, g: float, t_step: float, T: float, diverged: bool) -> dict:
    """The transient of one payload flight: peak |z error| after the step [m], settling to
    1 cm [s], mean thrust over the half second before the step and the last one [N]."""
    t, e = np.asarray(tr.t), np.abs(np.asarray(tr.r.z) - np.asarray(tr.s.z))
    u1 = np.asarray(tr.u.z)
    after = t >= t_step
    outside = np.flatnonzero(after & (e > 0.01))
    settle = float(t[outside[-1]] - t_step) if len(outside) else 0.0
    before_u = u1[(t >= t_step - 0.5) & (t < t_step)].mean()
    after_u = u1[t >= T - 0.5].mean()
    return {
        "dm [kg]": dm,
        "peak z error [m]": float(e[after].max()),
        "settling to 1 cm [s]": settle if not diverged else np.nan,
        "thrust before [N]": before_u,
        "thrust after [N]": after_u,
        "change / (dm g)": (after_u - before_u) / (dm * g),
        "diverged": diverged,
    }


def payload_steps(
    vehicle: str = "paper",
    shares=PAYLOAD_SHARE,
    controllers=CONTROLLERS,
    t_step: float = PAYLOAD_T,
    T: float = PAYLOAD_T_END,
) -> tuple[pd.DataFrame, dict]:
    """Hover at 1 m (started there); a payload of ``share`` x the preset's mass picked up (+)
    or dropped (-) at ``t_step`` [s]; about x and y it adds the inertia dm r^2 of a point
    mass r = :data:`PAYLOAD_ARM` x ``plant.l`` below the centre.

    Returns:
        (table: vehicle, controller, dm [kg], peak z error after the step [m], settling time
        to 1 cm [s], thrust before and after [N], their difference over dm g, diverged,
        :data:`OUTCOME_COLUMNS`; trajectories by (vehicle, controller, dm)).
    """
    rows, trajs = [], {}
    base = vehicle_params(vehicle)
    m, g, r_arm = float(base.plant.m), float(base.plant.g), PAYLOAD_ARM * float(base.plant.l)
    for name in controllers:
        s = Settings(controller=name, reference="hover", T=T, x64=True, record_every=1)
        for share in shares:
            dm = share * m
            di = dm * r_arm**2
            values = {"init.z": 1.0, "payload.t": t_step, "payload.m": dm}
            values.update({"payload.Ixx": di, "payload.Iyy": di})
            r = simulate(with_values(base, values), dataclasses.replace(s, payload=True))
            row = _payload_row(r.trajectory, dm, g, t_step, T, bool(r.diverged))
            rows.append({"vehicle": vehicle, "controller": name, **row, **_outcome(r)})
            trajs[(vehicle, name, dm)] = r.trajectory
    return pd.DataFrame(rows), trajs
