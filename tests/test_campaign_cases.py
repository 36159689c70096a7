"""The fault-injection campaign's cases, each refused before any compute with one line that
names the flag or section it is about (and the path), or handled as data."""

import os
import shlex
import subprocess

import pytest

from jaxquad.cli import main
from jaxquad.store.manifest import PYTHON, blocked_error


def _one_line_error(capsys, args, *needles):
    assert main(args) == 2
    err = capsys.readouterr()
    lines = err.err.strip().splitlines()
    assert err.out == "" and len(lines) == 1, err.err
    for needle in needles:
        assert needle in lines[0]
    return lines[0]


def test_a_plot_in_a_format_that_cannot_be_written_is_refused_before_flying(capsys, tmp_path):
    _one_line_error(capsys, ["simulate", "--plot", str(tmp_path / "p.xyz")], "--plot", "'xyz'")
    assert not os.listdir(tmp_path)


def test_a_coordinator_that_is_not_host_port_is_refused(capsys):
    _one_line_error(capsys, ["sweep", "sweeps/quick.toml", "--coordinator", "garbage"], "HOST:PORT")
    _one_line_error(
        capsys,
        [
            "sweep",
            "sweeps/quick.toml",
            "--coordinator",
            "h:1",
            "--num-processes",
            "2",
            "--process-id",
            "2",
        ],  # fmt: skip
        "--process-id",
    )


def test_an_empty_name_is_refused_not_replaced_by_the_file_stem(capsys, tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text('name = ""\nT = 0.1\n[grid]\n"plant.m" = [0.5]\n')
    _one_line_error(capsys, ["sweep", str(spec), "--out", str(tmp_path / "o")], "name", "''")


def test_a_long_prefix_is_not_echoed_in_full(capsys):
    line = _one_line_error(capsys, ["keys", "x" * 100_000], "keys")
    assert len(line) < 200


def test_a_falsify_box_with_low_above_high_is_blamed_on_the_box(capsys, tmp_path):
    spec = tmp_path / "fb.toml"
    spec.write_text(
        'name = "fb"\nT = 0.3\n[falsify]\nbudget = 16\nscreen = 8\nstarts = 2\n'
        '[objective]\nz = { ITAE = 1.0 }\n[box]\n"plant.m" = { low = 0.7, high = 0.5 }\n'
    )
    line = _one_line_error(capsys, ["falsify", str(spec), "--out", str(tmp_path / "o")], "[box]")
    assert "montecarlo" not in line


def test_a_realism_spec_without_its_axes_is_refused_before_flying(capsys, tmp_path, monkeypatch):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    text = open(os.path.join(root, "sweeps", "realism_wind.toml")).read()
    os.makedirs(tmp_path / "sweeps")
    kept = [line for line in text.splitlines() if not line.startswith('"wind.turbulence.w20" =')]
    (tmp_path / "sweeps" / "realism_wind.toml").write_text("\n".join(kept) + "\n")
    monkeypatch.chdir(tmp_path)
    _one_line_error(capsys, ["report", "realism"], "[grid]", "missing: wind.turbulence.w20")


def test_files_in_the_way_are_listed_once_and_the_suggested_move_runs(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.md").write_text("a user's file")
    error = blocked_error(
        str(out),
        PYTHON,
        [
            (str(out / "summary.md"), "changed since jaxquad wrote it"),
            (str(out / "summary.md"), "no manifest lists it"),
        ],  # fmt: skip
    )
    text = str(error)
    assert text.count(str(out / "summary.md")) == 2  # the listing and the mv line
    mv = text.split("move it away (")[1].split(") or use")[0]
    subprocess.run(mv, shell=True, check=True)
    assert os.listdir(f"{out}.moved-aside") == ["summary.md"] and not os.listdir(out)
    assert shlex.split(mv)[0] == "mkdir"


@pytest.mark.parametrize("flag", ["--num-processes"])
def test_a_process_count_below_one_is_refused(capsys, flag):
    _one_line_error(capsys, ["sweep", "sweeps/quick.toml", "--coordinator", "h:1", flag, "0"], flag)
