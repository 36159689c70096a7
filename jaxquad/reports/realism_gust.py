"""The realism report's gust-rejection sentences: per airframe, the hold controllers'
still-air peak deviation after the gust and share not recovered over every wind condition
(:func:`~jaxquad.studies.realism_tables.gust_table`), each comparison stated with its paired
interval and verdict (:func:`~jaxquad.studies.realism_paired.gust_paired`);
``tests/test_realism_gust_paired.py`` flips them."""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad.reports.realism_text import airframe
from jaxquad.studies.realism_paired import GUST_PEAK, GUST_SHARE, as_paired


def _gust_item(r) -> str:
    """One gust-table row's controller in still air: its median peak deviation [m], median
    recovery time [s] and share not recovered."""
    rec = r["still air: recovery [s]"]
    recovered = (
        "never recovered"
        if not np.isfinite(rec)
        else "never left the recovery band"
        if rec == 0
        else f"recovered in {rec:.3g} s"
    )
    return (
        f"{r['controller']} {r['still air: peak deviation [m]']:.3g} m ({recovered}, median; "
        f"not recovered {r['still air: not recovered']:.0%})"
    )


#: A gust comparison's verdict (the smaller point's controller against the larger's), in words.
GUST_WORDS = {
    "better": "distinguishably smaller",
    "worse": "distinguishably larger",
    "not distinguishable": "not distinguishable",
}


def _gust_pair(pairs: pd.DataFrame, vehicle, aero, comparison: str):
    """The airframe's row of :func:`~jaxquad.studies.realism_paired.gust_paired` for
    ``comparison``, or None."""
    sel = pairs[
        (pairs["vehicle"] == vehicle)
        & (pairs["aero"].astype(bool) == bool(aero))
        & (pairs["comparison"] == comparison)
    ]
    return sel.iloc[0] if len(sel) else None


def _controller(g: pd.DataFrame, name: str):
    """The airframe's gust-table row of controller ``name``."""
    return g[g["controller"] == name].iloc[0]


def _peak_text(g: pd.DataFrame, pair) -> str:
    """The still-air peak deviations: smallest and largest only where the paired comparison
    tells them apart (verdict ``better``)."""
    what = "peak deviation after the gust in still air"
    if pair is None:
        items = "; ".join(_gust_item(r) for _, r in g.iterrows())
        unpaired = "" if len(g) == 1 else " (no plant with a finite peak under both to pair)"
        return f"{what} {items}{unpaired}"
    a, b = _controller(g, pair["candidate"]), _controller(g, pair["against"])
    versus = f"{pair['candidate']} against {pair['against']}: {as_paired(pair).text()}"
    if pair["verdict"] == "better":
        return (
            f"smallest {what} {_gust_item(a)}; largest {_gust_item(b)}; paired over the plants, "
            f"{versus}"
        )
    return (
        f"{what} {_gust_item(a)} against {_gust_item(b)}: {GUST_WORDS[pair['verdict']]} paired "
        f"over the plants ({versus})"
    )


def _end(g: pd.DataFrame, col: str, name: str) -> str:
    """``91% (pid)``, or with the controllers whose share is the same (the comparison pairs
    only the first): ``91% (pid; also smc)``."""
    value = _controller(g, name)[col]
    tied = [c for c in g.loc[g[col] == value, "controller"] if c != name]
    return f"{value:.0%} ({name}" + (f"; also {', '.join(tied)})" if tied else ")")


def _share_text(g: pd.DataFrame, pair) -> str:
    """The share not recovered over every wind condition: from the smallest to the largest
    only where the paired comparison tells them apart."""
    col = "every wind: not recovered"
    if pair is None:
        each = ", ".join(f"{r[col]:.0%} ({r['controller']})" for _, r in g.iterrows())
        unpaired = "" if len(g) == 1 else " (no common plant to pair)"
        return f"Over every wind condition {each} did not recover{unpaired}."
    lo, hi = _controller(g, pair["candidate"])[col], _controller(g, pair["against"])[col]
    versus = f"{pair['candidate']} against {pair['against']}: {as_paired(pair).text()}"
    if lo == hi:
        return (
            f"Over every wind condition {lo:.0%} did not recover, for each controller ({versus})."
        )
    ends = _end(g, col, pair["candidate"]), _end(g, col, pair["against"])
    if pair["verdict"] == "better":
        return (
            f"Over every wind condition the share not recovered goes from {ends[0]} to "
            f"{ends[1]}; paired over the plants, {versus}."
        )
    return (
        f"Over every wind condition the share not recovered, {ends[0]} against {ends[1]}, is "
        f"{GUST_WORDS[pair['verdict']]} paired over the plants ({versus})."
    )


def gust_lines(gust: pd.DataFrame, pairs: pd.DataFrame) -> list[str]:
    """Hold's gust rejection per airframe (:func:`~jaxquad.studies.realism_tables.gust_table`)
    with its paired comparisons (:func:`~jaxquad.studies.realism_paired.gust_paired`): the
    controllers with the smallest and largest still-air median peak deviation, and with the
    smallest and largest share not recovered over every wind condition, each with its 95 %
    interval and verdict; named smallest and largest (or from and to) only where the verdict
    tells them apart."""
    lines = []
    for (vehicle, aero), g in gust.groupby(["vehicle", "aero"], sort=False):
        peak = _peak_text(g, _gust_pair(pairs, vehicle, aero, GUST_PEAK))
        share = _share_text(g, _gust_pair(pairs, vehicle, aero, GUST_SHARE))
        lines.append(f"* {airframe(vehicle, aero)}: {peak}. {share}")
    return lines
