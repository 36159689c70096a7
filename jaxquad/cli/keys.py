"""``jaxquad keys [PREFIX]``: every settable key (``--set``, specs) with its unit, default,
range and meaning; ``keys settings``: a spec's settings and static axes."""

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


def run(args) -> int:
    from jaxquad.physics.keys import describe_keys, format_keys
    from jaxquad.sim.settings_keys import describe_settings

    if args.prefix == "settings":
        table = describe_settings()
    else:
        table = describe_keys(args.prefix)
    if table.empty:
        raise ConfigError(
            "keys", f"no key starts with {args.prefix!r}; try plant, gains, ref, settings"
        )
    print(table.to_csv(index=False) if args.csv else format_keys(table))
    return 0
