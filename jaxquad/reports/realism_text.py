"""The realism report's sentences, each computed from a table of
:mod:`jaxquad.studies.realism_tables` or :mod:`jaxquad.studies.realism_faults` and stating
its numbers (``tests/test_realism_text.py`` flips each with hand-made tables). Only
:data:`MODEL_LIMITS` is fixed text: what the model leaves out, not a conclusion."""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad.studies.realism_tables import BOUNDARY, CONFIG, FACTORS, LATENCY, MEAN, W20

#: Two main effects within this many (share of plants) are called comparable; a factor
#: whose effect is below it does not set the boundary.
MARGIN = 0.1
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


def _verdict(rows: pd.DataFrame, margin: float) -> tuple[tuple, str]:
    """(verdict key, description) of one configuration's main effects."""
    rows = rows.sort_values("effect", ascending=False, kind="stable")
    top, second = rows.iloc[0], rows.iloc[1]
    detail = (
        f"{NAMES[top['factor']]}: share not converged {top['lowest']:.2f} at "
        f"{_value(top['factor'], top['lowest at'])} to {top['highest']:.2f} at "
        f"{_value(top['factor'], top['highest at'])}; "
        + ", ".join(f"{NAMES[r['factor']]} {r['effect']:.2f}" for _, r in rows.iloc[1:].iterrows())
    )
    if top["effect"] < margin:
        return ("none",), f"{top['lowest']:.2f} to {top['highest']:.2f} over every factor"
    if top["effect"] - second["effect"] <= margin:
        pair = sorted((top["factor"], second["factor"]), key=FACTORS.index)
        return ("comparable", *pair), detail
    return ("sets", top["factor"]), detail


def factor_lines(effects: pd.DataFrame, margin: float = MARGIN) -> list[str]:
    """What sets the boundary, per configuration: the factor with the largest main effect
    (range of the share not converged over its values, :func:`main_effects`), or two
    comparable ones (within ``margin``), or none (every effect below ``margin``)."""
    groups: dict[tuple, list[str]] = {}
    for name, rows in _configs(effects):
        key, detail = _verdict(rows, margin)
        groups.setdefault(key, []).append(f"{name} ({detail})")
    n = effects.groupby(CONFIG, sort=False).ngroups
    lines = []
    for key, items in groups.items():
        if key[0] == "sets":
            head = (
                f"{NAMES[key[1]]} sets the boundary (largest main effect, more than "
                f"{margin:g} above the next)"
            )
        elif key[0] == "comparable":
            head = (
                f"{NAMES[key[1]]} and {NAMES[key[2]]} are comparable (main effects within "
                f"{margin:g} of each other, above the third)"
            )
        else:
            head = f"no factor changes the share not converged by {margin:g} or more"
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


def _key(v: float) -> float:
    """A boundary for comparison: none within the grid is above every latency."""
    return np.inf if not np.isfinite(v) else float(v)


def wind_boundary_lines(boundary: pd.DataFrame) -> list[str]:
    """How the boundary moves with the mean wind, at the smallest turbulence intensity: its
    value in the weakest against the strongest mean wind, per configuration."""
    groups: dict[str, list[str]] = {"lowers": [], "raises": [], "does not move": []}
    w20, strong = boundary[W20].min(), boundary[MEAN].max()
    for name, rows in _configs(boundary[boundary[W20] == w20]):
        rows = rows.sort_values(MEAN)
        b = rows[BOUNDARY].to_numpy(float)
        series = ", ".join("none" if not np.isfinite(v) else f"{v:g}" for v in b)
        text = (
            f"{name}: {_samples(b[0])} at {_value(MEAN, rows[MEAN].iloc[0])}, {_samples(b[-1])} "
            f"at {_value(MEAN, rows[MEAN].iloc[-1])} (over the mean winds: {series})"
        )
        move = _key(b[-1]) - _key(b[0])
        verdict = "lowers" if move < 0 else "raises" if move > 0 else "does not move"
        groups[verdict].append(text)
    n = sum(len(v) for v in groups.values())
    return [
        f"* at w20 = {w20:g} m/s, a mean wind of {strong:g} m/s {verdict} the boundary for "
        f"{len(items)} of {n} configurations: " + "; ".join(items)
        for verdict, items in groups.items()
        if items
    ]


def _compare(without: np.ndarray, with_: np.ndarray) -> tuple[int, int, int]:
    keyed = np.vectorize(_key)
    a, b = keyed(without), keyed(with_)
    return int(np.sum(b < a)), int(np.sum(b > a)), int(np.sum(b == a))


