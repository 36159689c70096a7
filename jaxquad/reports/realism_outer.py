"""The realism report's sentences on the outer loop, each computed from
:func:`jaxquad.studies.realism_outer.outer_paired`'s rows (the default loop against each
other loop, paired over the plants): which loop flew, and what the default changes against
the PD loop without an integral and against the super-twisting loop."""

from __future__ import annotations

import pandas as pd

from jaxquad.reports.realism_text import airframe
from jaxquad.studies.realism import OUTER_COMPARED, OUTER_CONTROLLER, outer_label
from jaxquad.studies.realism_paired import as_paired

#: What a verdict of the default loop against another says, per comparison.
_WORDS = {"better": "lower", "worse": "higher", "not distinguishable": "not distinguishable"}
_NAMES = {
    "share": "the share not converged over the grid",
    "offset": "the final |x error| in a steady mean wind (each plant's mean over the mean "
    "winds flown without turbulence, the median over plants; a wind beyond the tilt limit "
    "drifts the vehicle off whatever the loop)",
    "peak": "the peak deviation after the gust in still air (median)",
    "chattering": "the pitch input's chattering in still air (median)",
}


def _fmt(v: float, comparison: str) -> str:
    if comparison == "share":
        return f"{v:.1%}"
    return f"{v:.3g} N m/s" if comparison == "chattering" else f"{v:.3g} m"


def _item(r) -> str:
    c = r["comparison"]
    word = _WORDS.get(r["verdict"], "not distinguishable")
    return (
        f"{_NAMES[c]} {word} ({_fmt(r['value'], c)} against {_fmt(r['against value'], c)}; "
        f"{as_paired(r).text()})"
    )


def outer_lines(table: pd.DataFrame, default: str) -> list[str]:
    """Per airframe and position reference, the default outer loop ``default`` against each
    loop the study flew (``table``: :func:`~jaxquad.studies.realism_outer.outer_paired`)."""
    lines = [
        f"Every position flight above flew the default outer loop, `{default}`; "
        f"{OUTER_CONTROLLER} also flew with "
        + " and ".join(f"`{loop}` (`{outer_label(loop)}`)" for loop in OUTER_COMPARED)
        + f" on the same plants. The default against each (`outer.csv`: ratio {default} / "
        "other, its 95 % bootstrap interval over the plants and verdict; lower is better):",
        "",
    ]
    if not len(table):
        return lines + ["* (no configuration flew another outer loop)"]
    for (vehicle, aero, ref, loop), rows in table.groupby(
        ["vehicle", "aero", "reference", "against"], sort=False
    ):
        items = "; ".join(_item(r) for _, r in rows.iterrows())
        lines.append(f"* {airframe(vehicle, aero)}, {ref}, {default} against {loop}: {items}.")
    return lines
