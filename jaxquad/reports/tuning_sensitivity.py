"""The tuning report's account of what the plants do not pin down: the summary's lines
naming every tuned gain at its box's edge and every flat one (:func:`sensitivity_lines`)
and ``sensitivity.png`` (:func:`sensitivity_figure`), one panel per tuned gain, both read
from the comparison's scans (:class:`~jaxquad.tuning.sensitivity.Scan`, as data in
:attr:`~jaxquad.tuning.heldout.Comparison.sensitivity`)."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jaxquad.tuning.sensitivity import EDGE, FLAT  # noqa: E402

#: The figure's file in the tuning folder.
FIGURE = "sensitivity.png"


def sensitivity_lines(scan: dict, box: float) -> list[str]:
    """The section on the scans (empty without them): how they were flown, the gains at
    the box's edge (the optimum may lie outside) and the flat gains (these plants do not
    determine them), each with its numbers. ``box``: ``[tune] random_search_box``."""
    if not scan:
        return []
    keys = scan["keys"]
    points = len(scan["grid"][0]) if scan["grid"] else 0
    lines = [
        "## What the plants do not pin down",
        "",
        f"Each tuned gain scanned across its box [g0/{box:g}, g0*{box:g}] around the initial "
        f"gains g0 ({points} points, log-spaced, edges included; the other gains at their "
        f"tuned values), all scans one batched evaluation on the {scan['plants']} held-out "
        f"plants, true law, {scan['statistic']} (tuned point: "
        f"{scan['tuned_objective']:.5g}; [sensitivity.png](sensitivity.png)).",
        "",
    ]
    at = {k: i for i, k in enumerate(keys)}
    if scan["edge"]:
        named = ", ".join(_edge_text(scan, at[k]) for k in scan["edge"])
        lines.append(
            f"* {named}: at the box's edge (within {EDGE:.0%} of the box's width in log "
            "space): the optimum may lie outside: widen `box` (`[tune] random_search_box`, "
            f"here {box:g})."
        )
    else:
        lines.append(
            f"* No tuned gain is within {EDGE:.0%} of its box's edge (log space): the box "
            "holds every optimum found."
        )
    if scan["flat"]:
        named = ", ".join(f"{k} ({_pct(scan['change'][at[k]])})" for k in scan["flat"])
        lines.append(
            f"* {named}: flat: these plants do not determine it (its scan across the box "
            f"moves the objective by less than {FLAT:.0%}; the largest change in brackets)."
        )
    else:
        i = min(range(len(keys)), key=lambda j: scan["change"][j])
        lines.append(
            f"* No tuned gain is flat: every scan moves the objective by at least {FLAT:.0%} "
            f"(the least: {keys[i]}, {_pct(scan['change'][i])})."
        )
    return [*lines, "", f"![sensitivity]({FIGURE})", ""]


def _flat_band(a, tuned: float, values: list) -> None:
    """Shade the band within :data:`FLAT` of the tuned objective and keep it in view, so a
    flat scan looks flat (autoscaling would stretch a 0.1 % wiggle over the panel)."""
    if not math.isfinite(tuned) or tuned <= 0:
        return
    band = (tuned * (1 - FLAT), tuned * (1 + FLAT))
    a.axhspan(*band, color="C2", alpha=0.12, lw=0)
    finite = [v for v in values if math.isfinite(v)] + [tuned]
    low, high = min(min(finite), tuned * (1 - 2 * FLAT)), max(max(finite), tuned * (1 + 2 * FLAT))
    pad = 0.05 * (high - low)
    a.set_ylim(max(low - pad, low / 2) if low > 0 else low - pad, high + pad)


def _edge_text(scan: dict, i: int) -> str:
    g, lo, hi = scan["tuned"][i], scan["lo"][i], scan["hi"][i]
    near_lo = abs(math.log(g / lo)) <= abs(math.log(g / hi))
    side, edge = ("lower", lo) if near_lo else ("upper", hi)
    return f"{scan['keys'][i]} ({g:.4g}, {side} edge {edge:.4g})"


def _pct(x: float) -> str:
    return f"{x:.2%}" if math.isfinite(x) else "inf"


def sensitivity_figure(scan: dict, path: str, title: str = "") -> None:
    """``sensitivity.png``: one panel per tuned gain, the robust objective against the gain
    (log x) across its box, the box's edges (dashed), the tuned point (red) and the band
    within :data:`FLAT` of its objective (shaded) marked; a gain named at the edge or flat
    says so in its panel's title."""
    keys = scan["keys"]
    n = len(keys)
    cols = min(4, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 2.6 * rows), squeeze=False)
    values = [v for row in scan["objective"] for v in row if math.isfinite(v) and v > 0]
    log_y = bool(values) and max(values) > 10 * min(values)
    for i, key in enumerate(keys):
        a = axes[i // cols][i % cols]
        a.plot(scan["grid"][i], scan["objective"][i], ".-", lw=1, color="C0")
        a.plot([scan["tuned"][i]], [scan["tuned_objective"]], "o", color="red", ms=5)
        for edge in (scan["lo"][i], scan["hi"][i]):
            a.axvline(edge, color="grey", ls="--", lw=0.8)
        a.set_xscale("log")
        if log_y:
            a.set_yscale("log")
        _flat_band(a, scan["tuned_objective"], scan["objective"][i])
        tags = [t for t, names in (("edge", scan["edge"]), ("flat", scan["flat"])) if key in names]
        a.set_title(key + (f" ({', '.join(tags)})" if tags else ""), fontsize=8)
        a.tick_params(labelsize=7)
        a.grid(alpha=0.3)
        if i % cols == 0:
            a.set_ylabel(scan["statistic"], fontsize=8)
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].axis("off")
    fig.suptitle(
        (title + ": " if title else "")
        + f"1-D scans at the tuned point (red), box edges dashed, within {FLAT:.0%} shaded, "
        f"{scan['plants']} held-out plants",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
