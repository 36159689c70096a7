"""A sweep's report: ``summary.md`` beside the figures of :mod:`jaxquad.reports.sweep_figures`
(heatmaps, a failure map, ECDFs) and the statistics of :mod:`jaxquad.reports.sweep_stats`
(Wilson intervals, per-cell tables, Sobol indices).

Everything here reads the results table only (``results.parquet``), so it can be rerun on a
finished sweep's table, e.g. from a notebook:
``write_report(load_spec(FILE), pd.read_parquet(OUT + "/results.parquet"), OUT)``.
"""

from __future__ import annotations

import os

import pandas as pd

from jaxquad.physics.presets import vehicle_lines
from jaxquad.reports.markdown import md_table
from jaxquad.reports.sweep_figures import ecdf, failure_map, heatmap, line_plot, pooled_axes
from jaxquad.reports.sweep_results import outcome_section, stability_lines, variant_lines
from jaxquad.reports.sweep_stats import (
    cell_table,
    first_order_given_data,
    sobol_table,
)
from jaxquad.spec.sweep import SweepSpec
from jaxquad.spec.values import public_key


def heatmap_name(col: str) -> str:
    """File name of the heatmap of index ``col`` (``z.ISE`` -> ``heatmap_z_ISE.png``)."""
    return f"heatmap_{col.replace('.', '_')}.png"


def line_name(col: str) -> str:
    """File name of the one-axis plot of index ``col`` (``z.ISE`` -> ``line_z_ISE.png``)."""
    return f"line_{col.replace('.', '_')}.png"


def index_figure_names(spec: SweepSpec) -> list[str]:
    """The per-index figures: heatmaps over two report axes, line plots over one."""
    name = heatmap_name if len(spec.report.axes) >= 2 else line_name
    return [name(c) for c in spec.report.heatmap_indices]


def report_files(spec: SweepSpec) -> list[str]:
    """Names of every file :func:`write_report` writes into OUT for this spec."""
    names = [
        "summary.md",
        *index_figure_names(spec),
        "failure_map.png",
    ]
    if spec.mc:
        names.append("ecdf.png")
    if spec.grid and spec.mc:
        names.append("cells.csv")
    from jaxquad.reports.replay import replay_names

    return names + replay_names(spec.report.replay, spec.settings.position)


def write_report(
    spec: SweepSpec,
    df: pd.DataFrame,
    out: str,
    elapsed: float | None = None,
    chunk: int | None = None,
    devices: int = 1,
    rss_chunks_mb: float | None = None,
    simulated: bool = True,
    dask: bool = False,
) -> str:
    """Write ``summary.md`` and the figures into ``out``; returns the summary's path.

    Args:
        df: the results table (one row per variant, as ``results.parquet``).
        elapsed: wall time [s] of the chunks this invocation ran (None: not reported).
        chunk, devices: as the run used them (quoted in the summary). dask: ``devices`` is
            the number of Dask workers that returned parts (one device each; a worker
            restarted at a new address counts again), and the summary says so.
        rss_chunks_mb: peak resident memory [MB] while simulating (None: not reported).
        simulated: False when this invocation ran no chunk (a resume of a finished sweep):
            the summary says so instead of quoting a wall time and memory of no simulation.
    """
    index = spec.report.index
    heat = list(spec.report.heatmap_indices)
    lines = _run_lines(spec, len(df), elapsed, chunk, devices, rss_chunks_mb, simulated, dask)
    lines += outcome_section(df, spec)
    lines += variant_lines(df, spec, index)
    if spec.grid and spec.mc:
        cells = cell_table(df, spec, index)
        cells.to_csv(os.path.join(out, "cells.csv"), index=False)
        lines += [
            f"## Per grid cell: outcome and `{index}` over the Monte Carlo plants",
            "",
            "Not converged: the cell's share with its 95 % Wilson interval and the one-sided "
            "99 % Clopper-Pearson bound over the cell's draws; the index over its "
            "non-diverged draws (all cells, every outcome counted, in `cells.csv`).",
            "",
            md_table(_cells_shown(cells, spec).head(40)),
            "",
        ]
    lines += stability_lines(df)
    figures = _write_figures(df, spec, heat, out)
    lines += _sensitivity_lines(df, spec, heat)
    from jaxquad.reports.replay import write_replays

    lines += write_replays(df, spec, out)
    lines += ["## Figures", "", _figure_axes_line(spec), ""]
    lines += [f"![{f}]({f})" for f in figures] + [""]
    path = os.path.join(out, "summary.md")
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
    return path


