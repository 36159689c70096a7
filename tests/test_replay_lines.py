"""Every replay line a sweep summary prints flies the row's own vehicle again: run as
printed (a crazyflie hold with noise, turbulence, a gust and fixed keys), its indices equal
the table's row; the line is built from the resolved run, so leaves equal to the preset's
are left out and a setting no flag reaches is refused."""

import dataclasses
import json
import os
import shlex

import numpy as np
import pandas as pd
import pytest

from jaxquad.cli import main
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.presets import vehicle_params
from jaxquad.reports.simulate_line import changed_from, simulate_line
from jaxquad.runs.sweep import run_sweep
from jaxquad.sim.settings import Settings
from jaxquad.spec.sweep import load_spec

CRAZYFLIE_HOLD = """
vehicle = "crazyflie"
reference = "hold"
T = 0.6
x64 = true
seed = 7
chunk = 4
[fixed]
"noise.x" = 0.002
"wind.turbulence.w20" = 2.0
"wind.gust.x.amp" = 1.0
"wind.gust.x.start" = 0.2
[grid]
"wind.mean.x" = [0.0, 2.0]
"gains.z.lambda" = [20.0, 40.0]
[report]
index = "x.ITAE"
heatmaps = ["x.ITAE"]
replay = 1
"""


def _flat(out: dict) -> dict:
    """``--json``'s numbers under the table's column names (``z.ISE``, ``x.ITAE``, ...)."""
    flat = {}
    for group in ("metrics", "position_metrics"):
        for ch, names in (out.get(group) or {}).items():
            flat.update({f"{ch}.{k}": v for k, v in names.items() if isinstance(v, float)})
    return flat


def test_every_replay_line_of_a_crazyflie_hold_reproduces_its_row(tmp_path, capsys):
    path = tmp_path / "cf.toml"
    path.write_text(CRAZYFLIE_HOLD)
    spec = load_spec(str(path))
    out = str(tmp_path / "out")
    run_sweep(spec, out=out, devices=1, progress=False)
    table = pd.read_parquet(os.path.join(out, "results.parquet")).set_index("variant")
    lines = [
        line.split("`")[1]
        for line in open(os.path.join(out, "summary.md"))
        if line.startswith(("* best 1:", "* worst 1:"))
    ]
    assert len(lines) == 2
    # "What was run" names the parts the keys switched on: the resolved settings
    summary = open(os.path.join(out, "summary.md")).read()
    assert "* parts of the loop on: noise, wind, turbulence" in summary
    for line in lines:
        assert "--vehicle crazyflie" in line and "--seed 7 --variant" in line
        variant = int(line.split("--variant ")[1].split()[0])
        capsys.readouterr()
        main([*shlex.split(line)[1:], "--json"])
        got = _flat(json.loads(capsys.readouterr().out))
        row = table.loc[variant]
        compared = [k for k in got if k in row.index and np.isfinite(row[k])]
        assert {"x.ITAE", "z.ISE", "phi.ISE"} <= set(compared)
        for k in compared:
            np.testing.assert_allclose(got[k], row[k], rtol=1e-6, atol=1e-300, err_msg=k)


def test_the_line_names_only_what_differs_from_the_preset_and_refuses_what_it_cannot_say():
    preset = vehicle_params("crazyflie")
    assert changed_from(preset, "crazyflie") == []
    assert changed_from(with_values(preset, {"plant.m": 0.04}), "crazyflie") == [("plant.m", 0.04)]
    line = simulate_line(Settings(reference="helix", yaw="path"), preset, "crazyflie")
    assert "--vehicle crazyflie" in line and "--yaw path" in line and "--set" not in line
    assert "--seed" not in line  # nothing random flies
    with pytest.raises(ValueError, match="max_position_error"):
        simulate_line(dataclasses.replace(Settings(), max_position_error=3.0), preset)
