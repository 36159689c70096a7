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
  after the gust in still air at the smallest latency;
* :func:`gust_paired`: per airframe, the hold controllers' gust rejection at the smallest
  latency (:func:`~jaxquad.studies.realism_tables.gust_table`'s rows): the controller with the
  smallest still-air median peak deviation against the one with the largest, and the one with
  the smallest share not recovered over every wind condition against the one with the largest.

The tables' columns :data:`PAIRED` are :meth:`jaxquad.paired.Paired.as_dict`'s with the
interval in two columns and the plants' count.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad import paired
from jaxquad.studies.realism_tables import (
    CONFIG,
    LATENCY,
    MEAN,
    PLANT,
    W20,
    hold_at_smallest_latency,
    main_effects,
)

#: The paired columns of every table here.
PAIRED = ["statistic", "baseline", "ratio", "ci95 lo", "ci95 hi", "verdict", "plants"]
SHARE = "share not converged"
PEAK = "pos.peak_deviation"
RECOVERY = "pos.recovery_time"
#: :func:`gust_paired`'s comparisons (its ``comparison`` column) and their statistics' names.
GUST_PEAK, GUST_SHARE = "peak", "not recovered"
GUST_STATISTICS = {
    GUST_PEAK: "median peak deviation after the gust in still air [m]",
    GUST_SHARE: "share not recovered over every wind condition",
}
#: :func:`gust_paired`'s columns.
GUST_PAIRED = ["vehicle", "aero", "comparison", "candidate", "against", "value", "against value"]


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


def _gust_pair(candidate: pd.Series, against: pd.Series, statistic, name: str, baseline: str):
    """``candidate`` against ``against`` (per-plant values) over the plants both have a finite
    value for: :data:`PAIRED` and the two statistics on those plants."""
    both = pd.concat([candidate.rename("c"), against.rename("a")], axis=1).dropna()
    both = both[np.isfinite(both).all(axis=1)]
    if not len(both):
        return None  # no plant to pair (every peak of one of them not finite)
    c, a = both["c"].to_numpy(), both["a"].to_numpy()
    p = paired.paired_ratio(c, a, statistic, name, baseline)
    return {**_row(p), "value": float(statistic(c)), "against value": float(statistic(a))}


def gust_paired(flights: pd.DataFrame) -> pd.DataFrame:
    """Per airframe (vehicle, aero) of the hold flights at the smallest latency, two paired
    comparisons of its controllers over the plants they all fly:

    * ``comparison`` = :data:`GUST_PEAK`: the controller whose still-air (smallest mean wind
      and w20) median peak deviation over its flights is the smallest (``candidate``) against
      the one whose is the largest (``against``); each plant's peak deviation [m] (plants
      whose peak is not finite on either dropped), statistic the median over plants, so
      ``ratio`` = candidate's median / against's;
    * ``comparison`` = :data:`GUST_SHARE`: the controller with the smallest share not recovered
      (recovery time NaN) over every wind condition against the one with the largest; each
      plant's share over the wind conditions, statistic the mean over plants, so ``ratio`` =
      the ratio of the two shares (not their difference).

    The ends are chosen from the medians and shares over all of each controller's flights
    (:func:`~jaxquad.studies.realism_tables.gust_table`'s numbers); ``value`` and ``against
    value`` are the statistics on the paired plants. Verdict ``better``: the candidate's is
    distinguishably smaller; ``not distinguishable``: resampling the plants cannot tell the
    two apart. An airframe flown by one controller has no row.

    Returns:
        columns :data:`GUST_PAIRED` + :data:`PAIRED`, two rows per airframe (no ``peak`` row
        where fewer than two controllers have a finite still-air peak on a common plant).
    """
    hold = hold_at_smallest_latency(flights)
    rows = []
    for (vehicle, aero), df in hold.groupby(["vehicle", "aero"], sort=False):
        if df["controller"].nunique() < 2:
            continue
        key = {"vehicle": vehicle, "aero": aero}
        still = df[(df[MEAN] == df[MEAN].min()) & (df[W20] == df[W20].min())]
        by = still.groupby("controller", sort=False)
        medians = by[PEAK].median().dropna()  # a controller with no finite peak: no median
        if len(medians) > 1:
            peaks = {c: _per_plant(g, PEAK, "median") for c, g in by}
            rows.append(_gust_row(key, GUST_PEAK, medians, peaks, paired.quantile(0.5)))
        by = df.assign(lost=df[RECOVERY].astype(float).isna()).groupby("controller", sort=False)
        shares = {c: _per_plant(g, "lost", "mean") for c, g in by}
        rows.append(_gust_row(key, GUST_SHARE, by["lost"].mean(), shares, paired.mean))
    return pd.DataFrame([r for r in rows if r], columns=[*GUST_PAIRED, *PAIRED])


def _gust_row(key: dict, comparison: str, per_controller: pd.Series, per_plant: dict, statistic):
    """One row of :func:`gust_paired`: the controller with the smallest of ``per_controller``
    against the one with the largest, paired over their ``per_plant`` values (controller ->
    Series by plant); None where they share no plant with finite values."""
    ranked = per_controller.sort_values(kind="stable")  # ties keep the table's order
    cand, against = ranked.index[0], ranked.index[-1]
    name = GUST_STATISTICS[comparison]
    pair = _gust_pair(per_plant[cand], per_plant[against], statistic, name, against)
    if pair is None:
        return None
    return {**key, "comparison": comparison, "candidate": cand, "against": against, **pair}
