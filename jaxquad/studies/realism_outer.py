"""What the outer loop changes in the wind study: st-equivalent with the default outer loop
against st-equivalent with each loop of :data:`~jaxquad.studies.realism.OUTER_COMPARED`, per
airframe and position reference, paired over the plants (both fly the same Monte Carlo plants
in every cell; :func:`jaxquad.paired.paired_ratio`).

Comparisons (the ``comparison`` column), each the default loop (``candidate``) against the
other (``against``), ratio default / other, verdict ``better``: distinguishably lower with the
default loop:

* ``share``: the share not converged over the grid (each plant's share over every cell; the
  mean over plants);
* ``offset`` (hold): the steady offset, each plant's mean of the final |x error| [m] over the
  cells of a steady mean wind (mean wind > 0, no turbulence) at the smallest latency; the
  median over plants;
* ``peak`` (hold): the median peak deviation after the gust in still air at the smallest
  latency [m];
* ``chattering``: the pitch input's chattering (total variation of u3 per second,
  :mod:`jaxquad.metrics.indices`) in still air at the smallest latency, the median over
  plants: what a loop that holds by switching costs the actuators.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad import paired
from jaxquad.studies.realism import OUTER_COMPARED, OUTER_CONTROLLER, outer_label
from jaxquad.studies.realism_paired import PAIRED, PEAK, SHARE, _row
from jaxquad.studies.realism_tables import LATENCY, MEAN, PLANT, W20

#: The comparisons and their statistics' names.
STATISTICS = {
    "share": f"{SHARE} over the grid",
    "offset": "median over plants of the mean final |x error| over the steady winds [m]",
    "peak": "median peak deviation after the gust in still air [m]",
    "chattering": "median theta.chattering in still air [N m/s]",
}
#: The table's columns.
COLUMNS = ["vehicle", "aero", "reference", "comparison", "candidate", "against", "value",
           "against value", *PAIRED]  # fmt: skip


def _smallest_latency(df: pd.DataFrame) -> pd.DataFrame:
    return df[df[LATENCY] == df[LATENCY].min()]


def per_plant(df: pd.DataFrame, comparison: str) -> pd.Series:
    """One configuration's per-plant value of ``comparison`` (NaN where it has none)."""
    if comparison == "share":
        return df.groupby(PLANT)["not_converged"].mean()
    if comparison == "offset":
        steady = _smallest_latency(df[(df[MEAN] > 0) & (df[W20] == 0)])
        return steady.assign(e=steady["x.final_error"].abs()).groupby(PLANT)["e"].mean()
    still = _smallest_latency(df[(df[MEAN] == df[MEAN].min()) & (df[W20] == df[W20].min())])
    column = PEAK if comparison == "peak" else "theta.chattering"
    return still.groupby(PLANT)[column].median()


def _pair(default: pd.Series, other: pd.Series, comparison: str, loop: str):
    """The default loop's per-plant values against ``loop``'s over the plants both have a
    finite value for; None when there is none."""
    both = pd.concat([default.rename("d"), other.rename("o")], axis=1).dropna()
    both = both[np.isfinite(both).all(axis=1)]
    if not len(both):
        return None
    statistic = paired.mean if comparison == "share" else paired.quantile(0.5)
    d, o = both["d"].to_numpy(), both["o"].to_numpy()
    p = paired.paired_ratio(d, o, statistic, STATISTICS[comparison], f"outer loop {loop}")
    return {**_row(p), "value": float(statistic(d)), "against value": float(statistic(o))}


def outer_paired(flights: pd.DataFrame) -> pd.DataFrame:
    """Per airframe (vehicle, aero) and position reference: :data:`OUTER_CONTROLLER` with the
    default outer loop against each of :data:`OUTER_COMPARED` (module docstring).

    Returns:
        :data:`COLUMNS`, one row per airframe, reference, loop and comparison; empty when the
        flights hold none of the compared loops.
    """
    rows = []
    for (vehicle, aero, ref), df in flights.groupby(["vehicle", "aero", "reference"], sort=False):
        default = df[df["controller"] == OUTER_CONTROLLER]
        if not len(default):
            continue
        wanted = ["share"] + (["offset", "peak"] if ref == "hold" and PEAK in df else [])
        wanted += ["chattering"] if "theta.chattering" in df else []
        for loop in OUTER_COMPARED:
            other = df[df["controller"] == outer_label(loop)]
            if not len(other):
                continue
            for comparison in wanted:
                pair = _pair(per_plant(default, comparison), per_plant(other, comparison),
                             comparison, loop)  # fmt: skip
                if pair is None:
                    continue
                rows.append(
                    {
                        "vehicle": vehicle,
                        "aero": aero,
                        "reference": ref,
                        "comparison": comparison,
                        "candidate": default["outer"].iloc[0] if "outer" in df else "default",
                        "against": loop,
                        **pair,
                    }
                )
    return pd.DataFrame(rows, columns=COLUMNS)
