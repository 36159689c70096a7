"""The flight-realism studies behind ``jaxquad report realism`` (a pandas table each).

* :func:`jaxquad.runs.realism.wind_delay` runs ``sweeps/wind_delay.toml`` (turbulence intensity x sensor latency,
  Monte Carlo plants per cell) once per configuration: Table I gains and the tuned gains of
  ``reports/tuning/tune_equivalent/gains.toml`` under st-equivalent, and every other
  controller with its default gains. Each run is an ordinary sweep folder.
* :func:`failure_boundary` reads those tables: per turbulence intensity, the smallest latency
  at which at least half of the plants do not converge (diverged, lost, or a final error
  above the spec's tolerance: :func:`jaxquad.sim.convergence.judge`).
* :func:`rotor_faults`: one rotor's thrust cut to a fraction at t_f; which channel leaves
  its bounds first (its error past :data:`OUT_OF_BOUNDS`) and when the vehicle fails.
* :func:`payload_steps`: a payload picked up and dropped in hover, unknown to the model: the
  transient of the altitude and the hover thrust before and after.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pandas as pd

from jaxquad.control.registry import CONTROLLERS
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.physics.state import CHANNELS
from jaxquad.sim.batch import simulate
from jaxquad.sim.convergence import judge, outcomes
from jaxquad.sim.failure import Reason
from jaxquad.sim.settings import Settings
from jaxquad.spec.values import read_toml

SPEC = "sweeps/wind_delay.toml"
TUNED_GAINS = "reports/tuning/tune_equivalent/gains.toml"
#: A channel is out of bounds when its tracking error exceeds this: 0.5 m of altitude, 0.5 rad
#: of attitude (far outside any tracking, well inside the angle bound of SPEC 8).
OUT_OF_BOUNDS = {"z": 0.5, "phi": 0.5, "theta": 0.5, "psi": 0.5}


def configurations(spec_path: str = SPEC, tuned_gains: str | None = TUNED_GAINS) -> dict:
    """Label -> the spec's TOML mapping of each wind x delay run."""
    raw = read_toml(spec_path)
    base = raw.get("controller", "st-equivalent")
    runs = {f"{base}, Table I gains": dict(raw, name="wind_delay_table_i")}
    if tuned_gains and os.path.exists(tuned_gains):
        rel = os.path.relpath(tuned_gains, os.path.dirname(os.path.abspath(spec_path)))
        runs[f"{base}, tuned gains"] = dict(raw, name="wind_delay_tuned", gains_file=rel)
    for name in CONTROLLERS:
        if name != base:
            runs[name] = dict(raw, controller=name, name=f"wind_delay_{name}")
    return runs


def realism_identity(spec_path: str = SPEC, tuned_gains: str | None = None) -> dict:
    """What the report's run is: the wind x delay spec's content, the tuned gains file's
    (if there is one), jaxquad's version (the fault and payload studies are code)."""
    from jaxquad.spec.values import read_toml
    from jaxquad.store.manifest import digest, file_sha256
    from jaxquad.store.provenance import package_version

    gains = TUNED_GAINS if tuned_gains is None else tuned_gains
    return {
        "spec": "realism",
        "spec_path": spec_path,
        "tuned_gains": gains,
        "spec_sha256": digest(read_toml(spec_path), file_sha256(gains)),
        "jaxquad": package_version("jaxquad"),
    }


def not_converged(df: pd.DataFrame, tolerance: float, position_tolerance: float) -> pd.Series:
    """The plants a sweep's summary does not count as converged: diverged, lost (position
    references) or unsettled (:func:`jaxquad.sim.convergence.judge`)."""
    return pd.Series(~judge(df, tolerance, position_tolerance)["converged"], index=df.index)


def failure_boundary(tables: dict, x: str = "wind.turbulence.w20", y: str = "sensor.latency"):
    """Per configuration and value of ``x``: the smallest ``y`` at which at least half of the
    plants do not converge (NaN: none within the grid); and per configuration how all its
    flights ended (shares diverged, lost for position references, unsettled, converged:
    :func:`jaxquad.sim.convergence.outcomes`) with the mean indices of the flown ones.

    The tables carry ``not_converged`` and the ``tolerance`` and ``position_tolerance``
    they were judged with (as :func:`wind_delay` returns them)."""
    rows = []
    for label, df in tables.items():
        cells = df.groupby([x, y])[["not_converged", "diverged"]].mean().reset_index()
        for xv, group in cells.groupby(x):
            bad = group[group["not_converged"] >= 0.5]
            rows.append(
                {
                    "configuration": label,
                    x: xv,
                    f"first {y} not converged": float(bad[y].min()) if len(bad) else np.nan,
                }
            )
    boundary = pd.DataFrame(rows)
    overall = pd.DataFrame([_overall_row(label, df) for label, df in tables.items()])
    return boundary, overall


