"""``jaxquad vehicles [--json]``: the vehicle presets (:mod:`jaxquad.physics.presets`) with
their mass, arm, rotor limits and source; ``--json`` also every plant, model, aerodynamic
and gain leaf."""

from __future__ import annotations

import json
import math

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


def _number(v: float):
    """A JSON number, or the string ``"inf"`` (``-inf``) for an infinite one."""
    v = float(v)
    return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")


def describe(name: str) -> dict:
    """One preset as the object ``--json`` prints (see the flag's help)."""
    import dataclasses

    from jaxquad.physics.frame import frame_name
    from jaxquad.physics.param_base import public_name
    from jaxquad.physics.presets import VEHICLES, vehicle_params
    from jaxquad.physics.state import CHANNELS

    v = VEHICLES[name]
    p = vehicle_params(name)
    gains = {
        ch: {
            public_name(k): _number(x) for k, x in dataclasses.asdict(getattr(p.gains, ch)).items()
        }
        for ch in CHANNELS
    }
    return {
        "name": v.name,
        "title": v.title,
        "source": v.source,
        "frame": frame_name(p.plant.frame),
        "arm": v.arm,
        "hover_w": hover_speed(p.plant),
        "notes": list(v.notes),
        "plant": {k: _number(x) for k, x in dataclasses.asdict(p.plant).items()},
        "model": {k: _number(x) for k, x in dataclasses.asdict(p.model).items()},
        "aero": {k: _number(x) for k, x in dataclasses.asdict(p.aero).items()},
        "gains": gains,
    }


def hover_speed(plant) -> float:
    """Each rotor's speed in hover, sqrt(m g / (4 b)) [rad/s]."""
    return math.sqrt(float(plant.m) * float(plant.g) / (4.0 * float(plant.b)))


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
