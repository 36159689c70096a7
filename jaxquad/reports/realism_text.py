"""The realism report's sentences, each computed from a table of
:mod:`jaxquad.studies.realism_tables` or :mod:`jaxquad.studies.realism_faults` and stating
its numbers (``tests/test_realism_text.py`` flips each with hand-made tables; the gust
rejection's: :mod:`jaxquad.reports.realism_gust`). Only
:data:`jaxquad.reports.realism_limits.MODEL_LIMITS` is fixed text: what the model leaves
out, not a conclusion."""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad.studies.realism_paired import as_paired
from jaxquad.studies.realism_tables import (
    BOUNDARY,
    CONFIG,
    FACTORS,
    INTERVAL_HI,
    INTERVAL_LO,
    LATENCY,
    MEAN,
    W20,
    compare_boundaries,
)

#: A payload's hover thrust "carries the new mass" when change / (dm g) is this close to 1.
THRUST_MATCH = 0.02
NAMES = {MEAN: "mean wind", W20: "turbulence (w20)", LATENCY: "latency"}
UNITS = {MEAN: "m/s", W20: "m/s", LATENCY: "samples"}


def airframe(vehicle: str, aero) -> str:
    """``paper``, ``paper (aero)``, ``crazyflie (aero)``: the vehicle and whether the
    aerodynamic wrench was on."""
    return f"{vehicle} (aero)" if bool(aero) else str(vehicle)


def label(row) -> str:
    """A configuration in words: ``crazyflie (aero), hold, pid``."""
    return f"{airframe(row['vehicle'], row['aero'])}, {row['reference']}, {row['controller']}"


def _value(factor: str, v: float) -> str:
    return f"{v:g} {UNITS[factor]}"


def _samples(v: float) -> str:
    return "none within the grid" if not np.isfinite(v) else f"{v:g} samples"


def _configs(df: pd.DataFrame):
    """(label, rows) per configuration, in the table's order."""
    for _, rows in df.groupby(CONFIG, sort=False):
        yield label(rows.iloc[0]), rows


def calm_lines(calm: pd.DataFrame) -> list[str]:
    """Does every configuration fly its calm cell
    (:func:`~jaxquad.studies.realism_tables.calm_cell`)? Those that do not are named with how
    their plants ended."""
    if not len(calm):
        return []
    first = calm.iloc[0]
    where = ", ".join(f"{NAMES[f]} {_value(f, first[f])}" for f in FACTORS)
    flew = calm["converged"] == calm["plants"]
    lines = []
    if flew.all():
        return [
            f"* Every one of the {len(calm)} configurations flies its calm cell ({where}): "
            f"all {int(calm['plants'].min())} plants of each converged."
        ]
    bad = [
        f"{label(r)} ({r['converged']} of {r['plants']} converged; {r['diverged']} diverged, "
        f"{r['lost']} lost, {r['unsettled']} unsettled)"
        for _, r in calm[~flew].iterrows()
    ]
    lines.append(
        f"* {len(bad)} of {len(calm)} configurations do not fly their calm cell ({where}) "
        "with every plant (kept in every table): " + "; ".join(bad)
    )
    if flew.any():
        lines.append(f"* the other {int(flew.sum())} converged with every plant there.")
    return lines


def _effect_text(e) -> str:
    """One factor's main effect and its paired verdict, in words."""
    f = e["factor"]
    ends = (
        f"{e['highest']:.2f} at {_value(f, e['highest at'])} against {e['lowest']:.2f} at "
        f"{_value(f, e['lowest at'])}"
    )
    moves = "raises" if e["verdict"] == "worse" else "does not distinguishably change"
    return f"{NAMES[f]} {moves} the share not converged ({ends}; {as_paired(e).text()})"


