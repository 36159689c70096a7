"""``jaxquad stability-table``: regenerate the worst-case contraction table (CSV); it
overwrites only a table this command wrote."""

from __future__ import annotations

import math

from jaxquad.cli.common import check_output_file
from jaxquad.errors import ConfigError

NAME = "stability-table"


def add_parser(sub) -> None:
    """``jaxquad stability-table [--out CSV] [--dt DT]``."""
    c = sub.add_parser(
        NAME,
        help="regenerate the worst-case contraction table (jaxquad/data/worst_case_r.csv)",
    )
    c.add_argument("--out", default=None, help="CSV path (default: the shipped table)")
    c.add_argument("--dt", type=float, default=2e-4, help="integration step of the normalised loop")


def run(args) -> int:
    import os

    from jaxquad.stability.criteria import TABLE_HEADER, TABLE_PATH, write_table

    if not (math.isfinite(args.dt) and 0 < args.dt <= 1e-2):
        raise ConfigError("--dt", f"value {args.dt!r} is out of range; allowed: 0 < dt <= 0.01")
    path = args.out or TABLE_PATH
    check_output_file(path, "--out")
    if os.path.exists(path):  # overwrite only a table this command wrote
        with open(path, errors="replace") as fh:
            if not fh.readline().startswith(TABLE_HEADER):
                raise ConfigError("--out", f"{path} exists and is not a jaxquad table; not touched")
    print(f"wrote {write_table(path, dt=args.dt)}")
    return 0
