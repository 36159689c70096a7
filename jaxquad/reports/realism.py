"""The report of ``jaxquad report realism`` (the runner: :mod:`jaxquad.runs.realism`): the
wind study's failure boundary, main effects and gust rejection, the fault and payload
figures and tables, and the README, drawn from the studies' data
(:mod:`jaxquad.studies.realism_tables`, :mod:`jaxquad.studies.realism_faults`); its
sentences: :mod:`jaxquad.reports.realism_text` (gust rejection's:
:mod:`jaxquad.reports.realism_gust`)."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from jaxquad.reports import realism_text as text  # noqa: E402
from jaxquad.reports.markdown import md_table  # noqa: E402
from jaxquad.reports.realism_gust import gust_lines  # noqa: E402
from jaxquad.reports.realism_limits import MODEL_LIMITS  # noqa: E402
from jaxquad.reports.realism_outer import outer_lines  # noqa: E402
from jaxquad.spec.values import read_toml  # noqa: E402
from jaxquad.studies import realism_faults as rf  # noqa: E402
from jaxquad.studies import realism_paired as rp  # noqa: E402
from jaxquad.studies import realism_tables as rt  # noqa: E402
from jaxquad.studies.realism import (  # noqa: E402
    OUTER_COMPARED,
    OUTER_CONTROLLER,
    OUTER_TAG,
    PAPER_AERO,
)
from jaxquad.studies.realism_outer import outer_paired  # noqa: E402
from jaxquad.studies.realism_tables import BOUNDARY, CONFIG, LATENCY, MEAN, W20  # noqa: E402

#: The top-level files of the report (besides one sweep folder per configuration).
REALISM_FILES = (
    "aero.csv",
    "boundary.csv",
    "boundary.png",
    "cells.csv",
    "effects.csv",
    "gust.csv",
    "gust_paired.csv",
    "outer.csv",
    "faults.csv",
    "faults.png",
    "payload.csv",
    "payload.png",
    "ranking.csv",
    "README.md",
)


def _boundary_panel(ax, rows: pd.DataFrame, top: float) -> None:
    """One airframe and reference: controllers x wind conditions, each cell the boundary."""
    rows = rows.assign(
        wind=[f"{m:g}/{w:g}" for m, w in zip(rows[MEAN], rows[W20])],
        cell=[text.boundary_cell(r).replace(" [", "\n[") for _, r in rows.iterrows()],
    )
    grid = rows.pivot(index="controller", columns="wind", values=BOUNDARY)
    order = list(dict.fromkeys(rows["controller"])), list(dict.fromkeys(rows["wind"]))
    grid = grid.loc[order[0], order[1]]
    cells = rows.pivot(index="controller", columns="wind", values="cell").loc[order[0], order[1]]
    values = grid.to_numpy(float)
    ax.imshow(np.where(np.isnan(values), top, values), cmap="RdYlGn", vmin=0, vmax=top)
    for (i, j), label in np.ndenumerate(cells.to_numpy()):
        ax.text(j, i, label, ha="center", va="center", fontsize=5)
    ax.set_xticks(range(grid.shape[1]), list(grid.columns), rotation=90, fontsize=6)
    ax.set_yticks(range(grid.shape[0]), list(grid.index), fontsize=7)


def _boundary_figure(boundary: pd.DataFrame, path: str) -> None:
    """A panel per airframe (rows) and reference (columns): the first latency [control
    samples] at which half the plants do not converge ("none": not within the grid)."""
    frames = list(dict.fromkeys(zip(boundary["vehicle"], boundary["aero"])))
    refs = list(dict.fromkeys(boundary["reference"]))
    fig, axes = plt.subplots(
        len(frames), len(refs), figsize=(5 * len(refs), 2.4 * len(frames)), squeeze=False
    )
    values = boundary[BOUNDARY].to_numpy(float)
    top = np.nanmax(values) if np.isfinite(values).any() else 1.0
    for i, (vehicle, aero) in enumerate(frames):
        for j, ref in enumerate(refs):
            sel = (boundary["vehicle"] == vehicle) & (boundary["aero"] == aero)
            _boundary_panel(axes[i, j], boundary[sel & (boundary["reference"] == ref)], top)
            axes[i, j].set_title(f"{text.airframe(vehicle, aero)}, {ref}", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("mean wind / w20 [m/s]", fontsize=7)
    fig.suptitle(
        "failure boundary: first sensor latency [control samples] with half the plants not "
        "converged (none: not within the grid); [interval]: the latencies whose 95 % Wilson "
        "interval contains 50 % (-: none)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _trajectory_figure(trajs, keys, channel, title, path, t_mark, ends=None) -> None:
    """Error and input of ``channel`` for the runs ``keys`` ((vehicle, controller, value)),
    a column per vehicle; ``ends``: key -> the time a run failed (its state is frozen from
    then on, so it is drawn only up to it)."""
    vehicles = list(dict.fromkeys(k[0] for k in keys))
    fig, axes = plt.subplots(2, len(vehicles), figsize=(6 * len(vehicles), 5.5), squeeze=False)
    for key in keys:
        col = vehicles.index(key[0])
        tr = trajs[key]
        t = np.asarray(tr.t)
        end = (ends or {}).get(key, np.nan)
        shown = t <= end if np.isfinite(end) else np.ones_like(t, bool)
        e = np.asarray(getattr(tr.r, channel)) - np.asarray(getattr(tr.s, channel))
        axes[0, col].plot(t[shown], e[shown], lw=0.8, label=f"{key[1]}, {key[2]:+.3g}")
        axes[1, col].plot(t[shown], np.asarray(getattr(tr.u, channel))[shown], lw=0.6)
        axes[0, col].set_title(f"{key[0]}: {title}", fontsize=8)
    for ax in axes.ravel():
        ax.axvline(t_mark, color="k", lw=0.5, ls=":")
    for col in range(len(vehicles)):
        axes[0, col].set_ylabel(f"{channel} error")
        axes[1, col].set_ylabel(f"input of {channel}")
        axes[1, col].set_xlabel("t [s]")
        axes[0, col].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fault_figures(stage: str, faults: pd.DataFrame, fault_trajs, payload, payload_trajs):
    keys = [k for k in fault_trajs if k[1] in ("st-equivalent", "pid") and k[2] in (1.0, 0.7, 0.0)]
    ends = {
        (r.vehicle, r.controller, r.fraction): r["t_diverged [s]"] for _, r in faults.iterrows()
    }
    _trajectory_figure(
        fault_trajs,
        keys,
        "theta",
        f"rotor {rf.FAULT_ROTOR} to a fraction of its thrust at t = {rf.FAULT_T:g} s "
        "(drawn up to the failure)",
        os.path.join(stage, "faults.png"),
        rf.FAULT_T,
        ends,
    )
    _trajectory_figure(
        payload_trajs,
        list(payload_trajs),
        "z",
        f"payload of {rf.PAYLOAD_SHARE[0]:+.0%} of the mass at t = {rf.PAYLOAD_T:g} s in hover",
        os.path.join(stage, "payload.png"),
        rf.PAYLOAD_T,
    )


def write_files(
    stage, flights, faults, fault_trajs, payload, payload_trajs, spec_path: str
) -> None:
    """The report's top-level files into ``stage`` (``flights``: every wind-study flight,
    as :func:`jaxquad.runs.realism.wind_runs` returns them)."""
    tables = compute_tables(flights)
    for name in ("aero", "boundary", "cells", "effects", "gust", "gust_paired", "outer", "ranking"):
        tables[name].to_csv(os.path.join(stage, f"{name}.csv"), index=False)
    _boundary_figure(tables["boundary"], os.path.join(stage, "boundary.png"))
    faults.to_csv(os.path.join(stage, "faults.csv"), index=False)
    payload.to_csv(os.path.join(stage, "payload.csv"), index=False)
    _fault_figures(stage, faults, fault_trajs, payload, payload_trajs)
    with open(os.path.join(stage, "README.md"), "w") as fh:
        fh.write(_readme(flights, tables, faults, payload, read_toml(spec_path), spec_path))


def compute_tables(flights: pd.DataFrame) -> dict:
    """Every table of the report, from the wind study's flights: boundary, cells, effects
    (paired), ranking, aero (paired), gust, gust_paired (its paired comparisons), outer
    (the outer loops, paired), outcomes, calm."""
    effects = rp.effects_paired(flights)
    return {
        "boundary": rt.failure_boundary(flights),
        "cells": rt.cell_table(flights),
        "effects": effects,
        "ranking": rp.ranking(flights, effects),
        "aero": rp.aero_paired(flights),
        "gust": rt.gust_table(flights),
        "gust_paired": rp.gust_paired(flights),
        "outer": outer_paired(flights),
        "outcomes": rt.outcome_table(flights),
        "calm": rt.calm_cell(flights),
    }


def _labelled(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with its configuration columns replaced by one ``configuration`` column."""
    names = [text.label(r) for _, r in df.iterrows()]
    return df.drop(columns=CONFIG).assign(configuration=names)[
        ["configuration", *[c for c in df.columns if c not in CONFIG]]
    ]


