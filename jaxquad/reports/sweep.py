"""A sweep's report: ``summary.md``, heatmaps, a failure map, ECDFs and Sobol indices.

Everything here reads the results table only (``results.parquet``), so it can be rerun on a
finished sweep (``jaxquad sweep FILE --report-only``) or from a notebook.
"""

from __future__ import annotations

import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from jaxquad.physics.state import CHANNELS  # noqa: E402
from jaxquad.studies.spec import SweepSpec, public_key  # noqa: E402

_UNITS = {
    "m": "kg",
    "l": "m",
    "Ixx": "kg m²",
    "Iyy": "kg m²",
    "Izz": "kg m²",
    "Jr": "kg m²",
    "b": "N s²",
    "d": "N m s²",
    "k1": "N s/m",
    "k2": "N s/m",
    "k3": "N s/m",
    "k4": "N m s²",
    "k5": "N m s²",
    "k6": "N m s²",
    "g": "m/s²",
    "w_max": "rad/s",
    "tau_motor": "s",
    "c": "1/s",
    "const": "N or N m",
    "amp": "N or N m",
    "freq": "Hz",
    "phase": "rad",
    "eps": "-",
    "dt_ctrl": "s",
}
_STATE_UNITS = {
    "x": "m",
    "y": "m",
    "z": "m",
    "phi": "rad",
    "theta": "rad",
    "psi": "rad",
    "dx": "m/s",
    "dy": "m/s",
    "dz": "m/s",
    "dphi": "rad/s",
    "dtheta": "rad/s",
    "dpsi": "rad/s",
}
_INDEX_UNITS = {
    "ISE": "{e}² s",
    "IAE": "{e} s",
    "ITSE": "{e}² s²",
    "ITAE": "{e} s²",
    "MSE": "{e}²",
    "effort": "{u}² s",
    "peak_u": "{u}",
    "chattering": "{u}/s",
    "chatter_hz": "Hz",
    "final_error": "{e}",
}


def axis_label(key: str, law: str = "equivalent") -> str:
    """``plant.m`` -> ``plant.m [kg]``; gains get the units of the law (SPEC 6)."""
    key = public_key(key)
    parts = key.split(".")
    last = parts[-1]
    if parts[0] == "gains" and last in ("lambda", "alpha", "u_max"):
        ch = parts[1]
        unit = "normalised" if law == "equivalent" else ("N" if ch == "z" else "N m")
        unit = unit if last != "u_max" else unit
    elif parts[0] in ("init", "noise", "ref"):
        unit = _STATE_UNITS.get(last, "")
    else:
        unit = _UNITS.get(last, "")
    return f"{key} [{unit}]" if unit else key


def index_label(col: str) -> str:
    """``z.ISE`` -> ``z.ISE [m² s]``."""
    if col == "peak_rpm":
        return "peak rotor speed [rpm]"
    ch, name = col.split(".", 1)
    e = "m" if ch in ("x", "y", "z") else "rad"
    u = "N" if ch == "z" else "N m"
    unit = _INDEX_UNITS.get(name, "").format(e=e, u=u)
    return f"{col} [{unit}]" if unit else col


