"""``jaxquad keys`` and ``jaxquad vehicles`` print the committed catalogue without the engine:
the catalogue equals the one built from the code, the commands print what the live tables
print (that they import neither JAX, pandas nor matplotlib: tests/test_cli_lazy.py)."""

import contextlib
import io
import json

import pytest

from jaxquad.cli import main
from jaxquad.cli.catalogue import PATH, build, text
from jaxquad.cli.vehicles import describe
from jaxquad.physics.keys import describe_keys, format_keys
from jaxquad.physics.presets import VEHICLES, vehicle_params
from jaxquad.sim.settings_keys import describe_settings


def _printed(args) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(args) == 0
    return out.getvalue()


def test_the_committed_catalogue_is_the_one_the_code_builds():
    with open(PATH, encoding="utf-8") as fh:
        committed = fh.read()
    assert committed == text(build()), (
        "jaxquad/data/catalogue.json is out of date: python -m jaxquad.cli.catalogue"
    )


@pytest.mark.parametrize("vehicle", list(VEHICLES))
@pytest.mark.parametrize("prefix", ["", "plant", "aero", "gains.z"])
def test_keys_print_the_live_table(vehicle, prefix):
    live = describe_keys(prefix, vehicle_params(vehicle))
    args = ["keys", prefix, "--vehicle", vehicle] if prefix else ["keys", "--vehicle", vehicle]
    assert _printed(args) == format_keys(live) + "\n"
    assert _printed([*args, "--csv"]) == live.to_csv(index=False) + "\n"


def test_keys_settings_and_vehicles_print_the_live_objects():
    table = describe_settings()
    assert _printed(["keys", "settings"]) == format_keys(table) + "\n"
    assert _printed(["keys", "settings", "--csv"]) == table.to_csv(index=False) + "\n"
    printed = json.loads(_printed(["vehicles", "--json"]))
    assert printed == [describe(name) for name in VEHICLES]
