"""``--gains FILE`` of ``jaxquad simulate``: a gains file read over a vehicle's parameters,
with a warning when it was tuned for another controller or vehicle."""

from __future__ import annotations

import sys


def load_gains_file(path: str, controller: str | None = None, base=None, vehicle=None):
    """Read a gains TOML file into :class:`~jaxquad.physics.params.Params` (its channel gains
    and its ``[outer]`` gains over ``base``, default :class:`Params`); warn on stderr when
    its ``[tuned_for]`` controller is not ``controller`` (gains of one law mean little under
    another; files written before the controller family say ``law = "equivalent"``) or its
    vehicle (``paper`` when it names none) is not ``vehicle``."""
    from jaxquad.control.registry import LAW_ALIASES, check_gain_keys
    from jaxquad.physics.param_keys import with_gains_table
    from jaxquad.physics.params import Params
    from jaxquad.spec.values import read_toml

    table = read_toml(path)
    tuned_for = table.get("tuned_for")
    if isinstance(tuned_for, dict):
        tuned = tuned_for.get("controller", tuned_for.get("law"))
        for what, was, now in (
            ("controller", LAW_ALIASES.get(tuned, tuned), controller),
            ("vehicle", tuned_for.get("vehicle", "paper"), vehicle),
        ):
            if None not in (was, now) and was != now:
                print(
                    f"jaxquad: warning: {path} was tuned for the {was!r} {what}; running {now!r}",
                    file=sys.stderr,
                )
    params = with_gains_table(table, Params() if base is None else base)
    if controller is not None:
        entries = table.get("gains", table)
        check_gain_keys(
            [
                f"gains.{ch}.{name}"
                for ch, names in entries.items()
                if ch not in ("tuned_for", "outer") and isinstance(names, dict)
                for name in names
            ],
            controller,
        )
    return params
