"""``jaxquad keys [PREFIX] [--vehicle NAME]``: every settable key (``--set``, specs) with its
unit, default (the preset's value with ``--vehicle``), range and meaning; ``keys settings``: a
spec's settings and static axes."""

from __future__ import annotations

from jaxquad.errors import ConfigError

NAME = "keys"


def add_parser(sub) -> None:
    """``jaxquad keys [PREFIX] [--csv]``."""
    k = sub.add_parser(NAME, help="list the settable keys (--set, specs) with units and ranges")
    k.add_argument(
        "prefix",
        nargs="?",
        default="",
        help="only keys starting with this; 'settings': a spec's settings and static axes",
    )
    k.add_argument("--csv", action="store_true", help="print CSV instead of a table")
    k.add_argument(
        "--vehicle",
        default="paper",
        metavar="NAME",
        help="show this preset's values as the defaults (jaxquad vehicles lists them)",
    )


def run(args) -> int:
    from jaxquad.cli.catalogue import load
    from jaxquad.key_table import csv_rows, format_rows

    catalogue = load()  # the committed tables: no engine imported (jaxquad.cli.catalogue)
    vehicles = [v["name"] for v in catalogue["vehicles"]]
    if args.vehicle not in vehicles:
        raise ConfigError(
            "--vehicle", f"unknown vehicle {args.vehicle!r}; allowed: {', '.join(vehicles)}"
        )
    if args.prefix == "settings":
        rows = catalogue["settings"]
    else:
        rows = [r for r in catalogue["keys"][args.vehicle] if r["key"].startswith(args.prefix)]
    if not rows:
        raise ConfigError(
            "keys",
            f"no key starts with {_cut(args.prefix)}; try plant, gains, ref, settings",
        )
    print(csv_rows(rows) if args.csv else format_rows(rows))
    return 0


def _cut(text: str) -> str:
    """``repr(text)`` cut to 60 characters: an error stays one short line."""
    shown = repr(text)
    return shown if len(shown) < 60 else shown[:57] + "..."
