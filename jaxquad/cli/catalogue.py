"""What ``jaxquad keys`` and ``jaxquad vehicles`` print, read without JAX: the committed
catalogue ``jaxquad/data/catalogue.json``, made from the live parameter tree.

Those commands only print tables; importing the engine to make them costs seconds (JAX,
pandas). So the tables are built once from the code (:func:`build`: every settable key with
its default under each vehicle preset, the spec's settings and static axes, every preset's
``--json`` object) and committed; the commands read the file (:func:`load`) and format it
with :mod:`jaxquad.key_table`, importing neither JAX nor pandas nor matplotlib. ``tests/test_catalogue.py`` builds the
catalogue again and fails when the committed one differs, so it cannot drift from the code;
after a change to a key, a range, a default or a preset, write it anew with::

    python -m jaxquad.cli.catalogue
"""

from __future__ import annotations

import json
import math
import os

#: The committed catalogue, beside the package's other data.
PATH = os.path.join(os.path.dirname(os.path.dirname(__file__)), "data", "catalogue.json")


def load(path: str = PATH) -> dict:
    """The catalogue: ``{"vehicles": [preset objects], "keys": {vehicle: [key rows]},
    "settings": [key rows]}``; a key row maps :data:`jaxquad.key_table.COLUMNS` to values (a default is a
    float, a bool or a string; an infinite one is ``inf``, as JSON's ``Infinity``)."""
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def build() -> dict:
    """The catalogue from the code (imports the engine): what :func:`load` returns."""
    from jaxquad.physics.keys import describe_keys
    from jaxquad.physics.presets import VEHICLES, vehicle_params
    from jaxquad.sim.settings_keys import describe_settings

    def rows(table) -> list[dict]:
        return [
            {c: (v.item() if hasattr(v, "item") else v) for c, v in r.items()}
            for r in table.to_dict("records")
        ]

    return {
        "vehicles": [describe(name) for name in VEHICLES],
        "keys": {name: rows(describe_keys("", vehicle_params(name))) for name in VEHICLES},
        "settings": rows(describe_settings()),
    }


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


def text(catalogue: dict) -> str:
    """The catalogue as the committed file holds it (indented, in the code's order: a
    readable diff, and --json's leaves in the tree's order)."""
    return json.dumps(catalogue, indent=1) + "\n"


def main() -> None:
    """Write the catalogue built from the code to :data:`PATH`."""
    with open(PATH, "w", encoding="utf-8") as fh:
        fh.write(text(build()))
    print(f"wrote {PATH}")


if __name__ == "__main__":
    main()
