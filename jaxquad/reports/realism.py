"""The report of ``jaxquad report realism`` (the runner: :mod:`jaxquad.runs.realism`): the
failure boundary, fault and payload figures and tables, and the README, drawn from the
studies' data (:mod:`jaxquad.studies.realism`)."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from jaxquad.reports.markdown import md_table  # noqa: E402
from jaxquad.studies import realism  # noqa: E402


def _boundary_figure(boundary, path: str) -> None:
    """The boundary as an annotated grid: configurations x turbulence intensity, each cell
    the first latency at which half of the plants do not converge ("none": not within the grid)."""
    col = "first sensor.latency not converged"
    grid = boundary.pivot(index="configuration", columns="wind.turbulence.w20", values=col)
    grid = grid.loc[list(dict.fromkeys(boundary["configuration"]))]
    values = grid.to_numpy(float)
    fig, ax = plt.subplots(figsize=(8, 0.45 * len(grid) + 1.6))
    top = np.nanmax(values) if np.isfinite(values).any() else 1.0
    image = ax.imshow(np.where(np.isnan(values), top, values), cmap="RdYlGn", vmin=0, vmax=top)
    for (i, j), v in np.ndenumerate(values):
        ax.text(j, i, "none" if np.isnan(v) else f"{v:g}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(grid.shape[1]), [f"{w:g}" for w in grid.columns])
    ax.set_yticks(range(grid.shape[0]), list(grid.index), fontsize=8)
    ax.set_xlabel("turbulence: wind speed at 20 ft, w20 [m/s]")
    ax.set_title(
        "failure boundary: first sensor latency [control samples] with half the plants not converged",
        fontsize=9,
    )
    fig.colorbar(image, ax=ax, shrink=0.8, label="latency [samples]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _trajectory_figure(
    trajs, keys, channel: str, title: str, path: str, t_mark: float, ends=None
) -> None:
    """Error and input of ``channel`` for the runs ``keys``; ``ends``: key -> the time a run
    failed (its state is frozen from then on, so it is drawn only up to it)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for key in keys:
        tr = trajs[key]
        t = np.asarray(tr.t)
        end = (ends or {}).get(key, np.nan)
        shown = t <= end if np.isfinite(end) else np.ones_like(t, bool)
        e = np.asarray(getattr(tr.r, channel)) - np.asarray(getattr(tr.s, channel))
        axes[0].plot(t[shown], e[shown], lw=0.8, label=f"{key[0]}, {key[1]:+g}")
        axes[1].plot(t[shown], np.asarray(getattr(tr.u, channel))[shown], lw=0.6)
    for ax in axes:
        ax.axvline(t_mark, color="k", lw=0.5, ls=":")
    axes[0].set_ylabel(f"{channel} error")
    axes[1].set_ylabel(f"input of {channel}")
    axes[1].set_xlabel("t [s]")
    axes[0].set_title(title, fontsize=9)
    axes[0].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


#: The top-level files of the report (besides one sweep folder per configuration).
REALISM_FILES = (
    "boundary.csv",
    "boundary.png",
    "faults.csv",
    "faults.png",
    "payload.csv",
    "payload.png",
    "README.md",
)


def write_files(stage, tables, boundary, overall, faults, fault_trajs, payload, payload_trajs):
    """The report's top-level files into ``stage``."""
    boundary.to_csv(os.path.join(stage, "boundary.csv"), index=False)
    _boundary_figure(boundary, os.path.join(stage, "boundary.png"))
    faults.to_csv(os.path.join(stage, "faults.csv"), index=False)
    keys = [(c, fr) for c in ("st-equivalent", "pid") for fr in (1.0, 0.7, 0.0)]
    ends = {(r.controller, r.fraction): r["t_diverged [s]"] for _, r in faults.iterrows()}
    _trajectory_figure(
        fault_trajs,
        keys,
        "theta",
        "rotor 1 to a fraction of its thrust at t = 2 s (drawn up to the failure)",
        os.path.join(stage, "faults.png"),
        2.0,
        ends,
    )
    payload.to_csv(os.path.join(stage, "payload.csv"), index=False)
    _trajectory_figure(
        payload_trajs,
        list(payload_trajs),
        "z",
        "payload of +-0.2 kg at t = 3 s in hover (model: nominal 0.5 kg)",
        os.path.join(stage, "payload.png"),
        3.0,
    )
    with open(os.path.join(stage, "README.md"), "w") as fh:
        fh.write(_readme(tables, boundary, overall, faults, payload))


X, Y = "wind.turbulence.w20", "sensor.latency"


def _plants_per_cell(tables) -> str:
    """How many plants each cell holds (read from the tables)."""
    sizes = sorted({int(n) for df in tables.values() for n in df.groupby([X, Y]).size()})
    return " to ".join(str(n) for n in sizes[:: max(len(sizes) - 1, 1)]) + " plants per cell"


