"""gains.toml holds exactly the gains its controller reads: written by the tuner for every
registered controller, read back by ``jaxquad simulate --gains`` and by sweep specs, the same
flight as the values set directly; a file with gains the run's controller does not read is
refused."""

import json
import tomllib

import numpy as np
import pytest

from jaxquad.cli import main
from jaxquad.control.registry import CONTROLLERS, gain_names, tuned_gain_names
from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import get
from jaxquad.physics.params import Params
from jaxquad.spec.sweep import parse_spec
from jaxquad.tuning.gains_file import write_gains_toml

# short flights judged loosely: exit 0 means it flew and converged within 1 m / 1 rad
FAST = ["--T", "0.3", "--x64", "--tolerance", "1"]


def _leaf(name):
    return "lam" if name == "lambda" else name


def _tuned(controller):
    """Tuned keys of z and phi and values 1.1 x the defaults (finite ones), as a tuner
    would hand them to write_gains_toml."""
    keys, values = [], []
    for ch in ("z", "phi"):
        for name in tuned_gain_names(controller):
            key = f"gains.{ch}.{_leaf(name)}"
            default = float(get(Params(), key))
            keys.append(key)
            values.append(1.1 * default if np.isfinite(default) and default else 0.5)
    return keys, np.array(values)


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_written_gains_are_the_controllers_and_fly_the_same(controller, tmp_path, capsys):
    keys, values = _tuned(controller)
    path = tmp_path / "gains.toml"
    write_gains_toml(keys, values, str(path), tuned_for={"controller": controller})
    table = tomllib.loads(path.read_text())
    for ch in ("z", "phi", "theta", "psi"):
        assert tuple(table[ch]) == gain_names(controller), (controller, ch, table[ch])
    for key, v in zip(keys, values):
        ch, leaf = key.split(".")[1:]
        assert table[ch]["lambda" if leaf == "lam" else leaf] == pytest.approx(v, rel=0, abs=0)
    base = ["simulate", "--json", *FAST, "--controller", controller]
    assert main([*base, "--gains", str(path)]) == 0
    from_file = json.loads(capsys.readouterr().out)["metrics"]
    sets = [f"{k.replace('.lam', '.lambda')}={float(v)!r}" for k, v in zip(keys, values)]
    assert main([*base, *[a for s in sets for a in ("--set", s)]]) == 0
    direct = json.loads(capsys.readouterr().out)["metrics"]
    assert from_file == direct
    # and the untuned run differs (the file's gains are flown, not the defaults)
    assert main(base) == 0
    assert json.loads(capsys.readouterr().out)["metrics"] != from_file


def test_writing_a_gain_the_controller_does_not_read_is_a_bug_caught_at_once(tmp_path):
    with pytest.raises(ValueError, match="does not read"):
        write_gains_toml(
            ["gains.z.lam"], np.array([3.0]), str(tmp_path / "g.toml"), controller="smc"
        )


def _sweep(tmp_path, gains_controller, **raw):
    keys, values = _tuned(gains_controller)
    write_gains_toml(keys, values, str(tmp_path / "g.toml"), controller=gains_controller)
    return parse_spec(
        {"gains_file": "g.toml", "grid": {"plant.m": [0.5]}, **raw}, str(tmp_path / "s.toml")
    )


def test_a_sweep_refuses_a_gains_file_its_controller_does_not_read(tmp_path):
    with pytest.raises(ConfigError, match=r"gains_file.*gains\.z\.lambda.*'smc' has no gain"):
        _sweep(tmp_path, "st-equivalent", controller="smc")
    spec = _sweep(tmp_path, "smc", controller="smc")
    assert spec.base.gains.z.K == pytest.approx(11.0)
    # under a controller axis, a gain read by one controller of the axis is accepted
    spec = _sweep(tmp_path, "st-equivalent", grid={"settings.controller": ["smc", "st-equivalent"]})
    assert spec.base.gains.z.lam == pytest.approx(1.1 * Params().gains.z.lam)


def test_tune_writes_the_tuned_controllers_gains_and_simulate_flies_them(
    tmp_path, capsys, monkeypatch
):
    """The whole path for a controller outside the super-twisting family: tune smc's K,
    write OUT/gains.toml, fly it with --gains: the same flight as the tuned values."""
    from tiny_tuning import stand_in_comparison, tiny_tune_raw

    from jaxquad.runs import tune as tuning
    from jaxquad.runs.tune import run_tuning
    from jaxquad.spec.tune import parse_tune_spec

    # gains.toml is committed before the held-out comparison, which nothing here reads
    # (tests/test_tuning.py runs the real one)
    monkeypatch.setattr(tuning, "compare", stand_in_comparison)
    raw = tiny_tune_raw(steps=2)
    raw.pop("law")
    raw["controller"] = "smc"
    raw["tune"]["gains"] = ["K"]
    result, _ = run_tuning(
        parse_tune_spec(raw, str(tmp_path / "t.toml")),
        str(tmp_path / "out"),
        progress=None,
        report=False,
        baselines=False,
    )
    path = tmp_path / "out" / "gains.toml"
    table = tomllib.loads(path.read_text())
    assert table["tuned_for"]["controller"] == "smc"
    assert all(tuple(table[ch]) == gain_names("smc") for ch in ("z", "phi", "theta", "psi"))
    assert [table[k.split(".")[1]]["K"] for k in result.keys] == list(result.gains)
    base = ["simulate", "--json", *FAST, "--controller", "smc"]
    assert main([*base, "--gains", str(path)]) == 0
    from_file = json.loads(capsys.readouterr().out)["metrics"]
    sets = [a for k, v in zip(result.keys, result.gains) for a in ("--set", f"{k}={float(v)!r}")]
    assert main([*base, *sets]) == 0
    assert json.loads(capsys.readouterr().out)["metrics"] == from_file
