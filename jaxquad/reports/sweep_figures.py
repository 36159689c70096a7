"""A sweep's figures: heatmaps of an index over the report's two axes, the failure map and
the ECDFs of the Monte Carlo indices (PNG, from the results table)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from jaxquad.reports.labels import axis_label, index_label  # noqa: E402
from jaxquad.reports.sweep_stats import cell_statistic  # noqa: E402
from jaxquad.spec.sweep import SweepSpec  # noqa: E402
from jaxquad.spec.values import public_key  # noqa: E402


def heatmap(df: pd.DataFrame, spec: SweepSpec, index: str, path: str) -> None:
    """Per-cell statistic of ``index`` over the report's two axes; failed cells hatched.

    Grid axes are used as they are; Monte Carlo fields are binned (12 bins each). A cell's
    statistic is over its non-diverged variants; a cell with any failure is marked with its
    failure rate, and a cell where every variant failed is grey and crossed out, never
    coloured as if it had a value.
    """
    ax_x, ax_y = [public_key(a) for a in spec.report.axes[:2]]
    xs, ys, stat, fail, count = _cells(df, spec, index, ax_x, ax_y)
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
    fig.colorbar(mesh, ax=ax, label=f"{spec.report.statistic} of {index_label(index)}")
    _mark_failures(ax, fail, count)
    empty = _mark_empty(ax, count)
    _ticks(ax, xs, ys)
    ax.set_xlabel(axis_label(ax_x, spec.settings.controller))
    ax.set_ylabel(axis_label(ax_y, spec.settings.controller))
    note = _pooled_note(spec)
    ax.set_title(
        f"{spec.name}: {index} ({_controller_text(spec)})\n"
        "grey ×: every variant diverged; red hatch: share that diverged"
        + (f"; white dotted: no sample ({empty} bins)" if empty else "")
        + (f"\n{note}" if note else ""),
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _cells(df: pd.DataFrame, spec: SweepSpec, index: str, ax_x: str, ax_y: str):
    """The heatmap's cells over the columns ``ax_x``, ``ax_y`` (Monte Carlo fields binned):
    (xs (nx,), ys (ny,), statistic, failure rate, variant count); the last three (ny, nx)."""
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
        stat[i, j] = cell_statistic(alive, spec.report.statistic)
        fail[i, j] = g["diverged"].mean()
        count[i, j] = len(g)
    return xs, ys, stat, fail, count


def _mark_failures(ax, fail: np.ndarray, count: np.ndarray) -> None:
    """Cross out the cells where every variant failed; hatch and label (share) the cells
    where some did. ``fail`` and ``count``: (ny, nx) failure rates and variant counts."""
    ny, nx = fail.shape
    for i in range(ny):
        for j in range(nx):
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


def _mark_empty(ax, count: np.ndarray) -> int:
    """Draw the cells that hold no variant (Monte Carlo bins nothing fell in) white and
    dotted, unlike the grey of a cell where every variant diverged; returns how many."""
    empty = np.argwhere(count == 0)
    for i, j in empty:
        ax.add_patch(
            matplotlib.patches.Rectangle(
                (j, i), 1, 1, facecolor="white", hatch="..", edgecolor="0.6", lw=0
            )
        )
    return len(empty)


def _ticks(ax, xs, ys):
    """At most ~10 tick labels per axis at the cell centres (xs, ys: the cells' values)."""

    def fmt(v):
        return str(v) if isinstance(v, str) else f"{v:.3g}"

    step_x = max(1, len(xs) // 10)
    step_y = max(1, len(ys) // 10)
    ax.set_xticks(
        np.arange(len(xs))[::step_x] + 0.5, [fmt(v) for v in xs[::step_x]], rotation=45, fontsize=7
    )
    ax.set_yticks(np.arange(len(ys))[::step_y] + 0.5, [fmt(v) for v in ys[::step_y]], fontsize=7)


#: How the failure map abbreviates the outcome that dominates a cell's failures.
FAILURE_LETTERS = {"diverged": "D", "lost": "L", "unsettled": "U"}
#: The Monte Carlo failure scatter's marker per outcome.
_OUTCOME_STYLE = {
    "converged": dict(s=3, c="tab:blue", marker="o"),
    "unsettled": dict(s=8, c="tab:purple", marker="+"),
    "lost": dict(s=8, c="tab:orange", marker="^"),
    "diverged": dict(s=8, c="tab:red", marker="x"),
}


def failure_cells(df: pd.DataFrame, spec: SweepSpec, ax_x: str, ax_y: str) -> pd.DataFrame:
    """The failure map's data over two grid axes: one row per cell with ``ax_x``, ``ax_y``,
    ``n``, ``share`` (of its variants that did not converge) and ``dominant`` (the failure
    outcome most of them had, ties in :data:`FAILURE_LETTERS` order; "" when all converged)."""
    from jaxquad.reports.sweep_outcome import with_outcomes

    d = with_outcomes(df, spec.report)
    rows = []
    for (y, x), g in d.groupby([ax_y, ax_x], sort=True):
        counts = g["outcome"].value_counts()
        failed = {o: int(counts.get(o, 0)) for o in FAILURE_LETTERS}
        top = max(failed, key=failed.get)
        rows.append(
            {
                ax_x: x,
                ax_y: y,
                "n": len(g),
                "share": 1.0 - int(counts.get("converged", 0)) / len(g),
                "dominant": top if failed[top] else "",
            }
        )
    return pd.DataFrame(rows)


def failure_map(df: pd.DataFrame, spec: SweepSpec, path: str) -> None:
    """Where it fails, every outcome counted: over two grid axes, the share of each cell's
    variants that did NOT converge, with the outcome that dominates written in the cell;
    over a Monte Carlo field, every variant coloured by its outcome; over one report axis,
    the share not converged and the share diverged against the varied value."""
    if len(spec.report.axes) < 2:
        return _failure_line(df, spec, path)
    ax_x, ax_y = [public_key(a) for a in spec.report.axes[:2]]
    fig, ax = plt.subplots(figsize=(7, 5.2))
    grid_axes = [public_key(k) for k in spec.grid]
    if ax_x in grid_axes and ax_y in grid_axes:
        cells = failure_cells(df, spec, ax_x, ax_y)
        share = cells.pivot(index=ax_y, columns=ax_x, values="share")
        mesh = ax.pcolormesh(
            np.arange(share.shape[1] + 1),
            np.arange(share.shape[0] + 1),
            share.to_numpy(float),
            cmap="Reds",
            vmin=0,
            vmax=1,
        )
        fig.colorbar(mesh, ax=ax, label="share not converged")
        _ticks(ax, share.columns.to_numpy(), share.index.to_numpy())
        _dominant_text(ax, cells, share, ax_x, ax_y)
        title = (
            "share NOT converged per cell (every outcome counted)\nletter: the outcome most "
            "of its failures had (D diverged, L lost, U unsettled)"
        )
    else:
        _outcome_scatter(ax, df, spec, ax_x, ax_y)
        title = "every variant by outcome"
    ax.set_xlabel(axis_label(ax_x, spec.settings.controller))
    ax.set_ylabel(axis_label(ax_y, spec.settings.controller))
    note = _pooled_note(spec, exclude=(ax_x, ax_y))
    ax.set_title(f"{spec.name}: {title}" + (f"\n{note}" if note else ""), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _dominant_text(ax, cells: pd.DataFrame, share: pd.DataFrame, ax_x: str, ax_y: str):
    """Each failing cell's dominant outcome's letter and, over more than one variant, its
    share, e.g. ``L 60%``."""
    xs, ys = list(share.columns), list(share.index)
    for _, c in cells.iterrows():
        if not c["dominant"]:
            continue
        ax.text(
            xs.index(c[ax_x]) + 0.5,
            ys.index(c[ax_y]) + 0.5,
            FAILURE_LETTERS[c["dominant"]] + (f" {c['share']:.0%}" if c["n"] > 1 else ""),
            ha="center",
            va="center",
            fontsize=6,
            color="white" if c["share"] > 0.6 else "black",
        )


def _outcome_scatter(ax, df: pd.DataFrame, spec: SweepSpec, ax_x: str, ax_y: str) -> None:
    """Every variant at its two values, marked by its outcome, with each outcome's count."""
    from jaxquad.reports.sweep_outcome import with_outcomes

    d = with_outcomes(df, spec.report)
    for outcome, style in _OUTCOME_STYLE.items():
        g = d.loc[d["outcome"] == outcome]
        if len(g):
            ax.scatter(g[ax_x], g[ax_y], label=f"{outcome} ({len(g)})", **style)
    ax.legend(fontsize=8)


def ecdf(df: pd.DataFrame, spec: SweepSpec, indices: list[str], path: str) -> None:
    """Empirical CDFs of Monte Carlo indices (non-diverged variants; log x): one curve per
    combination of the static axes' values (controller, sample time), never pooled."""
    fig, axes = plt.subplots(1, len(indices), figsize=(4.2 * len(indices), 3.4), squeeze=False)
    static = [public_key(k) for k in spec.varied_static]
    groups = list(df.groupby(static, sort=False)) if static else [((), df)]
    for ax, col in zip(axes[0], indices):
        tracked = 0
        for key, g in groups:
            v = np.sort(g.loc[~g["diverged"].astype(bool), col].to_numpy(float))
            tracked += len(v)
            if len(v):
                label = ", ".join(f"{a}={x:g}" if isinstance(x, float) else str(x)
                                  for a, x in zip(static, np.atleast_1d(key))) or None  # fmt: skip
                ax.step(v, np.arange(1, len(v) + 1) / len(g), where="post", label=label)
                if v[0] > 0 and v[-1] / v[0] > 100:
                    ax.set_xscale("log")
        if static:
            ax.legend(fontsize=7)
        ax.set_xlabel(index_label(col))
        ax.set_ylabel("share of variants" + (" (diverged never reach 1)" if static else ""))
        ax.grid(alpha=0.3)
        ax.set_title(f"{tracked} tracked, {len(df) - tracked} diverged", fontsize=8)
    fig.suptitle(f"{spec.name}: distribution of indices", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _positions(values: np.ndarray) -> np.ndarray:
    """Where the points of a one-axis plot go: the values, or 0..n-1 for names."""
    return np.arange(len(values)) if values.dtype == object else values


def _x_scale(ax, values: np.ndarray) -> None:
    """Names as tick labels; a log axis for positive values spanning more than 20x."""
    if values.dtype == object:
        ax.set_xticks(np.arange(len(values)), [str(v) for v in values], rotation=20, fontsize=8)
    elif len(values) > 2 and values.min() > 0 and values.max() / values.min() > 20:
        ax.set_xscale("log")


def _controller_text(spec: SweepSpec) -> str:
    """The controller(s) a figure shows, for its title."""
    if "settings.controller" in spec.grid:
        return "controller axis"
    return f"controller {spec.settings.controller}"


def pooled_axes(spec: SweepSpec) -> list[str]:
    """Varied quantities (public keys) a figure over the report axes pools over: every grid
    axis and Monte Carlo field that is not one of the figure's axes."""
    shown = set(spec.report.axes[:2])
    varied = list(spec.grid) + [d.key for d in spec.mc]
    return [public_key(k) for k in varied if k not in shown]


def _pooled_note(spec: SweepSpec, exclude=()) -> str:
    pooled = [a for a in pooled_axes(spec) if a not in exclude]
    return f"pooled over: {', '.join(pooled)}" if pooled else ""


def _line_cells(df: pd.DataFrame, spec: SweepSpec, index: str, axis: str, flag="diverged"):
    """(values (n,), per-cell statistic (n,), share of ``flag`` (n,)) of ``index`` over one
    axis: its grid values, or 12 equal-width bins of a Monte Carlo field."""
    d = df.copy()
    if spec.grid and axis in [public_key(k) for k in spec.grid]:
        d["#"] = d[axis]
    else:
        d["#"] = pd.cut(d[axis], 12).apply(lambda iv: iv.mid).astype(float)
    xs, stat, fail = [], [], []
    for x, g in d.groupby("#", observed=True):
        alive = g.loc[~g["diverged"].astype(bool), index]
        xs.append(x if isinstance(x, str) else float(x))
        stat.append(cell_statistic(alive, spec.report.statistic))
        fail.append(float(g[flag].astype(bool).mean()))
    names = np.asarray(xs, dtype=object if xs and isinstance(xs[0], str) else float)
    return names, np.asarray(stat), np.asarray(fail)


def line_plot(df: pd.DataFrame, spec: SweepSpec, index: str, path: str) -> None:
    """One report axis: the per-cell statistic of ``index`` against the varied value (over
    the non-diverged variants), and the share of variants that diverged on a second axis;
    one line per value of every other static axis (controller, sample time), never pooled."""
    axis = public_key(spec.report.axes[0])
    static = [public_key(k) for k in spec.varied_static if public_key(k) != axis]
    groups = list(df.groupby(static, sort=False)) if static else [((), df)]
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    share = ax.twinx()
    colours = plt.cm.tab10(np.arange(len(groups)) % 10)
    finite = []
    for colour, (key, g) in zip(colours, groups):
        names, stat, fail = _line_cells(g, spec, index, axis)
        xs = _positions(names)
        label = ", ".join(f"{a}={x:g}" if isinstance(x, float) else str(x)
                          for a, x in zip(static, np.atleast_1d(key))) or None  # fmt: skip
        ax.plot(xs, stat, "o-", color=colour if static else "tab:blue", ms=3, label=label)
        share.plot(xs, fail, "x--", color=colour if static else "tab:red", ms=4)
        finite += list(stat[np.isfinite(stat)])
    if finite and min(finite) > 0 and max(finite) / min(finite) > 100:
        ax.set_yscale("log")
    _x_scale(ax, names)
    if static:
        ax.legend(fontsize=7, title="o-: index, x--: share diverged", title_fontsize=7)
    ax.set_xlabel(axis_label(axis, spec.settings.controller))
    ax.set_ylabel(f"{spec.report.statistic} of {index_label(index)}", color="tab:blue")
    share.set_ylim(-0.02, 1.02)
    share.set_ylabel("share diverged", color="tab:red")
    ax.grid(alpha=0.3)
    note = _pooled_note(spec, exclude=static)
    ax.set_title(
        f"{spec.name}: {index} ({_controller_text(spec)})" + (f"\n{note}" if note else ""),
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _failure_line(df: pd.DataFrame, spec: SweepSpec, path: str) -> None:
    """The share of variants that did not converge, and the share that diverged (one of its
    parts), against the one report axis."""
    from jaxquad.reports.sweep_outcome import with_outcomes

    axis = public_key(spec.report.axes[0])
    d = with_outcomes(df, spec.report)
    d = d.assign(**{"#failed": ~d["converged"].astype(bool)})
    names, _, diverged = _line_cells(d, spec, spec.report.index, axis)
    _, _, failed = _line_cells(d, spec, spec.report.index, axis, flag="#failed")
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(_positions(names), failed, "o-", color="tab:red", label="not converged")
    ax.plot(_positions(names), diverged, "x--", color="0.3", label="of which diverged")
    ax.set_ylim(-0.02, 1.02)
    _x_scale(ax, names)
    ax.set_xlabel(axis_label(axis, spec.settings.controller))
    ax.set_ylabel("share of variants")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    note = _pooled_note(spec)
    ax.set_title(
        f"{spec.name}: share NOT converged (every outcome) and share diverged"
        + (f"\n{note}" if note else ""),
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