def _ranked(rank, rows: pd.DataFrame) -> tuple[tuple, str]:
    """(verdict key, description) of one configuration: its factors' paired main effects
    (:func:`~jaxquad.studies.realism_paired.effects_paired`) and its largest against the
    next (:func:`~jaxquad.studies.realism_paired.ranking`)."""
    rows = rows.sort_values("effect", ascending=False, kind="stable")
    detail = "; ".join(_effect_text(r) for _, r in rows.iterrows())
    if rows.iloc[0]["verdict"] == "not distinguishable":
        return ("none",), detail
    against = f"{NAMES[rank['factor']]}'s main effect against {NAMES[rank['against']]}'s: "
    detail += f"; {against}{as_paired(rank).text()}"
    if rank["verdict"] == "better":
        return ("sets", rank["factor"]), detail
    pair = sorted((rank["factor"], rank["against"]), key=FACTORS.index)
    return ("comparable", *pair), detail


def factor_lines(effects: pd.DataFrame, ranking: pd.DataFrame) -> list[str]:
    """What sets the boundary, per configuration, as its paired comparisons say
    (:mod:`jaxquad.studies.realism_paired`): the factor whose main effect is
    distinguishably larger than the next's (verdict ``better``); two whose effects cannot be
    told apart (``not distinguishable``); or none, when even the largest effect is not
    distinguishable from resampling the plants."""
    ranks = {tuple(r[c] for c in CONFIG): r for _, r in ranking.iterrows()}
    groups: dict[tuple, list[str]] = {}
    for key, rows in effects.groupby(CONFIG, sort=False):
        verdict, detail = _ranked(ranks[key], rows)
        groups.setdefault(verdict, []).append(f"{label(rows.iloc[0])} ({detail})")
    n = effects.groupby(CONFIG, sort=False).ngroups
    lines = []
    for key, items in groups.items():
        if key[0] == "sets":
            head = (
                f"{NAMES[key[1]]} sets the boundary (its main effect distinguishably larger "
                "than the next, paired over the plants)"
            )
        elif key[0] == "comparable":
            head = (
                f"{NAMES[key[1]]} and {NAMES[key[2]]} are comparable (the larger main effect "
                "not distinguishable from the other, paired over the plants)"
            )
        else:
            head = "no factor distinguishably changes the share not converged"
        lines.append(f"* {head} for {len(items)} of {n} configurations: " + "; ".join(items))
    return lines


def headline_lines(effects: pd.DataFrame) -> list[str]:
    """Per factor, its largest and smallest main effect over the configurations, and where."""
    parts = []
    for factor in FACTORS:
        rows = effects[effects["factor"] == factor].reset_index(drop=True)
        if not len(rows):
            continue
        hi, lo = rows.loc[rows["effect"].idxmax()], rows.loc[rows["effect"].idxmin()]
        parts.append(
            f"{NAMES[factor]} {lo['effect']:.2f} ({label(lo)}) to {hi['effect']:.2f} ({label(hi)})"
        )
    n = effects.groupby(CONFIG, sort=False).ngroups
    if not parts:
        return []
    return [
        f"* Main effects over the {n} configurations, smallest to largest: "
        + "; ".join(parts)
        + "."
    ]


def boundary_text(row) -> str:
    """A boundary and its interval: ``20 samples (interval 10-20)``; ``none within the grid``;
    ``(no cell's interval contains 50 %)`` where the grid brackets it sharply."""
    lo, hi = row[INTERVAL_LO], row[INTERVAL_HI]
    if not np.isfinite(lo):
        interval = "no cell's interval contains 50 %"
    else:
        interval = f"interval {lo:g}" + (f"-{hi:g}" if hi != lo else "")
    return f"{_samples(row[BOUNDARY])} ({interval})"


def boundary_cell(row) -> str:
    """A boundary table's cell: ``20 [10-20]``, ``20 [-]`` (no cell's interval contains
    50 %), ``none [40]`` (beyond the grid; 40's interval contains 50 %)."""
    b, lo, hi = row[BOUNDARY], row[INTERVAL_LO], row[INTERVAL_HI]
    point = "none" if not np.isfinite(b) else f"{b:g}"
    if not np.isfinite(lo):
        return f"{point} [-]"
    return f"{point} [{lo:g}" + (f"-{hi:g}]" if hi != lo else "]")


