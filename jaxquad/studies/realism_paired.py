"""The wind study's comparisons, each paired over its plants (:func:`jaxquad.paired.paired_ratio`:
a 95 % bootstrap interval over plants of the ratio of two statistics, and a verdict).

Every configuration flies the same Monte Carlo plants in every cell (the variant table's
``sample``, :data:`~jaxquad.studies.realism_tables.PLANT`), and the paper's vehicle flies the
same plants with and without aerodynamics, so every comparison the report states draws
plants, each with all its flights:

* :func:`effects_paired`: each factor's main effect (the share not converged at the factor's
  value where it is highest against the value where it is lowest, each plant's share over
  the other factors' cells) and :func:`ranking`: the largest main effect against the next;
* :func:`aero_paired`: the paper's vehicle with aerodynamics against without, per reference and
  controller: the share not converged over the grid, and (hold) the median peak deviation
  after the gust in still air at the smallest latency.

The tables' columns :data:`PAIRED` are :meth:`jaxquad.paired.Paired.as_dict`'s with the
interval in two columns and the plants' count.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad import paired
from jaxquad.studies.realism_tables import CONFIG, LATENCY, MEAN, PLANT, W20, main_effects

#: The paired columns of every table here.
PAIRED = ["statistic", "baseline", "ratio", "ci95 lo", "ci95 hi", "verdict", "plants"]
SHARE = "share not converged"
PEAK = "pos.peak_deviation"


def _row(p: paired.Paired) -> dict:
    lo, hi = p.ci95
    return {
        "statistic": p.statistic,
        "baseline": p.baseline,
        "ratio": p.ratio,
        "ci95 lo": lo,
        "ci95 hi": hi,
        "verdict": p.verdict,
        "plants": p.plants,
    }


def as_paired(row) -> paired.Paired:
    """A table row's paired columns as the :class:`~jaxquad.paired.Paired` (for its text)."""
    return paired.Paired(
        row["baseline"],
        row["statistic"],
        float(row["ratio"]),
        (float(row["ci95 lo"]), float(row["ci95 hi"])),
        row["verdict"],
        int(row["plants"]),
    )


def plant_shares(flights: pd.DataFrame, factor: str) -> pd.DataFrame:
    """One configuration's share not converged per value of ``factor`` (rows) and plant
    (columns, :data:`PLANT`), each over the other factors' cells; plants that did not fly
    every value are dropped."""
    shares = flights.groupby([factor, PLANT])["not_converged"].mean().unstack(PLANT)
    return shares.dropna(axis=1)


def _effect(x, axis=-1):
    """A main effect's size from (2, ..., n) values: |mean of row 0 - mean of row 1| over
    the plants (non-negative, as :func:`jaxquad.paired.paired_ratio` needs)."""
    x = np.asarray(x, float)
    return np.abs(np.mean(x[0], axis=axis) - np.mean(x[1], axis=axis))


def _ends(shares: pd.DataFrame, effect) -> np.ndarray:
    """(2, n): the plants' shares at the factor's highest-share and lowest-share value."""
    return shares.loc[[effect["highest at"], effect["lowest at"]]].to_numpy(float)


def effects_paired(flights: pd.DataFrame) -> pd.DataFrame:
    """:func:`~jaxquad.studies.realism_tables.main_effects` with, per configuration and
    factor, the paired comparison of the share not converged at ``highest at`` against
    ``lowest at`` (statistic: the mean over plants; verdict ``worse``: distinguishably more
    plants fail at ``highest at``, ``not distinguishable``: the factor's effect is within
    what resampling the plants gives).

    Returns:
        main_effects' columns + :data:`PAIRED`, one row per configuration and factor.
    """
    effects = main_effects(flights)
    rows = []
    groups = dict(iter(flights.groupby(CONFIG, sort=False)))
    for _, e in effects.iterrows():
        df = groups[tuple(e[c] for c in CONFIG)]
        high, low = _ends(plant_shares(df, e["factor"]), e)
        base = f"{e['factor']} = {e['lowest at']:g}"
        rows.append(_row(paired.paired_ratio(high, low, paired.mean, SHARE, baseline=base)))
    return pd.concat([effects.reset_index(drop=True), pd.DataFrame(rows, columns=PAIRED)], axis=1)


