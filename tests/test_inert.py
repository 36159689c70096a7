"""No key that silently does nothing: the traced loop says which leaves reach a recorded
output; keys that do not are refused (exit 2, naming the key) unless allowed, and what the
analysis calls inert really changes nothing when flown."""

import json

import numpy as np
import pytest

from jaxquad import Params, Settings, simulate
from jaxquad.cli import main
from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import with_values
from jaxquad.sim.inert import inert_keys
from jaxquad.spec.sweep import parse_spec

SHORT = ["--T", "0.3", "--x64", "--tolerance", "1"]


@pytest.mark.parametrize("key", ["wind.mean.x=5", "plant.k1=0.1"])
def test_horizontal_wind_and_drag_are_refused_under_attitude_and_flown_under_helix(key, capsys):
    assert main(["simulate", *SHORT, "--set", key]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"jaxquad: error: {key.split('=')[0]}: does not affect any recorded output" in err
    assert "reference 'attitude'" in err and "--allow-inert" in err
    args = ["simulate", *SHORT, "--position-tolerance", "5", "--reference", "helix"]
    assert main([*args, "--set", key]) == 0


def test_allow_inert_runs_and_lists_the_keys(capsys):
    assert main(["simulate", *SHORT, "--json", "--set", "plant.k1=0.1", "--allow-inert"]) == 0
    assert json.loads(capsys.readouterr().out)["inert"] == ["plant.k1"]


def test_what_the_analysis_calls_inert_changes_nothing_when_flown():
    # SHORT's settings: the program the command line compiled above flies these runs
    settings = Settings(T=0.3, x64=True)
    keys = ["plant.k1", "plant.k2", "model.k1", "model.k2", "gains.z.K", "ref.z"]
    assert inert_keys(keys + ["plant.k3", "gains.z.alpha"], [settings]) == keys
    base = simulate(Params(), settings).to_dict()
    changed = {"plant.k1": 0.9, "plant.k2": 0.05, "model.k1": 2.0, "model.k2": 0.0,
               "gains.z.K": 77.0, "ref.z": 3.0}  # fmt: skip
    assert simulate(with_values(Params(), changed), settings).to_dict() == base
    # and a live one does change it
    live = simulate(with_values(Params(), {"plant.k3": 0.9}), settings).to_dict()
    assert live["metrics"]["z"]["ISE"] != base["metrics"]["z"]["ISE"]


def test_a_spec_varying_an_inert_key_is_refused_unless_allowed(tmp_path):
    """Checked when a runner starts (tracing starts jax's backend, which jax.distributed
    must start first), before anything is written."""
    raw = {"T": 0.3, "grid": {"plant.m": [0.5, 0.6]}, "montecarlo": {"samples": 2, "fields": {
        "plant.k2": {"dist": "uniform", "low": 0.7, "high": 1.3, "relative": True}}}}  # fmt: skip
    with pytest.raises(ConfigError, match=r"\[montecarlo.fields\] plant.k2: does not affect"):
        parse_spec(raw, str(tmp_path / "s.toml")).check_inert()
    spec = parse_spec({**raw, "allow_inert": True}, str(tmp_path / "s.toml"))
    assert spec.check_inert() == ("plant.k2",)
    helix = parse_spec({**raw, "reference": "helix"}, str(tmp_path / "s.toml"))
    assert helix.check_inert() == ()
    # a gain only pid reads is live on a controller axis that holds pid
    axis = {"T": 0.3, "grid": {"settings.controller": ["st-equivalent", "pid"],
                               "gains.z.kp": [100.0, 300.0]}}  # fmt: skip
    assert parse_spec(axis, str(tmp_path / "a.toml")).check_inert() == ()


def test_an_allowed_inert_key_is_listed_in_the_summary(tmp_path):
    from jaxquad.runs.sweep import run_sweep

    spec = parse_spec(
        {"T": 0.2, "allow_inert": True, "grid": {"plant.k1": [0.3, 0.4]}},
        str(tmp_path / "s.toml"),
    )
    df = run_sweep(spec, out=str(tmp_path / "out"), progress=False)
    assert np.all(df["z.ISE"].to_numpy() == df["z.ISE"].iloc[0])
    text = (tmp_path / "out" / "summary.md").read_text()
    assert (
        "* **inert keys run anyway** (`allow_inert = true`; no recorded output depends on them): `plant.k1`"
        in text
    )


def test_a_sweep_of_an_inert_key_is_refused_before_its_folder_exists(tmp_path):
    from jaxquad.runs.sweep import run_sweep

    spec = parse_spec({"T": 0.2, "grid": {"plant.k1": [0.3, 0.4]}}, str(tmp_path / "s.toml"))
    with pytest.raises(ConfigError, match=r"\[grid\] plant.k1: does not affect"):
        run_sweep(spec, out=str(tmp_path / "out"), progress=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["--set", "sensor.latency=0"],
        ["--set", "noise.z=0"],
        ["--set", "disturbance.fz.amp=0"],
        ["--set", "payload.m=0"],
        ["--reference", "helix", "--set", "wind.mean.x=0"],
    ],
    ids=["latency", "noise", "disturbance", "payload", "helix-wind"],
)
def test_a_key_at_the_value_that_switches_its_part_off_is_not_inert(args, capsys):
    # each key acts at other values: judged for the key with its part on, not for its value
    status = main(["simulate", "--T", "0.05", "--json", *args])
    err = capsys.readouterr().err
    assert "does not affect" not in err and status in (0, 4)


def test_an_inert_key_gets_its_own_reason():
    from jaxquad.sim.inert import message, reason
    from jaxquad.sim.settings import Settings

    angle = [Settings()]
    assert "horizontal motion (x, y) only" in reason("plant.k1", angle)
    assert "horizontal" not in reason("plant.k1", [Settings(reference="helix")])
    assert "horizontal" not in message(angle, key="gains.z.c")
