"""The wind study's tables, read from its flights (one DataFrame, one row per flight, with
the configuration's columns :data:`CONFIG`, the factors :data:`FACTORS`, ``diverged``,
``not_converged`` and the tolerances it was judged with, as
:func:`jaxquad.runs.realism.wind_runs` returns it).

* :func:`failure_boundary`: per configuration and wind condition (mean wind, Dryden
  intensity), the smallest latency at which at least half of the plants do not converge;
* :func:`main_effects`: per configuration and factor, the share of plants not converged at
  each of the factor's values (averaged over the other factors: the grid is balanced) and
  its range, the factor's main effect;
* :func:`outcome_table`, :func:`calm_cell`: how the flights ended, over the grid and in the
  calm cell (no wind, no latency);
* :func:`gust_table`: the hold flights' gust rejection at the smallest latency.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad.sim.convergence import judge, outcomes

#: The columns that name a configuration.
CONFIG = ["vehicle", "aero", "reference", "controller"]
MEAN, W20, LATENCY = "wind.mean.x", "wind.turbulence.w20", "sensor.latency"
#: A wind condition.
WIND = [MEAN, W20]
#: The study's factors, in the order the text names them.
FACTORS = [MEAN, W20, LATENCY]
#: The boundary table's column: the first latency [control samples] with half the plants lost.
BOUNDARY = f"first {LATENCY} not converged"
#: The share of a cell's plants at which the cell counts as failed.
HALF = 0.5


def not_converged(df: pd.DataFrame, tolerance: float, position_tolerance: float) -> pd.Series:
    """The plants a sweep's summary does not count as converged: diverged, lost (position
    references) or unsettled (:func:`jaxquad.sim.convergence.judge`)."""
    return pd.Series(~judge(df, tolerance, position_tolerance)["converged"], index=df.index)


def failure_boundary(flights: pd.DataFrame) -> pd.DataFrame:
    """Per configuration and wind condition: :data:`BOUNDARY`, the smallest latency at which
    at least :data:`HALF` of the cell's plants do not converge (NaN: none within the grid).

    Returns:
        columns CONFIG + WIND + [BOUNDARY], one row per configuration and wind condition.
    """
    cells = flights.groupby([*CONFIG, *WIND, LATENCY], sort=False)["not_converged"].mean()
    rows = []
    for key, group in cells.reset_index().groupby([*CONFIG, *WIND], sort=False):
        bad = group[group["not_converged"] >= HALF]
        first = float(bad[LATENCY].min()) if len(bad) else np.nan
        rows.append({**dict(zip([*CONFIG, *WIND], key)), BOUNDARY: first})
    return pd.DataFrame(rows, columns=[*CONFIG, *WIND, BOUNDARY])


def main_effects(flights: pd.DataFrame) -> pd.DataFrame:
    """Per configuration and factor: the share of plants not converged at each of the
    factor's values (over every other factor), its lowest and highest and where.

    Returns:
        columns CONFIG + factor, effect (highest - lowest share), lowest, lowest at (the
        factor's value), highest, highest at; one row per configuration and factor.
    """
    rows = []
    for key, df in flights.groupby(CONFIG, sort=False):
        for factor in FACTORS:
            share = df.groupby(factor)["not_converged"].mean()
            rows.append(
                {
                    **dict(zip(CONFIG, key)),
                    "factor": factor,
                    "effect": float(share.max() - share.min()),
                    "lowest": float(share.min()),
                    "lowest at": float(share.idxmin()),
                    "highest": float(share.max()),
                    "highest at": float(share.idxmax()),
                }
            )
    return pd.DataFrame(rows)


def outcome_table(flights: pd.DataFrame) -> pd.DataFrame:
    """Per configuration, how its flights ended over the grid (shares diverged, lost,
    unsettled, converged: :func:`jaxquad.sim.convergence.outcomes`) and the share of them
    that were tilt-limited."""
    rows = []
    for key, df in flights.groupby(CONFIG, sort=False):
        counted = outcomes(df, df["tolerance"].iloc[0], df["position_tolerance"].iloc[0])
        n = counted["n"]
        row = dict(zip(CONFIG, key))
        row.update({end: counted[end] / n for end in ("diverged", "lost", "unsettled")})
        row["converged"] = counted["converged"] / n
        if "tilt_limited" in df:
            row["tilt-limited"] = float(df["tilt_limited"].astype(bool).mean())
        rows.append(row)
    return pd.DataFrame(rows)


def calm_cell(flights: pd.DataFrame) -> pd.DataFrame:
    """Per configuration, its calm cell (the smallest value of every factor: still air, no
    latency): its factors' values, how many plants flew it and how many converged, diverged,
    were lost or unsettled."""
    calm = flights
    for factor in FACTORS:
        calm = calm[calm[factor] == flights[factor].min()]
    rows = []
    for key, df in calm.groupby(CONFIG, sort=False):
        counted = outcomes(df, df["tolerance"].iloc[0], df["position_tolerance"].iloc[0])
        ends = {end: counted[end] for end in ("converged", "diverged", "lost", "unsettled")}
        cell = {f: flights[f].min() for f in FACTORS}
        rows.append({**dict(zip(CONFIG, key)), **cell, "plants": counted["n"], **ends})
    return pd.DataFrame(rows)


def _gust_stats(df: pd.DataFrame, prefix: str) -> dict:
    """Median peak deviation [m], median recovery time of the recovered flights [s] and the
    share not recovered (recovery time NaN) of ``df``'s flights."""
    recovery = df["pos.recovery_time"].astype(float)
    return {
        f"{prefix} peak deviation [m]": float(df["pos.peak_deviation"].median()),
        f"{prefix} recovery [s]": float(recovery.median()) if recovery.notna().any() else np.nan,
        f"{prefix} not recovered": float(recovery.isna().mean()),
    }


def gust_table(flights: pd.DataFrame) -> pd.DataFrame:
    """The hold flights' gust rejection at the smallest latency, per configuration: in still
    air (the gust alone) and over every wind condition (median ``pos.peak_deviation``,
    median ``pos.recovery_time`` of the recovered, share not recovered: NaN)."""
    hold = flights[(flights["reference"] == "hold") & (flights[LATENCY] == flights[LATENCY].min())]
    rows = []
    for key, df in hold.groupby(CONFIG, sort=False):
        still = df[(df[MEAN] == df[MEAN].min()) & (df[W20] == df[W20].min())]
        rows.append({**dict(zip(CONFIG, key)), **_gust_stats(still, "still air:")})
        rows[-1].update(_gust_stats(df, "every wind:"))
    return pd.DataFrame(rows)