def _boundary_pivot(boundary: pd.DataFrame) -> pd.DataFrame:
    """Configurations x wind conditions ("mean/w20"), each cell the boundary and its
    interval (:func:`jaxquad.reports.realism_text.boundary_cell`)."""
    b = boundary.assign(
        configuration=[text.label(r) for _, r in boundary.iterrows()],
        wind=[f"{m:g}/{w:g}" for m, w in zip(boundary[MEAN], boundary[W20])],
        cell=[text.boundary_cell(r) for _, r in boundary.iterrows()],
    )
    grid = b.pivot(index="configuration", columns="wind", values="cell")
    grid = grid.loc[list(dict.fromkeys(b["configuration"])), list(dict.fromkeys(b["wind"]))]
    return grid.reset_index()


def _effects_pivot(effects: pd.DataFrame) -> pd.DataFrame:
    """Configurations x factors, each cell the main effect (range of the share not converged)."""
    e = effects.assign(configuration=[text.label(r) for _, r in effects.iterrows()])
    grid = e.pivot(index="configuration", columns="factor", values="effect")
    grid = grid.loc[list(dict.fromkeys(e["configuration"])), rt.FACTORS]
    return grid.rename(columns=text.NAMES).reset_index()


def _cell_sizes(cells: pd.DataFrame) -> str:
    """``n = 40 plants in every cell`` (or the range)."""
    lo, hi = int(cells["plants"].min()), int(cells["plants"].max())
    return f"n = {lo} plants in every cell" if lo == hi else f"n = {lo} to {hi} plants a cell"