def wilson_interval(failures: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return (0.0, 1.0)
    p = failures / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def converged(df: pd.DataFrame, tolerance: float) -> pd.Series:
    """Not diverged and every channel's |final error| below ``tolerance``."""
    ok = ~df["diverged"].astype(bool)
    for ch in CHANNELS:
        ok &= df[f"{ch}.final_error"].abs() < tolerance
    return ok


def cell_statistic(values: pd.Series, statistic: str) -> float:
    if values.empty:
        return float("nan")
    return {
        "mean": values.mean,
        "median": values.median,
        "max": values.max,
        "p95": lambda: values.quantile(0.95),
    }[statistic]()


def cell_table(df: pd.DataFrame, spec: SweepSpec, index: str) -> pd.DataFrame:
    """Per grid cell: the grid values and mean, p95, worst and failure rate of ``index``."""
    axes = [public_key(k) for k in spec.grid]
    rows = []
    for cell, g in df.groupby("cell", sort=True):
        alive = g.loc[~g["diverged"].astype(bool), index]
        row = {a: g[a].iloc[0] for a in axes}
        row.update(
            cell=cell,
            n=len(g),
            failure_rate=float(g["diverged"].mean()),
            mean=alive.mean(),
            p95=alive.quantile(0.95) if len(alive) else np.nan,
            worst=alive.max() if len(alive) else np.nan,
        )
        rows.append(row)
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------- figures
def heatmap(df: pd.DataFrame, spec: SweepSpec, index: str, path: str) -> None:
    """Per-cell statistic of ``index`` over the report's two axes; failed cells hatched.

    Grid axes are used as they are; Monte Carlo fields are binned (12 bins each). A cell's
    statistic is over its non-diverged variants; a cell with any failure is marked with its
    failure rate, and a cell where every variant failed is grey and crossed out, never
    coloured as if it had a value.
    """
    ax_x, ax_y = [public_key(a) for a in spec.report["axes"][:2]]
    d = df.copy()
    for a in (ax_x, ax_y):
        if spec.grid and a in [public_key(k) for k in spec.grid]:
            d[a + "#"] = d[a]
        else:
            d[a + "#"] = pd.cut(d[a], 12).apply(lambda iv: iv.mid).astype(float)
    xs = np.sort(d[ax_x + "#"].unique())
    ys = np.sort(d[ax_y + "#"].unique())
    stat = np.full((len(ys), len(xs)), np.nan)
    fail = np.zeros_like(stat)
    count = np.zeros_like(stat)
    for (x, y), g in d.groupby([ax_x + "#", ax_y + "#"]):
        i, j = np.searchsorted(ys, y), np.searchsorted(xs, x)
        alive = g.loc[~g["diverged"].astype(bool), index]
        stat[i, j] = cell_statistic(alive, spec.report["statistic"])
        fail[i, j] = g["diverged"].mean()
        count[i, j] = len(g)
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    positive = np.nanmin(stat) > 0 if np.isfinite(stat).any() else False
    norm = (
        matplotlib.colors.LogNorm()
        if positive and np.nanmax(stat) / np.nanmin(stat) > 100
        else None
    )
    ax.set_facecolor("0.75")
    mesh = ax.pcolormesh(
        np.arange(len(xs) + 1),
        np.arange(len(ys) + 1),
        np.ma.masked_invalid(stat),
        cmap="viridis",
        norm=norm,
        shading="flat",
    )
    fig.colorbar(mesh, ax=ax, label=f"{spec.report['statistic']} of {index_label(index)}")
    for i in range(len(ys)):
        for j in range(len(xs)):
            if count[i, j] == 0:
                continue
            if fail[i, j] >= 1:
                ax.plot([j, j + 1], [i, i + 1], "k-", lw=0.8)
                ax.plot([j, j + 1], [i + 1, i], "k-", lw=0.8)
            elif fail[i, j] > 0:
                ax.add_patch(
                    matplotlib.patches.Rectangle(
                        (j, i), 1, 1, fill=False, hatch="//", edgecolor="red", lw=0
                    )
                )
                ax.text(
                    j + 0.5,
                    i + 0.5,
                    f"{fail[i, j]:.0%}",
                    ha="center",
                    va="center",
                    fontsize=6,
                    color="red",
                )
    _ticks(ax, xs, ys)
    ax.set_xlabel(axis_label(ax_x, spec.settings.law))
    ax.set_ylabel(axis_label(ax_y, spec.settings.law))
    ax.set_title(
        f"{spec.name}: {index} ({spec.settings.law} law)\n"
        "grey ×: every variant diverged; red hatch: share that diverged",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _ticks(ax, xs, ys):
    def fmt(v):
        return f"{v:.3g}"

    step_x = max(1, len(xs) // 10)
    step_y = max(1, len(ys) // 10)
    ax.set_xticks(
        np.arange(len(xs))[::step_x] + 0.5, [fmt(v) for v in xs[::step_x]], rotation=45, fontsize=7
    )
    ax.set_yticks(np.arange(len(ys))[::step_y] + 0.5, [fmt(v) for v in ys[::step_y]], fontsize=7)


def failure_map(df: pd.DataFrame, spec: SweepSpec, path: str) -> None:
    """Failure rate over the two report axes (grid) or diverged variants in a scatter (MC)."""
    ax_x, ax_y = [public_key(a) for a in spec.report["axes"][:2]]
    fig, ax = plt.subplots(figsize=(7, 5.2))
    grid_axes = [public_key(k) for k in spec.grid]
    if ax_x in grid_axes and ax_y in grid_axes:
        rate = df.groupby([ax_y, ax_x])["diverged"].mean().unstack()
        mesh = ax.pcolormesh(
            np.arange(rate.shape[1] + 1),
            np.arange(rate.shape[0] + 1),
            rate.to_numpy(float),
            cmap="Reds",
            vmin=0,
            vmax=1,
        )
        fig.colorbar(mesh, ax=ax, label="failure rate")
        _ticks(ax, rate.columns.to_numpy(float), rate.index.to_numpy(float))
    else:
        bad = df["diverged"].astype(bool)
        ax.scatter(df.loc[~bad, ax_x], df.loc[~bad, ax_y], s=3, c="tab:blue", label="tracked")
        ax.scatter(
            df.loc[bad, ax_x],
            df.loc[bad, ax_y],
            s=8,
            c="tab:red",
            marker="x",
            label=f"diverged ({int(bad.sum())})",
        )
        ax.legend(fontsize=8)
    ax.set_xlabel(axis_label(ax_x, spec.settings.law))
    ax.set_ylabel(axis_label(ax_y, spec.settings.law))
    ax.set_title(f"{spec.name}: where it fails", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def ecdf(df: pd.DataFrame, spec: SweepSpec, indices: list[str], path: str) -> None:
    """Empirical CDFs of Monte Carlo indices (non-diverged variants; log x)."""
    fig, axes = plt.subplots(1, len(indices), figsize=(4.2 * len(indices), 3.4), squeeze=False)
    alive = df.loc[~df["diverged"].astype(bool)]
    for ax, col in zip(axes[0], indices):
        v = np.sort(alive[col].to_numpy(float))
        if len(v):
            ax.step(v, np.arange(1, len(v) + 1) / len(v), where="post")
            if v[0] > 0 and v[-1] / v[0] > 100:
                ax.set_xscale("log")
        ax.set_xlabel(index_label(col))
        ax.set_ylabel("share of variants")
        ax.grid(alpha=0.3)
        ax.set_title(f"{len(v)} tracked, {len(df) - len(v)} diverged", fontsize=8)
    fig.suptitle(f"{spec.name}: distribution of indices", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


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


# ----------------------------------------------------------------------------- summary
def _fmt(x) -> str:
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    try:
        return f"{float(x):.4g}"
    except (TypeError, ValueError):
        return str(x)


def _md_table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    return "\n".join(lines)


def heatmap_name(col: str) -> str:
    """File name of the heatmap of index ``col`` (``z.ISE`` -> ``heatmap_z_ISE.png``)."""
    return f"heatmap_{col.replace('.', '_')}.png"


def report_files(spec: SweepSpec) -> list[str]:
    """Names of every file :func:`write_report` writes into OUT for this spec."""
    names = [
        "summary.md",
        *(heatmap_name(c) for c in spec.report["heatmaps"] or [spec.report["index"]]),
        "failure_map.png",
    ]
    if spec.mc:
        names.append("ecdf.png")
    if spec.grid and spec.mc:
        names.append("cells.csv")
    return names


def write_report(
    spec: SweepSpec,
    df: pd.DataFrame,
    out: str,
    elapsed: float | None = None,
    chunk: int | None = None,
    devices: int = 1,
    rss_chunks_mb: float | None = None,
) -> str:
    """Write ``summary.md`` and the figures into ``out``; returns the summary's path."""
    rep = spec.report
    index = rep["index"]
    heat = rep["heatmaps"] or [index]
    varied = [public_key(k) for k in spec.varied]
    n = len(df)
    fails = int(df["diverged"].sum())
    lo, hi = wilson_interval(fails, n)
    ok = converged(df, rep["tolerance"])
    s = spec.settings
    lines = [
        f"# Sweep `{spec.name}`",
        "",
        spec.description,
        "",
        "Generated by `jaxquad sweep`; do not edit by hand.",
        "",
        "## What was run",
        "",
        f"* spec: `{spec.path}` (sha256 `{spec.digest()[:16]}`)",
        f"* law `{s.law}`, reference `{s.reference}`, T = {s.T:g} s, dt = {s.dt:g} s, "
        f"dt_ctrl = {s.dt_ctrl:g} s, aero moment `{s.aero_moment}`, "
        f"{'float64' if s.x64 else 'float32'}",
        f"* {n} variants"
        + (
            f" = {spec.n_cells} grid cells x {n // spec.n_cells} Monte Carlo plants"
            if spec.grid and spec.mc
            else ""
        ),
        f"* chunk {chunk}, devices {devices}, seed {spec.seed}",
    ]
    if elapsed is not None:
        import resource

        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        lines.append(
            f"* wall time {elapsed:.1f} s for the chunks run by this invocation "
            f"(compilation included)"
        )
        if rss_chunks_mb is not None:
            lines.append(
                f"* peak RSS {rss_chunks_mb:.0f} MB while simulating (set by the chunk "
                f"size, not by N); {rss:.0f} MB including the merge and this report "
                "(which hold the N-row table)"
            )
    for k, v in spec.grid.items():
        lines.append(f"* grid `{public_key(k)}`: {len(v)} values in [{v.min():g}, {v.max():g}]")
    for d in spec.mc:
        lines.append(
            f"* Monte Carlo `{public_key(d.key)}`: {d.dist}({', '.join(f'{k}={v:g}' for k, v in d.args.items())})"
            f"{' x nominal' if d.relative else ''}, sampler `{spec.sampler}`"
        )
    for k, v in spec.fixed.items():
        lines.append(f"* fixed `{public_key(k)}` = {v:g}")
    lines += [
        "",
        "## Outcome",
        "",
        f"* diverged: {fails} of {n} = {fails / n:.2%} (95 % Wilson interval [{lo:.2%}, {hi:.2%}])",
        f"* converged (not diverged and every |final error| < {rep['tolerance']:g}): "
        f"{int(ok.sum())} of {n} = {ok.mean():.2%}",
        "",
    ]
    alive = df.loc[~df["diverged"].astype(bool)]
    show = ["variant", *varied, index, "diverged", "t_diverged"]
    if len(alive):
        lines += [
            f"### Best variants by `{index}`",
            "",
            _md_table(alive.nsmallest(5, index)[show]),
            "",
        ]
    worst = pd.concat(
        [df[df["diverged"].astype(bool)].sort_values("t_diverged"), alive.nlargest(5, index)]
    ).head(5)
    lines += [
        f"### Worst variants (diverged first, earliest first; then largest `{index}`)",
        "",
        _md_table(worst[show]),
        "",
    ]
    stat_cols = [
        f"{ch}.{k}" for ch in CHANNELS for k in ("ISE", "IAE", "ITAE", "effort", "chattering")
    ]
    stats = alive[stat_cols + ["peak_rpm"]].describe(percentiles=[0.05, 0.5, 0.95]).T
    stats = stats[["mean", "std", "min", "5%", "50%", "95%", "max"]].reset_index(names="index")
    lines += ["## Index statistics (non-diverged variants)", "", _md_table(stats), ""]
    if spec.grid and spec.mc:
        cells = cell_table(df, spec, index)
        cells.to_csv(os.path.join(out, "cells.csv"), index=False)
        lines += [
            f"## Per grid cell: `{index}` over the Monte Carlo plants",
            "",
            "(all cells in `cells.csv`)",
            "",
            _md_table(cells.head(40)),
            "",
        ]
    figures = []
    for col in heat:
        name = heatmap_name(col)
        heatmap(df, spec, col, os.path.join(out, name))
        figures.append(name)
    failure_map(df, spec, os.path.join(out, "failure_map.png"))
    figures.append("failure_map.png")
    if spec.mc:
        ecdf(df, spec, heat, os.path.join(out, "ecdf.png"))
        figures.append("ecdf.png")
    if spec.sensitivity:
        sob = sobol_table(df, spec, heat)
        lines += [
            "## Global sensitivity (Sobol indices, Saltelli design, scipy.stats.sobol_indices)",
            "",
            _md_table(sob),
            "",
        ]
    elif spec.mc:
        sob = first_order_given_data(df, spec, heat)
        if len(sob):
            lines += [
                "## Global sensitivity (first-order Sobol indices from the sample)",
                "",
                "Correlation-ratio estimator on 20 equal-count bins (bias ~ 20/n); for total "
                "indices run the study with `sensitivity = true` (Saltelli design).",
                "",
                _md_table(sob),
                "",
            ]
    lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    path = os.path.join(out, "summary.md")
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
    return path
