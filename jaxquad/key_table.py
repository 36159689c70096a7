"""A table of settable keys (rows of key, default, unit, allowed, meaning) as text or CSV,
in plain Python: ``jaxquad keys`` prints the committed catalogue with it, without the engine
(:mod:`jaxquad.cli.catalogue`), and :func:`jaxquad.physics.keys.format_keys` the live
table."""

from __future__ import annotations

import csv
import io
import textwrap

#: The columns of a key table, in print order.
COLUMNS = ("key", "default", "unit", "allowed", "meaning")
#: Columns of a terminal ``jaxquad keys`` fits in.
WIDTH = 100


def format_rows(rows: list[dict], width: int = WIDTH) -> str:
    """Key rows as text that fits ``width`` columns: per key one line of key, default
    (shortest form: 0.5, inf), unit and allowed range, then its meaning indented and
    wrapped."""

    def shown(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        return f"{v:g}" if isinstance(v, float) else str(v)

    keys = [str(r["key"]) for r in rows]
    defaults = [shown(r["default"]) for r in rows]
    kw = max(map(len, keys + ["key"]))
    dw = max(map(len, defaults + ["default"]))
    uw = max(map(len, [*(str(r["unit"]) for r in rows), "unit"]))
    head = f"{'key':<{kw}}  {'default':>{dw}}  {'unit':<{uw}}  allowed"
    lines = [head[:width], "-" * min(len(head) + 12, width)]
    for key, default, row in zip(keys, defaults, rows):
        line = f"{key:<{kw}}  {default:>{dw}}  {row['unit']:<{uw}}  {row['allowed']}"
        lines += textwrap.wrap(
            line, width, subsequent_indent=" " * (kw + 2), break_on_hyphens=False
        )
        lines += textwrap.wrap(
            str(row["meaning"]), width, initial_indent="    ", subsequent_indent="    "
        )
    return "\n".join(lines)


def csv_rows(rows: list[dict]) -> str:
    """Key rows as CSV with a header line (the layout of pandas' ``to_csv(index=False)``)."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return out.getvalue()