def aero_lines(boundary: pd.DataFrame, gust: pd.DataFrame, vehicle: str = "paper") -> list[str]:
    """What the aerodynamics change on ``vehicle``: per reference and controller flown with
    and without them, in how many wind conditions the boundary is lower, higher, the same,
    and (hold) the median peak deviation after the gust in still air, without against with."""
    b = boundary[boundary["vehicle"] == vehicle]
    pairs = []
    for (ref, ctrl), rows in b.groupby(["reference", "controller"], sort=False):
        off = rows[~rows["aero"].astype(bool)].sort_values([MEAN, W20])
        on = rows[rows["aero"].astype(bool)].sort_values([MEAN, W20])
        if len(off) and len(off) == len(on):
            pairs.append((ref, ctrl, _compare(off[BOUNDARY].to_numpy(), on[BOUNDARY].to_numpy())))
    if not pairs:
        return []
    total = np.sum([p[2] for p in pairs], axis=0)
    lines = [
        f"* Over {len(pairs)} configurations of `{vehicle}` flown with and without "
        f"aerodynamics and {int(total.sum())} (configuration, wind condition) pairs, the "
        f"boundary with them is lower in {total[0]}, higher in {total[1]}, the same in {total[2]}."
    ]
    for ref, ctrl, (lower, higher, same) in pairs:
        text = f"* {vehicle}, {ref}, {ctrl}: lower in {lower}, higher in {higher}, same in {same}"
        peak = _peaks(gust, vehicle, ref, ctrl)
        lines.append(text + (peak or "") + ".")
    return lines


def _peaks(gust: pd.DataFrame, vehicle: str, ref: str, ctrl: str) -> str | None:
    """The still-air median peak deviation without and with aerodynamics, in words."""
    col = "still air: peak deviation [m]"
    g = gust[(gust["vehicle"] == vehicle) & (gust["reference"] == ref)]
    g = g[g["controller"] == ctrl]
    off, on = g[~g["aero"].astype(bool)], g[g["aero"].astype(bool)]
    if not len(off) or not len(on):
        return None
    a, b = float(off[col].iloc[0]), float(on[col].iloc[0])
    ratio = f" ({b / a:.3g}x)" if a > 0 else ""
    return (
        f"; median peak deviation after the gust in still air {a:.3g} m without, "
        f"{b:.3g} m with{ratio}"
    )


def _gust_item(r) -> str:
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


def gust_lines(gust: pd.DataFrame) -> list[str]:
    """Hold's gust rejection per airframe (:func:`~jaxquad.studies.realism_tables.gust_table`):
    the controllers with the smallest and largest still-air median peak deviation, and the
    range of the share not recovered over every wind condition."""
    lines = []
    col = "still air: peak deviation [m]"
    for (vehicle, aero), g in gust.groupby(["vehicle", "aero"], sort=False):
        g = g.sort_values(col, kind="stable").reset_index(drop=True)
        best, worst = g.iloc[0], g.iloc[-1]
        share = g["every wind: not recovered"]
        text = (
            f"* {airframe(vehicle, aero)}: smallest peak deviation after the gust in still "
            f"air {_gust_item(best)}"
        )
        if len(g) > 1:
            text += f"; largest {_gust_item(worst)}"
        lo, hi = g.loc[share.idxmin()], g.loc[share.idxmax()]
        if share.min() == share.max():
            text += (
                f". Over every wind condition {share.min():.0%} did not recover, for each "
                "controller."
            )
        else:
            text += (
                ". Over every wind condition the share not recovered goes from "
                f"{share.min():.0%} ({lo['controller']}) to {share.max():.0%} ({hi['controller']})."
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


#: What the model leaves out (docs/realism.md, "Aerodynamics"; docs/vehicles.md), and which
#: configurations it affects: a list of the model's limits, not a conclusion from the data.
MODEL_LIMITS = (
    "every configuration: no ground effect, vortex ring state, rotor-rotor or rotor-frame "
    "interaction; one air velocity for all four hubs (the wind does not vary over the "
    "vehicle); the body rates are taken as the Euler rates (p, q, r) = (dphi, dtheta, dpsi); "
    "thrust and rotor torque do not change with the inflow (no translational lift, b and d "
    "constant) and stay along body z (no rotor tilt); one latency for every channel",
    "`paper` without aerodynamics: the wind acts only through the linear drag "
    "-k (v - v_wind) of Table II (k1..k3), which makes no moment, so the wind reaches the "
    "attitude only through the position loop's commands",
    "`paper` with aerodynamics: the coefficients are the Hummingbird's (RotorPy), not "
    "identified on the paper's airframe, and they add to Table II's linear drag; the drags "
    "act at the centre of mass (no centre of pressure), blade flapping k_flap = 0",
    "`crazyflie`: an X frame flown as the '+' of arm sqrt(2) d (combined roll and pitch "
    "torques share rotors differently, and a single rotor's fault disturbs other axes); "
    "RotorPy's parasitic drag and k_flap are 0 for it, and its rotor inertia Jr is not given (0)",
)