def _cells_shown(cells: pd.DataFrame, spec: SweepSpec) -> pd.DataFrame:
    """The per-cell table as the summary shows it: grid values, n, not converged with its
    interval and bound, and the index statistics."""
    axes = [public_key(k) for k in spec.grid]
    shown = cells[[*axes, "n", "not_converged"]].copy()
    shown["share"] = cells["share_not_converged"].map(lambda v: f"{v:.1%}")
    shown["95 % interval"] = [
        f"[{lo:.1%}, {hi:.1%}]" for lo, hi in zip(cells["ci95_lo"], cells["ci95_hi"])
    ]
    shown["99 % bound"] = cells["bound99"].map(lambda v: f"{v:.3g}")
    return pd.concat([shown, cells[["mean", "p95", "worst"]]], axis=1)


# a Dask run's device count: workers that left or restarted mid-run count, idle ones do not
_DASK_DEVICES = " (Dask workers that returned parts, one device each)"


def _devices_text(devices: int, dask: bool) -> str:
    """``devices N``; on Dask the workers that returned parts in this run (none when every
    part was reused from an earlier run)."""
    if not dask:
        return f"devices {devices}"
    if devices == 0:
        return "devices: none in this run (Dask: every part was reused)"
    return f"devices {devices}{_DASK_DEVICES}"


def _run_lines(
    spec: SweepSpec,
    n: int,
    elapsed: float | None,
    chunk: int | None,
    devices: int,
    rss_chunks_mb: float | None,
    simulated: bool = True,
    dask: bool = False,
) -> list[str]:
    """The title and "What was run": spec, settings, variants, resources, varied values."""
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
        *vehicle_lines(spec.vehicle),
        f"* {_static_text(spec, 'settings.controller', f'controller `{s.controller}`')}, "
        f"reference `{s.reference}`, "
        + (
            f"{_static_text(spec, 'settings.outer', f'outer loop `{s.outer}`')}, "
            if s.position
            else ""
        )
        + f"T = {s.T:g} s, dt = {s.dt:g} s, "
        f"{_static_text(spec, 'settings.dt_ctrl', f'dt_ctrl = {s.dt_ctrl:g} s')}, "
        f"aero moment `{s.aero_moment}`, {'float64' if s.x64 else 'float32'}",
        f"* {n} variants"
        + (
            f" = {spec.n_cells} grid cells x {n // spec.n_cells} Monte Carlo plants"
            if spec.grid and spec.mc
            else ""
        ),
        f"* chunk {chunk}, {_devices_text(devices, dask)}, seed {spec.seed}",
        *_parts_line(s),
    ]
    if elapsed is not None and not simulated:
        lines.append(
            "* nothing simulated by this invocation: every part was already written and "
            "verifies (a resume); the table was merged from them again"
        )
    elif elapsed is not None:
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
    lines += _varied_lines(spec)
    lines += _provenance_lines(spec)
    return lines


def _parts_line(settings) -> list[str]:
    """The optional parts of the loop the run flew with (the resolved settings: those the
    study's keys switch on), with the delay line's length; none for the plain loop."""
    from jaxquad.sim.features import FEATURES

    on = [name for name in FEATURES if getattr(settings, name)]
    if not on:
        return []
    buffer = f" (delay line {settings.latency_buffer} samples)" if settings.latency_buffer else ""
    return [f"* parts of the loop on: {', '.join(on)}{buffer}"]


def _varied_lines(spec: SweepSpec) -> list[str]:
    """What was varied and fixed: each grid axis, Monte Carlo field and fixed key, and the
    inert keys run anyway."""
    lines = []
    for k, v in spec.grid.items():
        if v.dtype == object:  # names (settings.controller)
            lines.append(f"* grid `{public_key(k)}`: {', '.join(f'`{x}`' for x in v)}")
        else:
            lines.append(f"* grid `{public_key(k)}`: {len(v)} values in [{v.min():g}, {v.max():g}]")
    for d in spec.mc:
        lines.append(
            f"* Monte Carlo `{public_key(d.key)}`: {d.dist}({', '.join(f'{k}={v:g}' for k, v in d.args.items())})"
            f"{' x nominal' if d.relative else ''}, sampler `{spec.sampler}`"
        )
    for k, v in spec.fixed.items():
        lines.append(f"* fixed `{public_key(k)}` = {v:g}")
    inert = spec.inert_keys() if spec.allow_inert else ()
    if inert:
        lines.append(
            "* **inert keys run anyway** (`allow_inert = true`; no recorded output depends on "
            "them): " + ", ".join(f"`{public_key(k)}`" for k in inert)
        )
    return lines


