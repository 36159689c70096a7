"""Markdown tables of the reports: numbers formatted once for every summary."""

from __future__ import annotations

import numpy as np
import pandas as pd


def _fmt(x) -> str:
    """A table cell: booleans and integers as they are, other numbers to 4 significant
    digits, anything else as ``str``."""
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    try:
        return f"{float(x):.4g}"
    except (TypeError, ValueError):
        return str(x)


def md_table(df: pd.DataFrame) -> str:
    """``df`` as a Markdown table (every column, every row)."""
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
    return "\n".join(lines)
