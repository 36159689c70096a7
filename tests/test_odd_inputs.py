"""Odd inputs: special files, non-UTF-8 bytes, deep nesting, plan's ranges, a multi-process
layout without a coordinator, ``--out ''`` and a closed stdout pipe. Each is refused with one
line on stderr (status 2) naming what is wrong, before anything runs."""

import os
import subprocess
import sys
import time

import pytest

from jaxquad.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _refused(capsys, argv, *needles):
    assert main(argv) == 2
    err = capsys.readouterr()
    assert err.out == "" and len(err.err.strip().splitlines()) == 1, err.err
    for needle in needles:
        assert needle in err.err, err.err
    return err.err


def test_a_fifo_spec_is_refused_at_once(tmp_path, capsys):
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)
    t0 = time.time()
    for cmd in ("sweep", "tune", "compare", "falsify"):
        _refused(capsys, [cmd, str(fifo)], str(fifo), "not a regular file")
    assert time.time() - t0 < 5


def test_a_device_or_folder_as_gains_is_refused(tmp_path, capsys):
    _refused(capsys, ["simulate", "--gains", "/dev/zero"], "/dev/zero", "not a regular file")
    _refused(capsys, ["simulate", "--gains", str(tmp_path)], str(tmp_path), "not a regular file")


def test_a_large_file_is_refused_naming_the_limit(tmp_path, capsys):
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(17 * 2**20)
    _refused(capsys, ["sweep", str(big)], str(big), "16 MiB")


def test_non_utf8_specs_and_gains_are_refused_naming_the_file(tmp_path, capsys):
    spec = tmp_path / "latin.toml"
    spec.write_bytes(b'name = "x"\ndescription = "caf\xe9"\n')
    _refused(capsys, ["sweep", str(spec)], str(spec), "not UTF-8", "0xe9", "line 2")
    _refused(capsys, ["simulate", "--gains", str(spec)], str(spec), "not UTF-8")


@pytest.mark.parametrize("depth", [40, 3000])
def test_a_deeply_nested_array_is_refused(tmp_path, capsys, depth):
    spec = tmp_path / "deep.toml"
    spec.write_text("x = " + "[" * depth + "]" * depth + "\n")
    _refused(capsys, ["sweep", str(spec)], str(spec), "nested too deeply", "32 levels")


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["--risk", "1e-300"], ["--risk", "1e-12 <= risk < 1"]),
        (["--risk", "nan"], ["--risk"]),
        (["--risk", "0.01", "--confidence", "nan"], ["--confidence"]),
        (["--risk", "0.01", "--failures", "100000"], ["--failures", "<= 100"]),
    ],
)
def test_plan_refuses_what_it_cannot_compute(capsys, argv, needles):
    _refused(capsys, ["plan", *argv], *needles)


def test_plan_at_its_limits_is_fast(capsys):
    t0 = time.time()
    assert main(["plan", "--risk", "1e-12", "--failures", "100"]) == 0
    out = capsys.readouterr().out
    assert "100 failures observed" in out
    assert time.time() - t0 < 5


def test_several_processes_need_a_coordinator(capsys):
    argv = ["sweep", "sweeps/quick.toml", "--num-processes", "2", "--process-id", "1"]
    _refused(capsys, argv, "--num-processes", "--coordinator")
    _refused(capsys, ["sweep", "sweeps/quick.toml", "--process-id", "3"], "--process-id")


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "sweeps/quick.toml"],
        ["tune", "sweeps/quick.toml"],
        ["compare", "sweeps/quick.toml"],
        ["falsify", "sweeps/quick.toml"],
        ["report", "paper"],
        ["stability-table"],
    ],
)
def test_an_empty_out_is_refused_on_every_command(capsys, argv):
    _refused(capsys, [*argv, "--out", ""], "--out", "empty")


def test_keys_into_a_closed_pipe_exits_quietly():
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxquad.cli", "keys"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # before the command writes: its first write meets a closed pipe
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0, err
    assert err == ""
