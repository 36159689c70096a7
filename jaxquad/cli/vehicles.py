"""``jaxquad vehicles [--json]``: the vehicle presets (:mod:`jaxquad.physics.presets`) with
their mass, arm, rotor limits and source; ``--json`` also every plant, model, aerodynamic
and gain leaf."""

from __future__ import annotations

import json

from jaxquad.cli.catalogue import describe, hover_speed  # noqa: F401  (the preset objects)

NAME = "vehicles"


def add_parser(sub) -> None:
    """``jaxquad vehicles [--json]``."""
    v = sub.add_parser(NAME, help="list the vehicle presets (--vehicle, vehicle = in specs)")
    v.add_argument(
        "--json",
        action="store_true",
        help='print a JSON list, one object per preset: name, title, source, frame ("+" or '
        '"x", the rotor layout flown: plant.frame), arm [m], hover_w [rad/s], notes, and '
        "plant, model, aero (every leaf, SI units; plant.frame 0 = '+', 1 = 'x'), gains (per "
        'channel, every gain); an infinite value (plant.w_max = no limit) is the string "inf"',
    )


def format_table(objects: list[dict]) -> str:
    """The presets as text: name, mass, arm, hover and largest rotor speed, motor time
    constant, frame, then the title and source indented."""
    import textwrap

    head = (
        f"{'name':<12} {'m [kg]':>7} {'arm [m]':>8} {'hover w':>8} "
        f"{'w_max':>7} {'tau [s]':>8}  frame"
    )
    lines = [head, "-" * len(head)]
    for o in objects:
        p = o["plant"]
        w_max = p["w_max"] if isinstance(p["w_max"], str) else f"{p['w_max']:g}"
        lines.append(
            f"{o['name']:<12} {p['m']:>7g} {p['l']:>8g} "
            f"{o['hover_w']:>8.4g} {w_max:>7} {p['tau_motor']:>8g}  {o['frame']}"
        )
        text = f"{o['title']}. Source: {o['source']}"
        lines += textwrap.wrap(text, 96, initial_indent="    ", subsequent_indent="    ")
    lines += [
        "rotor speeds in rad/s; arm: centre to each rotor (plant.l); frame: '+' rotors on",
        "the body axes, 'x' on the diagonals (plant.frame);",
        "every value and how it was derived: docs/vehicles.md; all leaves: --json",
    ]
    return "\n".join(lines)


def run(args) -> int:
    from jaxquad.cli.catalogue import load

    # the committed objects (jaxquad.cli.catalogue: describe() of every preset, kept equal
    # to the code by a test), so that printing them imports no engine
    objects = load()["vehicles"]
    print(json.dumps(objects, allow_nan=False) if args.json else format_table(objects))
    return 0
