"""The project describes itself: --version, help that shows each default once, keys that fit
a 100-column terminal in their shortest form, and the spec's settings axes."""

import re

import pytest

from jaxquad.cli import build_parser, main


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert re.fullmatch(r"jaxquad \d+\.\d+\.\d+\S*\n", capsys.readouterr().out)


def test_keys_fit_100_columns_and_print_numbers_shortest(capsys):
    assert main(["keys"]) == 0
    out = capsys.readouterr().out
    assert max(map(len, out.splitlines())) <= 100
    row = next(line for line in out.splitlines() if line.startswith("plant.m "))
    assert row.split()[:3] == ["plant.m", "0.5", "kg"]
    assert "5.000000e-01" not in out


def test_keys_settings_lists_the_static_axes(capsys):
    assert main(["keys", "settings"]) == 0
    out = capsys.readouterr().out
    assert "settings.controller" in out and "settings.dt_ctrl" in out and "st-adaptive" in out


@pytest.mark.parametrize(
    "command", ["simulate", "sweep", "tune", "compare", "falsify", "plan", "keys", "report"]
)
def test_each_help_shows_a_default_once(command):
    sub = build_parser()._subparsers._group_actions[0].choices[command]
    text = " ".join(sub.format_help().split())
    for action in sub._actions:
        if action.help and action.option_strings:
            start = text.index(action.help.split()[0])
            said = text[start : start + len(action.help) + 40]
            assert said.count("default") <= 1, (command, action.option_strings, said)