def _levels(flights: pd.DataFrame, factor: str) -> str:
    return ", ".join(f"{v:g}" for v in sorted(flights[factor].unique()))


def _what_ran(flights: pd.DataFrame, raw: dict, spec_path: str) -> list[str]:
    """The wind study's inputs, read from its flights and its spec."""
    fixed = raw.get("fixed", {})
    per_cell = sorted({int(n) for n in flights.groupby(["folder", *rt.FACTORS]).size()})
    plants = " to ".join(str(n) for n in per_cell[:: max(len(per_cell) - 1, 1)])
    gust = [fixed.get(f"wind.gust.x.{k}", 0.0) for k in ("amp", "start", "duration")]
    folders = ", ".join(f"`{f}/`" for f in dict.fromkeys(flights["folder"]))
    return [
        f"`{spec_path}` flown for {flights['folder'].nunique()} configurations (airframe x "
        f"reference x controller, and {OUTER_CONTROLLER} with the outer loops "
        f"{', '.join(OUTER_COMPARED)}), each an ordinary sweep folder whose summary says exactly "
        f"what was run: {folders}.",
        "",
        f"* mean wind along x `{MEAN}`: {_levels(flights, MEAN)} m/s; Dryden turbulence "
        f"`{W20}`: {_levels(flights, W20)} m/s; sensor latency `{LATENCY}` (every channel): "
        f"{_levels(flights, LATENCY)} control samples of {raw.get('dt', 1e-3):g} s",
        f"* a 1-cosine gust on x of {gust[0]:g} m/s from t = {gust[1]:g} s for {gust[2]:g} s; "
        f"T = {raw.get('T')} s; {plants} "
        f"Monte Carlo plants per cell (mass and inertias, `[montecarlo]` of the spec, sampler "
        f"`{raw.get('montecarlo', {}).get('sampler', 'random')}`), the same plants in every "
        "cell and configuration",
        "* `paper (aero)`: the paper's vehicle with the AscTec Hummingbird's RotorPy "
        "coefficients (the published airframe nearest it in mass, 0.5 kg): "
        + ", ".join(f"`{k}` = {v:g}" for k, v in PAPER_AERO.items())
        + "; `crazyflie (aero)`: the preset with its own (docs/vehicles.md)",
    ]


def _default_outer(flights: pd.DataFrame) -> str:
    """The outer loop the position configurations flew by default (their ``outer`` column
    where the controller label names no other loop)."""
    if "outer" not in flights:  # flights of configurations that wrote no outer loop
        return "none"
    plain = flights[~flights["controller"].str.contains(OUTER_TAG) & (flights["outer"] != "")]
    loops = sorted(set(plain["outer"]))
    return ", ".join(loops) if loops else "none"


def _judged(flights: pd.DataFrame) -> str:
    tol, ptol = flights["tolerance"].iloc[0], flights["position_tolerance"].iloc[0]
    return (
        f"A plant does not converge when it diverged, ended more than {ptol:g} m from its "
        f"reference (lost: the spec's `position_tolerance`), or a channel's |final error| is "
        f"not below {tol:g} (unsettled)."
    )


