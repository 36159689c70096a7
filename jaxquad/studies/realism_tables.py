"""The wind study's tables, read from its flights (one DataFrame, one row per flight, with
the configuration's columns :data:`CONFIG`, the factors :data:`FACTORS`, ``diverged``,
``not_converged`` and the tolerances it was judged with, as
:func:`jaxquad.runs.realism.wind_runs` returns it).

* :func:`cell_table`: per configuration and cell (wind condition x latency), how many
  plants flew it, how many did not converge, their share and its 95 % Wilson interval over
  the cell's Monte Carlo draws (the plants are independent draws: the spec's sampler is
  ``random``), and how the flights ended;
* :func:`failure_boundary`: per configuration and wind condition (mean wind, Dryden
  intensity), the smallest latency at which at least half of the plants do not converge,
  with its interval: the latencies whose cells' 95 % Wilson intervals contain 50 %;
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
from scipy import stats

from jaxquad.sim.convergence import OUTCOMES, judge, outcomes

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
#: The boundary's interval: the smallest and largest latency whose cell's 95 % Wilson
#: interval contains :data:`HALF` (NaN: no cell's does, the grid brackets it sharply).
INTERVAL_LO, INTERVAL_HI = "interval lo", "interval hi"
#: The confidence of every interval of the study.
CONFIDENCE = 0.95
#: A flight's plant: its Monte Carlo draw, the same number in every cell and configuration
#: (the variant table's ``sample``), so comparisons over plants are paired.
PLANT = "sample"


def wilson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The Wilson score interval of ``k`` failures in ``n`` independent draws (scipy's
    :meth:`~scipy.stats._result_classes.BinomTestResult.proportion_ci`); (0, 1) for n = 0."""
    if n == 0:
        return (0.0, 1.0)
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def not_converged(df: pd.DataFrame, tolerance: float, position_tolerance: float) -> pd.Series:
    """The plants a sweep's summary does not count as converged: diverged, lost (position
    references) or unsettled (:func:`jaxquad.sim.convergence.judge`)."""
    return pd.Series(~judge(df, tolerance, position_tolerance)["converged"], index=df.index)


def cell_table(flights: pd.DataFrame) -> pd.DataFrame:
    """Per configuration and cell (mean wind, w20, latency): ``plants`` (n, the cell's Monte
    Carlo draws), ``not converged`` (k), ``share`` (k / n), ``wilson lo`` and ``wilson hi``
    (:func:`wilson`), and the count of each outcome (:data:`~jaxquad.sim.convergence.OUTCOMES`,
    judged as the sweeps' summaries judge them).

    Returns:
        columns CONFIG + FACTORS + the above, one row per configuration and cell.
    """
    keys = [*CONFIG, *FACTORS]
    rows = []
    for key, df in flights.groupby(keys, sort=False):
        n, k = len(df), int(df["not_converged"].sum())
        lo, hi = wilson(k, n)
        row = {**dict(zip(keys, key)), "plants": n, "not converged": k, "share": k / n}
        row.update({"wilson lo": lo, "wilson hi": hi})
        if "outcome" in df:
            row.update({end: int((df["outcome"] == end).sum()) for end in OUTCOMES})
        rows.append(row)
    return pd.DataFrame(rows)


def failure_boundary(flights: pd.DataFrame) -> pd.DataFrame:
    """Per configuration and wind condition: :data:`BOUNDARY`, the smallest latency at which
    at least :data:`HALF` of the cell's plants do not converge (NaN: none within the grid),
    and its interval (:data:`INTERVAL_LO`, :data:`INTERVAL_HI`: the smallest and largest
    latency whose cell's 95 % Wilson interval contains :data:`HALF`; NaN where none does),
    with ``plants``, the fewest draws of its cells.

    Returns:
        columns CONFIG + WIND + [BOUNDARY, INTERVAL_LO, INTERVAL_HI, "plants"], one row per
        configuration and wind condition.
    """
    cells = cell_table(flights)
    rows = []
    for key, group in cells.groupby([*CONFIG, *WIND], sort=False):
        bad = group[group["share"] >= HALF]
        first = float(bad[LATENCY].min()) if len(bad) else np.nan
        inside = group[(group["wilson lo"] <= HALF) & (group["wilson hi"] >= HALF)][LATENCY]
        lo, hi = (float(inside.min()), float(inside.max())) if len(inside) else (np.nan, np.nan)
        rows.append(
            {
                **dict(zip([*CONFIG, *WIND], key)),
                BOUNDARY: first,
                INTERVAL_LO: lo,
                INTERVAL_HI: hi,
                "plants": int(group["plants"].min()),
            }
        )
    return pd.DataFrame(
        rows, columns=[*CONFIG, *WIND, BOUNDARY, INTERVAL_LO, INTERVAL_HI, "plants"]
    )


def boundary_range(row) -> tuple[float, float]:
    """The latencies a boundary row does not tell apart from its point: from the smallest to
    the largest of the point and its interval; a boundary beyond the grid (NaN) is inf."""
    point = np.inf if not np.isfinite(row[BOUNDARY]) else float(row[BOUNDARY])
    ends = [point] + [float(row[c]) for c in (INTERVAL_LO, INTERVAL_HI) if np.isfinite(row[c])]
    return min(ends), max(ends)


def compare_boundaries(a, b) -> str:
    """``lower``, ``higher`` or ``not distinguishable``: boundary row ``b`` against ``a``,
    lower (higher) only when its whole range (:func:`boundary_range`) lies below (above)
    ``a``'s; two boundaries beyond the grid are not distinguishable."""
    (alo, ahi), (blo, bhi) = boundary_range(a), boundary_range(b)
    if bhi < alo:
        return "lower"
    if blo > ahi:
        return "higher"
    return "not distinguishable"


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


def hold_at_smallest_latency(flights: pd.DataFrame) -> pd.DataFrame:
    """The hold flights at the study's smallest latency: the gust table's flights."""
    return flights[(flights["reference"] == "hold") & (flights[LATENCY] == flights[LATENCY].min())]


def gust_table(flights: pd.DataFrame) -> pd.DataFrame:
    """The hold flights' gust rejection at the smallest latency, per configuration: in still
    air (the gust alone) and over every wind condition (median ``pos.peak_deviation``,
    median ``pos.recovery_time`` of the recovered, share not recovered: NaN). Their paired
    comparisons: :func:`jaxquad.studies.realism_paired.gust_paired`."""
    hold = hold_at_smallest_latency(flights)
    rows = []
    for key, df in hold.groupby(CONFIG, sort=False):
        still = df[(df[MEAN] == df[MEAN].min()) & (df[W20] == df[W20].min())]
        rows.append({**dict(zip(CONFIG, key)), **_gust_stats(still, "still air:")})
        rows[-1].update(_gust_stats(df, "every wind:"))
    return pd.DataFrame(rows)
