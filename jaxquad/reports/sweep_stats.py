"""Statistics of a sweep's results table: failure-rate intervals, convergence, per-cell
statistics and Sobol sensitivity indices (pandas in, pandas or floats out)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad.sim.convergence import judge
from jaxquad.spec.sweep import SweepSpec
from jaxquad.spec.values import public_key
from jaxquad.studies.certify import wilson_interval  # noqa: F401 (the reports import it here)


def worst_variants(df: pd.DataFrame, index: str, n: int) -> pd.DataFrame:
    """The ``n`` worst rows by ``index``: diverged first (earliest failure first), then the
    flown ones whose ``index`` was never reached (NaN: a settling or recovery time, which
    is worse than any reached one), then the largest ``index``."""
    diverged = df["diverged"].astype(bool)
    alive = df.loc[~diverged]
    unreached = alive.loc[alive[index].isna()]
    return pd.concat(
        [df.loc[diverged].sort_values("t_diverged"), unreached, alive.nlargest(n, index)]
    ).head(n)


def converged(df: pd.DataFrame, tolerance: float, position_tolerance: float = 0.5) -> pd.Series:
    """Not diverged, every channel's |final error| below ``tolerance`` and, for position
    references, every final |p_ref - p| below ``position_tolerance``
    (:func:`jaxquad.sim.convergence.judge`)."""
    return pd.Series(judge(df, tolerance, position_tolerance)["converged"], index=df.index)


def outcome_lines(counted: dict, tolerance: float, position_tolerance: float) -> list[str]:
    """Bullet lines of :func:`jaxquad.sim.convergence.outcomes`: the lost flights (position
    references, per axis that left first), the converged ones, the rest that flew to the end,
    and the tilt-limited shares where the table has them. Each line states its count."""
    n, position = counted["n"], counted["position"]
    lines = []
    if position:
        per_axis = ", ".join(f"{ax} {k}" for ax, k in counted["lost_axis"].items())
        lines.append(
            f"* lost (flew to the end, a final |p_ref - p| >= {position_tolerance:g} m): "
            f"{counted['lost']} of {n} = {_share(counted['lost'], n)} "
            f"(axis that left first: {per_axis})"
        )
    condition = f"every |final error| < {tolerance:g}" + (
        f" and every final |p_ref - p| < {position_tolerance:g} m" if position else ""
    )
    rest = counted["unsettled"]
    lines += [
        f"* converged (not diverged, {condition}): {counted['converged']} of {n} = "
        f"{_share(counted['converged'], n)}",
        f"* flew to the end without converging{' or being lost' if position else ''}: "
        f"{rest} of {n} = {_share(rest, n)}",
    ]
    if "tilt_limited" in counted:
        line = (
            f"* tilt-limited: {counted['tilt_limited']} of {n} flights = "
            f"{_share(counted['tilt_limited'], n)}"
        )
        if "tilt_limited_time_share" in counted:
            line += f"; {counted['tilt_limited_time_share']:.2%} of the flight time on average"
        lines.append(line)
    return lines


def _share(k: int, n: int) -> str:
    return f"{k / n:.2%}" if n else "-"


def cell_statistic(values: pd.Series, statistic: str) -> float:
    """``statistic`` (mean | median | p95 | max) of one cell's values; NaN if there are none."""
    if values.empty:
        return float("nan")
    return {
        "mean": values.mean,
        "median": values.median,
        "max": values.max,
        "p95": lambda: values.quantile(0.95),
    }[statistic]()


def cell_table(df: pd.DataFrame, spec: SweepSpec, index: str) -> pd.DataFrame:
    """Per grid cell of a grid crossed with Monte Carlo: the grid values, how its draws
    ended with the share not converged, its 95 % Wilson interval and 99 % bound
    (:func:`jaxquad.reports.sweep_outcome.cell_rates`), and the mean, p95 and worst of
    ``index`` over the cell's non-diverged variants."""
    from jaxquad.reports.sweep_outcome import cell_rates

    rates = cell_rates(df, spec).set_index("cell")
    rows = []
    for cell, g in df.groupby("cell", sort=True):
        alive = g.loc[~g["diverged"].astype(bool), index]
        row = rates.loc[cell].to_dict() if cell in rates.index else {}
        row.update(
            cell=cell,
            mean=alive.mean(),
            p95=alive.quantile(0.95) if len(alive) else np.nan,
            worst=alive.max() if len(alive) else np.nan,
        )
        rows.append(row)
    axes = [public_key(k) for k in spec.grid]
    first = [*axes, "cell"]
    out = pd.DataFrame(rows)
    return out[first + [c for c in out if c not in first]]


def sobol_table(df: pd.DataFrame, spec: SweepSpec, indices: list[str]) -> pd.DataFrame:
    """First-order and total Sobol indices of each index to each sampled field.

    Uses ``scipy.stats.sobol_indices`` (Saltelli 2010 estimators) on the A, B, AB_i rows of a
    ``sensitivity = true`` design; computed over the first grid cell when there is a grid.
    Diverged variants make the index infinite for this purpose, so they are excluded from a
    study by replacing the index with the worst finite value (documented, conservative).
    """
    from scipy.stats import sobol_indices

    d0 = df[df["cell"] == df["cell"].min()]
    n = spec.samples
    rows = []
    for col in indices:
        v = d0[col].to_numpy(float).copy()
        bad = d0["diverged"].to_numpy(bool) | ~np.isfinite(v)
        if bad.all():
            continue
        v[bad] = np.nanmax(v[~bad])
        by = {lab: v[(d0["design"] == lab).to_numpy()] for lab in d0["design"].unique()}
        f_ab = np.stack([by[f"AB{i}"] for i in range(len(spec.mc))])[:, None, :]
        res = sobol_indices(func={"f_A": by["A"][None], "f_B": by["B"][None], "f_AB": f_ab}, n=n)
        first = np.reshape(res.first_order, (-1, len(spec.mc)))[0]  # scipy drops s = 1
        total = np.reshape(res.total_order, (-1, len(spec.mc)))[0]
        for i, dist in enumerate(spec.mc):
            rows.append(
                {
                    "index": col,
                    "field": public_key(dist.key),
                    "first_order": float(first[i]),
                    "total": float(total[i]),
                }
            )
    return pd.DataFrame(rows)


def first_order_given_data(
    df: pd.DataFrame, spec: SweepSpec, indices: list[str], bins: int = 20
) -> pd.DataFrame:
    """First-order Sobol indices estimated from any Monte Carlo sample (no special design).

    S_i = Var(E[Y | X_i]) / Var(Y), with E[Y | X_i] the mean of Y in ``bins`` equal-count
    bins of X_i (the correlation-ratio estimator; biased upwards by about bins/n). Total
    indices need the Saltelli design (``sensitivity = true``). Computed over the first grid
    cell when there is a grid; diverged variants are left out.
    """
    d0 = df[(df["cell"] == df["cell"].min()) & ~df["diverged"].astype(bool)]
    rows = []
    for col in indices:
        y = d0[col].to_numpy(float)
        var = y.var()
        for dist in spec.mc:
            x = d0[public_key(dist.key)].to_numpy(float)
            if len(y) < 2 * bins or var == 0:
                continue
            order = np.argsort(x, kind="stable")
            groups = np.array_split(y[order], bins)
            means = np.array([g.mean() for g in groups])
            sizes = np.array([len(g) for g in groups])
            s1 = float(np.sum(sizes * (means - y.mean()) ** 2) / len(y) / var)
            rows.append({"index": col, "field": public_key(dist.key), "first_order": s1})
    return pd.DataFrame(rows)