#: How a boundary moves (:func:`~jaxquad.studies.realism_tables.compare_boundaries`), in words.
MOVES = {
    "lower": "lowers",
    "higher": "raises",
    "not distinguishable": "does not distinguishably move",
}


def wind_boundary_lines(boundary: pd.DataFrame) -> list[str]:
    """How the boundary moves with the mean wind, at the smallest turbulence intensity: in
    the strongest against the weakest mean wind, per configuration, lower or higher only
    where their intervals do not overlap
    (:func:`~jaxquad.studies.realism_tables.compare_boundaries`)."""
    groups: dict[str, list[str]] = {v: [] for v in MOVES.values()}
    w20, strong = boundary[W20].min(), boundary[MEAN].max()
    for name, rows in _configs(boundary[boundary[W20] == w20]):
        rows = rows.sort_values(MEAN)
        weak, high = rows.iloc[0], rows.iloc[-1]
        series = ", ".join(boundary_cell(r) for _, r in rows.iterrows())
        text = (
            f"{name}: {boundary_text(weak)} at {_value(MEAN, weak[MEAN])}, "
            f"{boundary_text(high)} at {_value(MEAN, high[MEAN])} (over the mean winds: {series})"
        )
        groups[MOVES[compare_boundaries(weak, high)]].append(text)
    n = sum(len(v) for v in groups.values())
    return [
        f"* at w20 = {w20:g} m/s, a mean wind of {strong:g} m/s {verdict} the boundary for "
        f"{len(items)} of {n} configurations: " + "; ".join(items)
        for verdict, items in groups.items()
        if items
    ]


#: The paired verdict of "with aerodynamics against without", in words.
AERO_WORDS = {"better": "lower with them", "worse": "higher with them"}


def _aero_item(row, what: str, unit: str = "") -> str:
    word = AERO_WORDS.get(row["verdict"], "not distinguishably changed by them")
    fmt = (lambda v: f"{v:.3g}{unit}") if unit else (lambda v: f"{v:.2f}")
    return (
        f"{what} {word} ({fmt(row['with'])} with, {fmt(row['without'])} without; "
        f"{as_paired(row).text()})"
    )


def aero_lines(boundary: pd.DataFrame, pairs: pd.DataFrame, vehicle: str = "paper") -> list[str]:
    """What the aerodynamics change on ``vehicle``, from the paired comparisons over its plants
    (:func:`~jaxquad.studies.realism_paired.aero_paired`: the share not converged over the
    grid and, hold, the still-air median peak deviation after the gust), and in how many wind
    conditions the boundary with them is lower, higher or not distinguishable (their
    intervals overlap), per reference and controller and over all of them."""
    b = boundary[boundary["vehicle"] == vehicle]
    counts = {}
    for (ref, ctrl), rows in b.groupby(["reference", "controller"], sort=False):
        off = rows[~rows["aero"].astype(bool)].sort_values([MEAN, W20])
        on = rows[rows["aero"].astype(bool)].sort_values([MEAN, W20])
        if len(off) and len(off) == len(on):
            moves = [
                compare_boundaries(a, c) for (_, a), (_, c) in zip(off.iterrows(), on.iterrows())
            ]
            counts[(ref, ctrl)] = [moves.count(m) for m in MOVES]
    if not counts:
        return []
    total = np.sum(list(counts.values()), axis=0)
    shares = pairs[pairs["comparison"] == "share"]
    verdicts = [AERO_WORDS.get(v, "not distinguishable") for v in shares["verdict"]]
    tally = ", ".join(
        f"{verdicts.count(w)} {w}" for w in (*AERO_WORDS.values(), "not distinguishable")
    )
    lines = [
        f"* Over {len(counts)} configurations of `{vehicle}` flown with and without "
        f"aerodynamics on the same plants, the share not converged over the grid is {tally} "
        f"(paired over the plants); over {int(total.sum())} (configuration, wind condition) "
        f"pairs the boundary with them is lower in {total[0]}, higher in {total[1]} and not "
        f"distinguishable (intervals overlapping) in {total[2]}."
    ]
    for (ref, ctrl), (lower, higher, same) in counts.items():
        mine = pairs[(pairs["reference"] == ref) & (pairs["controller"] == ctrl)]
        parts = []
        for _, r in mine.iterrows():
            if r["comparison"] == "share":
                parts.append(_aero_item(r, "the share not converged over the grid is"))
            else:
                parts.append(
                    _aero_item(r, "the median peak deviation after the gust in still air is", " m")
                )
        text = f"* {vehicle}, {ref}, {ctrl}: " + "; ".join(parts)
        text += (
            f"{'; ' if parts else ''}the boundary lower in {lower}, higher in {higher}, "
            f"not distinguishable in {same} wind conditions."
        )
        lines.append(text)
    return lines


