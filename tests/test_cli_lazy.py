"""``jaxquad --help``, ``--version``, ``plan``, ``keys`` and ``vehicles`` answer without importing JAX or matplotlib
(checked on the import graph in a subprocess, not by a timing), and the help ``--help``
lists is each sub-command's own."""

import argparse
import importlib
import subprocess
import sys

import pytest

from jaxquad.cli import COMMANDS, HELP


@pytest.mark.parametrize(
    "args",
    [
        ["--version"],
        ["--help"],
        ["plan", "--risk", "0.01"],
        ["plan", "--help"],
        ["keys"],
        ["keys", "aero", "--vehicle", "hummingbird"],
        ["vehicles", "--json"],
    ],
)
def test_help_version_and_plan_import_neither_jax_nor_matplotlib(args):
    code = (
        "import sys\nfrom jaxquad.cli import main\n"
        f"try:\n    main({args!r})\nexcept SystemExit:\n    pass\n"
        "heavy = sorted(m for m in ('jax', 'matplotlib', 'pandas') if m in sys.modules)\n"
        "print('HEAVY', heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "HEAVY []" in out.stdout, out.stdout


def test_the_listed_help_is_each_sub_commands_own():
    for name, module in COMMANDS.items():
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(f"jaxquad.cli.{module}").add_parser(sub)
        assert sub._choices_actions[0].help == HELP[name], name
    assert list(HELP) == list(COMMANDS)