def _overall_row(label: str, df: pd.DataFrame) -> dict:
    counted = outcomes(df, df["tolerance"].iloc[0], df["position_tolerance"].iloc[0])
    flown = df.loc[~df["diverged"].astype(bool)]
    ends = ["diverged", *(["lost"] if counted["position"] else []), "unsettled", "converged"]
    return {
        "configuration": label,
        **{end: counted[end] / counted["n"] for end in ends},
        "z.ITAE (mean, flown)": flown["z.ITAE"].mean(),
        "phi.ITAE (mean, flown)": flown["phi.ITAE"].mean(),
        "phi.chattering (mean, flown)": flown["phi.chattering"].mean(),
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
    fractions=(1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.3, 0.0),
    controllers=("st-equivalent", "smc", "pid", "st-implicit"),
    rotor: int = 1,
    t_fault: float = 2.0,
    T: float = 6.0,
) -> tuple[pd.DataFrame, dict]:
    """Rotor ``rotor`` keeps ``fraction`` of its thrust from ``t_fault`` on (attitude
    reference, nominal plant, float64).

    Returns:
        (table: controller, fraction, first channel out of bounds, t out [s], diverged, t_diverged
        [s], reason; trajectories by (controller, fraction) for the figures).
    """
    rows, trajs = [], {}
    for name in controllers:
        s = Settings(controller=name, T=T, x64=True, record_every=1, actuation=True)
        for fr in fractions:
            params = with_values(
                Params(), {"fault.rotor": float(rotor), "fault.t": t_fault, "fault.fraction": fr}
            )
            r = simulate(params, s)
            ch, t_out = _first_out(r.trajectory, t_fault)
            rows.append(
                {
                    "controller": name,
                    "fraction": fr,
                    "first channel out of bounds": ch,
                    "t out [s]": t_out,
                    "diverged": bool(r.diverged),
                    "t_diverged [s]": float(r.t_diverged),
                    "reason": Reason(int(r.reason)).label,
                }
            )
            trajs[(name, fr)] = r.trajectory
    return pd.DataFrame(rows), trajs


def payload_steps(
    changes=(0.2, -0.2),
    controllers=("st-equivalent", "smc", "pid", "st-implicit"),
    t_step: float = 3.0,
    T: float = 8.0,
) -> tuple[pd.DataFrame, dict]:
    """Hover at 1 m (started there), a payload of ``m`` kg picked up (+) or dropped (-) at
    ``t_step``; about x and y it adds the inertia m r^2 of a mass r = 0.1 m below the centre.

    Returns:
        (table: controller, dm [kg], peak |z error| after the step [m], settling time to
        1 cm [s], thrust before and after [N], their difference against dm g; trajectories
        by (controller, dm)).
    """
    rows, trajs = [], {}
    g = Params().plant.g
    for name in controllers:
        s = Settings(controller=name, reference="hover", T=T, x64=True, record_every=1)
        for dm in changes:
            di = dm * 0.1**2
            values = {
                "init.z": 1.0,
                "payload.t": t_step,
                "payload.m": dm,
                "payload.Ixx": di,
                "payload.Iyy": di,
            }
            r = simulate(with_values(Params(), values), dataclasses.replace(s, payload=True))
            tr = r.trajectory
            t, e = np.asarray(tr.t), np.abs(np.asarray(tr.r.z) - np.asarray(tr.s.z))
            u1 = np.asarray(tr.u.z)
            after = t >= t_step
            outside = np.flatnonzero(after & (e > 0.01))
            settle = float(t[outside[-1]] - t_step) if len(outside) else 0.0
            before_u = u1[(t >= t_step - 0.5) & (t < t_step)].mean()
            after_u = u1[t >= T - 0.5].mean()
            rows.append(
                {
                    "controller": name,
                    "dm [kg]": dm,
                    "peak z error [m]": float(e[after].max()),
                    "settling to 1 cm [s]": settle if not r.diverged else np.nan,
                    "thrust before [N]": before_u,
                    "thrust after [N]": after_u,
                    "change / (dm g)": (after_u - before_u) / (dm * g),
                    "diverged": bool(r.diverged),
                }
            )
            trajs[(name, dm)] = tr
    return pd.DataFrame(rows), trajs
