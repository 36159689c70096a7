"""What a sweep's best and worst variants cannot tell: a variant on the grid's edge (the
optimum or the failure may lie outside what was swept), and a best variant whose rotor speed
or input is unbounded because the spec sets no limit (it may win by a thrust no vehicle
has)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from jaxquad.physics.param_keys import get
from jaxquad.physics.state import CHANNELS
from jaxquad.sim.convergence import over_tolerance
from jaxquad.spec.sweep import SweepSpec
from jaxquad.spec.values import public_key


def key_value(row: pd.Series, spec: SweepSpec, key: str) -> float:
    """The value the variant ``row`` flew at the canonical ``key``: its own column where the
    key is varied, else the spec's fixed value, else the vehicle's."""
    column = public_key(key)
    if column in row.index:
        return float(row[column])
    if key in spec.fixed:
        return float(spec.fixed[key])
    return float(get(spec.base, key))


def grid_edges(row: pd.Series, spec: SweepSpec) -> list[str]:
    """The grid axes (numeric, at least 3 values: with two, every value is an edge) at
    whose smallest or largest value ``row`` lies, as ``"`key` = v (the largest of n)"``."""
    out = []
    for key, values in spec.grid.items():
        values = np.asarray(values)
        if values.dtype.kind not in "fiu" or len(np.unique(values)) < 3:
            continue
        v = float(row[public_key(key)])
        for end, edge in (("smallest", values.min()), ("largest", values.max())):
            if v == float(edge):
                out.append(f"`{public_key(key)}` = {v:.4g} (the {end} of {len(values)} values)")
    return out


#: The unit of each channel's law output (``<channel>.peak_u``).
_UNIT = {"z": "N", "phi": "N m", "theta": "N m", "psi": "N m"}


def unbounded(row: pd.Series, spec: SweepSpec) -> list[str]:
    """The limits the variant ``row`` flew without, each with the peak it reached: the rotor
    speed (``plant.w_max`` = inf, ``peak_rpm``) and each channel's law output
    (``gains.<ch>.u_max`` = inf, ``<ch>.peak_u`` in N or N m)."""
    out = []
    if math.isinf(key_value(row, spec, "plant.w_max")) and "peak_rpm" in row.index:
        out.append(
            f"its rotors reached {row['peak_rpm']:,.0f} rpm with no rotor-speed limit set "
            "(`plant.w_max` = inf)"
        )
    free = [
        ch
        for ch in CHANNELS
        if f"{ch}.peak_u" in row.index and math.isinf(key_value(row, spec, f"gains.{ch}.u_max"))
    ]
    if free:
        peaks = ", ".join(f"{ch} {row[f'{ch}.peak_u']:.4g} {_UNIT[ch]}" for ch in free)
        out.append(
            f"no limit on the law's output of {', '.join(free)} (`gains.<channel>.u_max` = "
            f"inf; peaks `<channel>.peak_u`: {peaks})"
        )
    return out


def edge_lines(df: pd.DataFrame, spec: SweepSpec, index: str, best, worst) -> list[str]:
    """Bullets on the best variant (``best``: its row, or None when every variant diverged)
    and the worst (``worst``: its row): each on the grid's edge, and the best one's unbounded
    rotor speed and inputs. Empty when there is nothing to say."""
    lines = []
    for label, row in (("best", best), ("worst", worst)):
        if row is None:
            continue
        edges = grid_edges(row, spec)
        if edges:
            lines.append(
                f"* the {label} variant by `{index}` (variant {int(row['variant'])}) lies on "
                f"the grid's edge: {', '.join(edges)}; the "
                + ("optimum" if label == "best" else "worst case")
                + " may lie outside the grid: widen it"
            )
    if best is not None and "outcome" in best.index and best["outcome"] != "converged":
        lines.append(
            f"* the best variant by `{index}` (variant {int(best['variant'])}) did not converge "
            f"({best['outcome']}: {_unsettled_channels(best, spec)}); " + _best_converged(df, index)
        )
    if best is not None:
        limits = unbounded(best, spec)
        if limits:
            lines.append(
                f"* the best variant (variant {int(best['variant'])}) is unbounded: "
                + "; ".join(limits)
                + ": set the limits to rank only what a vehicle can fly"
            )
    return lines + [""] if lines else []


def _unsettled_channels(row: pd.Series, spec: SweepSpec) -> str:
    """The channels whose |final error| reached the tolerance, e.g. ``psi final error
    -0.0832 (tolerance 0.05)``; the lost axis for a lost flight."""
    if row.get("outcome") == "lost":
        return f"lost in {row['lost']} at t = {row['t_lost']:.3g} s"
    tol = spec.report.tolerance
    finals = {ch: row[f"{ch}.final_error"] for ch in CHANNELS if f"{ch}.final_error" in row}
    return (over_tolerance(finals, tol) or "diverged") + f" (tolerance {tol:g})"


def _best_converged(df: pd.DataFrame, index: str) -> str:
    """Which variant is best by ``index`` among the converged ones, or that none is."""
    ok = df.loc[df["outcome"] == "converged"]
    if not len(ok) or not ok[index].notna().any():
        return "no variant converged"
    row = ok.loc[ok[index].idxmin()]
    return f"the best converged one is variant {int(row['variant'])} (`{index}` {row[index]:.4g})"