def ranking(flights: pd.DataFrame, effects: pd.DataFrame) -> pd.DataFrame:
    """Per configuration: its largest main effect (``factor``) against the next
    (``against``), paired over plants (statistic: the effect, |share at highest at - share
    at lowest at|; ``higher_is_better``, so verdict ``better``: the first is distinguishably
    the larger; ``not distinguishable``: the two cannot be told apart).

    Args:
        effects: :func:`effects_paired` (or main_effects) of the same flights.

    Returns:
        columns CONFIG + factor, effect, against, against effect + :data:`PAIRED`.
    """
    rows = []
    groups = dict(iter(flights.groupby(CONFIG, sort=False)))
    for key, e in effects.groupby(CONFIG, sort=False):
        e = e.sort_values("effect", ascending=False, kind="stable")
        top, second = e.iloc[0], e.iloc[1]
        df = groups[key]
        a = _ends(plant_shares(df, top["factor"]), top)
        b = _ends(plant_shares(df, second["factor"]), second)
        p = paired.paired_ratio(
            a, b, _effect, "main effect", baseline=second["factor"], higher_is_better=True
        )
        rows.append(
            {
                **dict(zip(CONFIG, key)),
                "factor": top["factor"],
                "effect": float(top["effect"]),
                "against": second["factor"],
                "against effect": float(second["effect"]),
                **_row(p),
            }
        )
    return pd.DataFrame(rows)


def _per_plant(df: pd.DataFrame, column: str, how: str) -> pd.Series:
    return df.groupby(PLANT)[column].agg(how)


def _pair(off: pd.Series, on: pd.Series, statistic, name: str) -> dict:
    """``on`` against ``off`` over the plants both have a finite value for."""
    both = pd.concat([off.rename("off"), on.rename("on")], axis=1).dropna()
    both = both[np.isfinite(both).all(axis=1)]
    p = paired.paired_ratio(
        both["on"].to_numpy(), both["off"].to_numpy(), statistic, name, "without aerodynamics"
    )
    return {
        **_row(p),
        "without": float(statistic(both["off"].to_numpy())),
        "with": float(statistic(both["on"].to_numpy())),
    }


def aero_paired(flights: pd.DataFrame, vehicle: str = "paper") -> pd.DataFrame:
    """``vehicle`` with aerodynamics against without, per reference and controller flown
    both ways: the share not converged over the grid (``comparison`` = ``share``; each
    plant's share over every cell, statistic the mean) and, for hold, the median peak
    deviation after the gust in still air at the smallest latency (``comparison`` = ``gust``;
    plants whose peak is not finite dropped). Verdict ``better``: distinguishably lower
    with aerodynamics.

    Returns:
        columns reference, controller, comparison, without, with + :data:`PAIRED`.
    """
    v = flights[flights["vehicle"] == vehicle]
    rows = []
    for (ref, ctrl), df in v.groupby(["reference", "controller"], sort=False):
        aero = df["aero"].astype(bool)
        off, on = df[~aero], df[aero]
        if not len(off) or not len(on):
            continue
        key = {"reference": ref, "controller": ctrl}
        share = _pair(
            _per_plant(off, "not_converged", "mean"),
            _per_plant(on, "not_converged", "mean"),
            paired.mean,
            f"{SHARE} over the grid",
        )
        rows.append({**key, "comparison": "share", **share})
        if ref == "hold" and PEAK in df:
            still = [_still(off), _still(on)]
            peak = _pair(
                *(_per_plant(s, PEAK, "median") for s in still),
                paired.quantile(0.5),
                "median peak deviation after the gust in still air [m]",
            )
            rows.append({**key, "comparison": "gust", **peak})
    return pd.DataFrame(
        rows, columns=["reference", "controller", "comparison", "without", "with", *PAIRED]
    )


def _still(df: pd.DataFrame) -> pd.DataFrame:
    """The still-air cell at the smallest latency (the gust alone)."""
    for factor in (MEAN, W20, LATENCY):
        df = df[df[factor] == df[factor].min()]
    return df