def boundary_lines(boundary: pd.DataFrame) -> list[str]:
    """Does turbulence move the failure boundary, or does latency alone set it? Per
    configuration, the boundary (first latency losing half the plants) in the calmest air
    against every other intensity, from the boundary table; a configuration that never
    loses half its plants is said so."""
    col = f"first {Y} not converged"
    lines, moved, fixed, never = [], [], [], []
    for label, g in boundary.groupby("configuration", sort=False):
        g = g.sort_values(X)
        b = g[col].to_numpy(float)
        if np.isnan(b).all():
            never.append(label)
            continue
        calm = b[0]
        changed = ~((b == calm) | (np.isnan(b) & np.isnan(calm)))
        if changed.any():
            finite = b[np.isfinite(b)]
            moved.append(
                f"{label} ({_samples(calm)} in the calmest air, w20 = {g[X].iloc[0]:g} m/s; "
                f"{_samples(finite.min())} to {_samples(finite.max())} over the intensities)"
            )
        else:
            fixed.append(f"{label} ({_samples(calm)} at every intensity)")
    n = boundary["configuration"].nunique()
    if fixed:
        lines.append(
            f"* latency alone sets the boundary (turbulence does not move it) for {len(fixed)} "
            f"of {n} configurations: " + "; ".join(fixed)
        )
    if moved:
        lines.append(
            f"* turbulence moves the boundary for {len(moved)} of {n} configurations: "
            + "; ".join(moved)
        )
    if never:
        lines.append(
            f"* no cell loses half its plants for {len(never)} of {n}: " + ", ".join(never)
        )
    return lines


def _samples(v: float) -> str:
    return "none within the grid" if not np.isfinite(v) else f"{v:g} samples"


def turbulence_lines(tables: dict) -> list[str]:
    """Where turbulence shows: median z.ITAE and phi.ITAE of the flown plants at the
    smallest latency, in the roughest over the calmest air, per configuration."""
    parts = []
    for label, df in tables.items():
        first = df[(df[Y] == df[Y].min()) & ~df["diverged"].astype(bool)]
        calm, rough = first[first[X] == first[X].min()], first[first[X] == first[X].max()]
        if not len(calm) or not len(rough):
            parts.append(f"{label}: no flown plant in the calmest or roughest cell")
            continue
        ratios = [
            float(rough[f"{ch}.ITAE"].median() / calm[f"{ch}.ITAE"].median()) for ch in ("z", "phi")
        ]
        parts.append(f"{label} z {ratios[0]:.3g}x, phi {ratios[1]:.3g}x")
    if not tables:
        return []
    any_df = next(iter(tables.values()))
    return [
        f"Turbulence at the smallest latency: median ITAE of the flown plants at w20 = "
        f"{any_df[X].max():g} over w20 = {any_df[X].min():g} m/s: " + "; ".join(parts) + "."
    ]


def _readme(tables, boundary, overall, faults, payload) -> str:
    pivot = boundary.pivot(
        index="wind.turbulence.w20",
        columns="configuration",
        values="first sensor.latency not converged",
    )[list(tables)]
    tol = next(iter(tables.values()))["tolerance"].iloc[0]
    folders = ", ".join(f"`{df['folder'].iloc[0]}/`" for df in tables.values())
    lines = [
        "# Flight realism: wind x sensor delay, rotor faults, payload",
        "",
        "Regenerate with `jaxquad report realism` (about 10 minutes on 2 CPU cores).",
        "",
        "## Wind x sensor delay (`sweeps/wind_delay.toml`)",
        "",
        "Dryden turbulence (MIL-F-8785C low altitude; w20 on the x axis) and a transport "
        "delay common to every channel (`sensor.latency`, in control samples) on a Monte Carlo "
        f"population per cell ({_plants_per_cell(tables)}). Each configuration is an ordinary "
        f"sweep folder whose summary says exactly what was run: {folders}.",
        "",
        f"A plant does not converge when it diverged or a channel's |final error| is not "
        f"below {tol:g} (the spec's tolerance). Smallest latency at which half of a cell's "
        "plants do not converge (nan: none within the grid):",
        "",
        md_table(pivot.reset_index()),
        "",
        "![boundary](boundary.png)",
        "",
        *boundary_lines(boundary),
        "",
        "Over the whole grid, how the flights ended (shares; unsettled = flew to the end "
        "without converging) and the mean indices of the flown ones:",
        "",
        md_table(overall),
        "",
        *turbulence_lines(tables),
        "",
        "What the model leaves out: the wind acts through translational drag only (no "
        "aerodynamic moments, no rotor drag), so under the attitude reference horizontal wind "
        "and turbulence reach the vehicle only as forces on x and y, which are not tracked, "
        "and the attitude channels feel the vertical gusts only through the altitude loop. "
        "What turbulence does to attitude on a real vehicle this study cannot show.",
        "",
        "## Rotor fault (rotor 1 to a fraction of its thrust at t = 2 s)",
        "",
        "Attitude reference, nominal plant, float64. A channel is out of bounds when its error "
        f"exceeds {realism.OUT_OF_BOUNDS['z']:g} (m or rad); `t out` is when the first one is.",
        "",
        md_table(faults),
        "",
        "![faults](faults.png)",
        "",
        "## Payload step (hover at 1 m, +-0.2 kg at t = 3 s, unknown to the model)",
        "",
        "`change / (dm g)`: the hover thrust's change over the payload's weight (1: the new "
        "hover thrust carries exactly the new mass).",
        "",
        md_table(payload),
        "",
        "![payload](payload.png)",
        "",
    ]
    return "\n".join(lines)