def _readme(flights, tables, faults, payload, raw: dict, spec_path: str) -> str:
    """The README: what ran, the tables, the computed sentences, the model's limits."""
    lines = [
        "# Flight realism: wind x sensor delay on three airframes, rotor faults, payload",
        "",
        "Regenerate with `jaxquad report realism --out reports/realism` (`--force` over an "
        "older run). Every sentence below is computed from the tables beside it.",
        "",
        f"## Wind x turbulence x sensor delay (`{spec_path}`)",
        "",
        *_what_ran(flights, raw, spec_path),
        "",
        _judged(flights),
        "",
        *text.calm_lines(tables["calm"]),
        "",
        *_boundary_and_effects(tables),
        "### What the aerodynamics change on the paper's vehicle",
        "",
        "The same plants flown with and without the Hummingbird's coefficients: each "
        "comparison paired over them (`aero.csv`: ratio with / without, its 95 % bootstrap "
        "interval and verdict):",
        "",
        *text.aero_lines(tables["boundary"], tables["aero"]),
        "",
        "### Gust rejection (hold, smallest latency)",
        "",
        "Median peak deviation after the gust and median recovery time to the recovery band "
        "of the recovered flights; not recovered: recovery time NaN (`gust.csv`). Per airframe, "
        "the controller with the smallest still-air median peak deviation against the one with "
        "the largest, and the one with the smallest share not recovered over every wind "
        "condition against the one with the largest, each paired over the plants "
        "(`gust_paired.csv`: ratio of the medians, or of the shares, its 95 % bootstrap "
        "interval and verdict):",
        "",
        md_table(_labelled(tables["gust"])),
        "",
        *gust_lines(tables["gust"], tables["gust_paired"]),
        "",
        "### What the outer loop changes",
        "",
        *outer_lines(tables["outer"], _default_outer(flights)),
        "",
        "### How the flights ended",
        "",
        "Shares over each configuration's grid (tilt-limited: flights that reached the tilt "
        "limit):",
        "",
        md_table(_labelled(tables["outcomes"])),
        "",
        "### What the model leaves out",
        "",
        *[f"* {limit}" for limit in MODEL_LIMITS],
        "",
        *_fault_section(faults, payload),
    ]
    return "\n".join(lines)


def _boundary_and_effects(tables: dict) -> list[str]:
    """The README's failure boundary (with its intervals) and what sets it (main effects)."""
    return [
        "### Failure boundary",
        "",
        "Smallest latency [control samples] at which half of a cell's plants do not converge, "
        "per wind condition (mean wind / w20, m/s; none: not within the grid), and in brackets "
        "its interval: the latencies whose cell's 95 % Wilson interval of the share not "
        "converged contains 50 % (-: no cell's does, the grid brackets the boundary). The "
        "shares are over each cell's Monte Carlo draws, independent plants; "
        f"{_cell_sizes(tables['cells'])} (`boundary.csv`; every cell's count and interval: "
        "`cells.csv`):",
        "",
        md_table(_boundary_pivot(tables["boundary"])),
        "",
        "![boundary](boundary.png)",
        "",
        *text.wind_boundary_lines(tables["boundary"]),
        "",
        "### What sets the boundary",
        "",
        "Main effects: the range of the share of plants not converged over each factor's "
        "values, averaged over the other factors (`effects.csv` has the shares' ends and each "
        "effect's paired comparison: the share at the highest end against the lowest, a 95 % "
        "bootstrap interval over the plants, which fly every cell; `ranking.csv`: the largest "
        "effect against the next, paired alike):",
        "",
        md_table(_effects_pivot(tables["effects"])),
        "",
        *text.headline_lines(tables["effects"]),
        *text.factor_lines(tables["effects"], tables["ranking"]),
        "",
    ]


def _fault_section(faults: pd.DataFrame, payload: pd.DataFrame) -> list[str]:
    share = rf.PAYLOAD_SHARE
    return [
        f"## Rotor fault (rotor {rf.FAULT_ROTOR} to a fraction of its thrust at t = "
        f"{rf.FAULT_T:g} s)",
        "",
        "Attitude reference, each vehicle's nominal plant and gains, float64. A channel is out "
        f"of bounds when its error exceeds {rf.OUT_OF_BOUNDS['z']:g} (m or rad); `t out` is "
        "when the first one is.",
        "",
        *text.fault_lines(faults),
        "",
        md_table(faults),
        "",
        "![faults](faults.png)",
        "",
        f"## Payload step (hover at 1 m, {', '.join(f'{s:+.0%}' for s in share)} of the "
        f"vehicle's mass at {rf.PAYLOAD_ARM:g} of its arm below the centre, t = "
        f"{rf.PAYLOAD_T:g} s, unknown to the model)",
        "",
        "`change / (dm g)`: the hover thrust's change over the payload's weight (1: the new "
        "hover thrust carries exactly the new mass).",
        "",
        *text.payload_lines(payload),
        "",
        md_table(payload),
        "",
        "![payload](payload.png)",
        "",
    ]
