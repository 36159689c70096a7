"""jaxquad compare: the spec's checks, one tiny end-to-end run (tuned alike, flown on one
population, resumable), and the verdicts read against hand-made tables."""

import os

import numpy as np
import pandas as pd
import pytest
from tiny_tuning import COMPARE_TUNE as TUNE

from jaxquad.errors import ConfigError
from jaxquad.physics.state import CHANNELS
from jaxquad.reports.compare import flight_table
from jaxquad.reports.compare_verdicts import verdict_a, verdict_c
from jaxquad.runs.compare import run_compare
from jaxquad.studies.compare import parse_compare_spec


def _raw(tmp_path, **compare):
    (tmp_path / "tune.toml").write_text(TUNE)
    table = {"controllers": ["smc-sat"], "dt_ctrl": [1e-3, 2e-3], "tune": "tune.toml"}
    table.update(compare)
    return {
        "T": 0.2,
        "seed": 5,
        "fixed": {"noise.phi": 1e-4},
        "montecarlo": {
            "samples": 4,
            "fields": {"plant.m": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}},
        },
        "compare": table,
    }


@pytest.mark.parametrize(
    "change, message",
    [
        ({"controllers": ["lqr"]}, "controllers: unknown controller 'lqr'"),
        ({"controllers": []}, "controllers: empty list; allowed: a list of distinct controllers"),
        ({"table_one": ["pid"]}, "table_one: 'pid' is not one of controllers"),
        ({"dt_ctrl": [1.5e-3]}, "dt_ctrl: value 0.0015 is not a whole multiple"),
        ({"tune": 3}, "tune: the tuning spec's file name"),
        ({"speed": 1}, "speed: unknown key"),
    ],
)
def test_bad_comparison_specs_are_one_line_errors(tmp_path, change, message):
    with pytest.raises(ConfigError, match=message):
        parse_compare_spec(_raw(tmp_path, **change), str(tmp_path / "c.toml"))


def test_the_population_may_not_fix_what_each_flight_sets(tmp_path):
    raw = {**_raw(tmp_path), "controller": "pid"}
    with pytest.raises(ConfigError, match="c.toml: controller: set per flight"):
        parse_compare_spec(raw, str(tmp_path / "c.toml"))


def test_a_tiny_comparison_tunes_flies_and_resumes(tmp_path):
    spec = parse_compare_spec(_raw(tmp_path, table_one=["smc-sat"]), str(tmp_path / "c.toml"))
    out = str(tmp_path / "out")
    lines = []
    df = run_compare(spec, out, progress=lines.append)
    assert sorted(set(df["flight"])) == ["smc-sat-table1", "smc-sat-tuned"]
    assert len(df) == 2 * 2 * 4  # flights x sample times x plants
    # the same plants in every flight and sample time
    for _, g in df.groupby(["flight", "settings.dt_ctrl"]):
        np.testing.assert_array_equal(g["plant.m"].to_numpy(), df["plant.m"].to_numpy()[:4])
    assert {"summary.md", "table.csv", "pareto_chattering.png", "ecdf.png"} <= set(os.listdir(out))
    assert os.path.exists(os.path.join(out, "tuned", "smc-sat", "gains.toml"))
    with pytest.raises(ConfigError, match="already holds files of this spec; use resume=True"):
        run_compare(spec, out, progress=lines.append)  # the same flags as every study
    again = run_compare(spec, out, progress=lines.append, resume=True)  # nothing left: reused
    assert any("reused" in line for line in lines)
    pd.testing.assert_frame_equal(again, df)


def _table(rows):
    """A results table with the given per-flight constant indices (four plants each)."""
    out = []
    for flight, controller, dt, itae, tv, effort, hz in rows:
        for _ in range(4):
            r = {
                "flight": flight,
                "controller": controller,
                "gains": "tuned",
                "settings.dt_ctrl": dt,
                "diverged": False,
                "peak_rpm": 6000.0,
            }
            for ch in CHANNELS:
                r.update(
                    {
                        f"{ch}.ITAE": itae,
                        f"{ch}.chattering": tv,
                        f"{ch}.effort": effort,
                        f"{ch}.chatter_hz": hz,
                        f"{ch}.final_error": 0.0,
                    }
                )
            out.append(r)
    return pd.DataFrame(out)


def test_verdicts_follow_the_numbers():
    t = flight_table(
        _table(
            [
                ("st-equivalent-tuned", "st-equivalent", 1e-3, 1.0, 10.0, 5.0, 3.0),
                ("smc-tuned", "smc", 1e-3, 1.1, 100.0, 6.0, 400.0),
                ("st-equivalent-table1", "st-equivalent", 1e-3, 1.0, 10.0, 5.0, 500.0),
                ("st-implicit-table1", "st-implicit", 1e-3, 1.0, 1.0, 5.0, 0.5),
            ]
        )
    )
    (a,) = verdict_a(t)
    assert "chattering (summed medians) st/smc = 0.1" in a and "**holds**" in a
    t2 = flight_table(
        _table(
            [
                ("st-equivalent-tuned", "st-equivalent", 1e-3, 3.0, 10.0, 5.0, 3.0),
                ("smc-tuned", "smc", 1e-3, 1.0, 100.0, 6.0, 400.0),
            ]
        )
    )
    (a2,) = verdict_a(t2)  # tracking three times worse
    assert "super-twisting tracks worse" in a2 and "**does not hold as stated**" in a2
    (c,) = verdict_c(t)
    assert "chattering implicit/explicit = 0.1" in c and "0.5 Hz vs 500 Hz" in c