def _static_text(spec: SweepSpec, axis: str, single: str) -> str:
    """``single`` (the setting of every row), or every value of the static grid ``axis``."""
    if axis not in spec.grid:
        return single
    name = axis.split(".", 1)[1]
    values = spec.grid[axis]
    shown = (f"`{v}`" for v in values) if values.dtype == object else (f"{v:g} s" for v in values)
    return f"{name} (grid axis) {', '.join(shown)}"


#: The controllers whose default gains are the paper's Table I (lambda, alpha, c).
TABLE_ONE = ("st-paper", "st-equivalent", "st-implicit")


def _provenance_lines(spec: SweepSpec) -> list[str]:
    """Versions, gains file and the base gains of each controller of the study with their
    origin (what a varied gain overrides); a fixed gain read by only some of the controllers
    names them."""
    from jaxquad.control.registry import gain_names
    from jaxquad.store.provenance import gains_of, provenance

    p = provenance(spec)
    controllers = list(spec.grid.get("settings.controller", [spec.settings.controller]))
    values = gains_of(spec.base)
    lines = []
    for name in controllers:
        read = gain_names(name)
        per_channel = {}
        for key, value in values.items():
            _, ch, gain = key.split(".")
            if gain in read:
                per_channel.setdefault(ch, []).append(f"{gain} {value:g}")
        if p["gains_file"]:
            origin = f"`{p['gains_file']}`"
        elif spec.vehicle != "paper":
            origin = f"the `{spec.vehicle}` preset (docs/vehicles.md)"
        elif name in TABLE_ONE:
            origin = "Table I"
        else:
            origin = "jaxquad's defaults (docs/controllers.md)"
        gains = "; ".join(f"{ch}: {', '.join(v)}" for ch, v in per_channel.items())
        fixed = [
            public_key(k)
            for k in spec.fixed
            if k.startswith("gains.") and public_key(k).split(".")[2] in read
        ]
        origin += f", with fixed {', '.join(f'`{k}`' for k in fixed)}" if fixed else ""
        lines.append(f"* base gains of `{name}` from {origin}: {gains}")
    if len(controllers) > 1:
        for key in (k for k in [*spec.fixed, *spec.varied] if k.startswith("gains.")):
            gain = public_key(key).split(".")[2]
            readers = [c for c in controllers if gain in gain_names(c)]
            if len(readers) < len(controllers):
                lines.append(
                    f"* `{public_key(key)}` is read by the rows of {', '.join(readers)} only"
                )
    return lines + [
        f"* jaxquad {p['jaxquad']}, jax {p['jax']}; resolved settings and gains also in "
        "`results.parquet`'s metadata (`pd.read_parquet(...).attrs['jaxquad']`)",
    ]


def _figure_axes_line(spec: SweepSpec) -> str:
    """Which axes the figures show and which varied quantities they pool over."""
    shown = ", ".join(f"`{public_key(a)}`" for a in spec.report.axes[:2])
    pooled = pooled_axes(spec)
    pool = (
        f"; each cell pools the variants of every value of {', '.join(f'`{p}`' for p in pooled)}"
        if pooled
        else ""
    )
    return f"Figures over {shown}{pool}."


def _write_figures(df: pd.DataFrame, spec: SweepSpec, heat: list[str], out: str) -> list[str]:
    """Draw the heatmaps of ``heat``, the failure map and (Monte Carlo) the ECDFs into
    ``out``; returns their file names in order."""
    figures = []
    draw = heatmap if len(spec.report.axes) >= 2 else line_plot
    for col, name in zip(heat, index_figure_names(spec)):
        draw(df, spec, col, os.path.join(out, name))
        figures.append(name)
    failure_map(df, spec, os.path.join(out, "failure_map.png"))
    figures.append("failure_map.png")
    if spec.mc:
        ecdf(df, spec, heat, os.path.join(out, "ecdf.png"))
        figures.append("ecdf.png")
    return figures


def _sensitivity_lines(df: pd.DataFrame, spec: SweepSpec, heat: list[str]) -> list[str]:
    """Sobol indices of the ``heat`` indices: first-order and total from a Saltelli design
    (``sensitivity = true``), first-order from any other Monte Carlo sample; none otherwise."""
    if spec.sensitivity:
        return [
            "## Global sensitivity (Sobol indices, Saltelli design, scipy.stats.sobol_indices)",
            "",
            md_table(sobol_table(df, spec, heat)),
            "",
        ]
    if spec.mc:
        sob = first_order_given_data(df, spec, heat)
        if len(sob):
            return [
                "## Global sensitivity (first-order Sobol indices from the sample)",
                "",
                "Correlation-ratio estimator on 20 equal-count bins (bias ~ 20/n); for total "
                "indices run the study with `sensitivity = true` (Saltelli design).",
                "",
                md_table(sob),
                "",
            ]
    return []