def _fault_item(ctrl: str, rows: pd.DataFrame) -> str:
    """How far one controller flies the cut rotor: the smallest fraction above which every
    flight kept its channels in bounds, and the first one that did not."""
    rows = rows.sort_values("fraction", ascending=False)
    ok = (rows["first channel out of bounds"] == "none") & ~rows["diverged"].astype(bool)
    failed = rows[~ok.to_numpy()]
    if not len(failed):
        down = rows["fraction"].min()
        return f"{ctrl} keeps every channel in bounds at every fraction down to {down:g}"
    first = failed.iloc[0]
    flown = rows[rows["fraction"] > first["fraction"]]
    what = (
        f"at {first['fraction']:g} {first['first channel out of bounds']} leaves its bounds at "
        f"{first['t out [s]']:.3g} s"
        + (f" (diverged at {first['t_diverged [s]']:.3g} s)" if first["diverged"] else "")
    )
    if not len(flown):
        return f"{ctrl} does not fly even at {first['fraction']:g}: {what}"
    return f"{ctrl} flies down to {flown['fraction'].min():g}; {what}"


def fault_lines(faults: pd.DataFrame) -> list[str]:
    """Per vehicle, how much of rotor 1's thrust each controller can lose."""
    lines = []
    for vehicle, g in faults.groupby("vehicle", sort=False):
        items = [_fault_item(c, rows) for c, rows in g.groupby("controller", sort=False)]
        lines.append(f"* {vehicle}: " + "; ".join(items) + ".")
    return lines


def payload_lines(payload: pd.DataFrame, match: float = THRUST_MATCH) -> list[str]:
    """Per vehicle: which controllers' hover thrust carries the new mass after every step
    (change / (dm g) within ``match`` of 1, not diverged), and the largest and smallest
    peak altitude error after a step."""
    lines = []
    for vehicle, g in payload.groupby("vehicle", sort=False):
        g = g.reset_index(drop=True)
        ok = (np.abs(g["change / (dm g)"] - 1) <= match) & ~g["diverged"].astype(bool)
        per = ok.groupby(g["controller"], sort=False).all()
        carry = [c for c, v in per.items() if v]
        text = (
            f"* {vehicle}: the hover thrust carries the new mass (change / (dm g) within "
            f"{match:g} of 1) after every step for "
        )
        text += (", ".join(carry) if carry else "no controller") + "; "
        missed = g[~ok]
        if len(missed):
            text += "not for " + ", ".join(
                f"{r['controller']} ({r['change / (dm g)']:.3g} after {r['dm [kg]']:+.3g} kg"
                + (", diverged" if r["diverged"] else "")
                + ")"
                for _, r in missed.iterrows()
            )
        else:
            text += "every controller carries it"
        hi = g.loc[g["peak z error [m]"].idxmax()]
        lo = g.loc[g["peak z error [m]"].idxmin()]
        text += (
            f". Peak altitude error after a step: largest {hi['controller']} "
            f"{hi['peak z error [m]']:.3g} m ({hi['dm [kg]']:+.3g} kg), smallest "
            f"{lo['controller']} {lo['peak z error [m]']:.3g} m ({lo['dm [kg]']:+.3g} kg)."
        )
        lines.append(text)
    return lines
