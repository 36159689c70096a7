"""jaxquad compare: the spec's checks, one tiny end-to-end run (tuned alike, flown on one
population, resumable), and the verdicts read against hand-made tables."""

import json
import os
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from tiny_tuning import COMPARE_TUNE as TUNE

from jaxquad.errors import ConfigError
from jaxquad.physics.state import CHANNELS
from jaxquad.runs.compare import run_compare, with_outcomes
from jaxquad.sim.convergence import outcomes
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
    written = set(os.listdir(out))
    assert {"summary.md", "table.csv", "verdicts.json", "pareto_chattering.png"} <= written
    assert json.loads(open(os.path.join(out, "verdicts.json")).read()) == []  # nothing judged
    # the outcome columns, at the population's tolerances, are what table.csv counts
    table = pd.read_csv(os.path.join(out, "table.csv"))
    for (flight, dt), g in df.groupby(["flight", "settings.dt_ctrl"]):
        r = table[(table["flight"] == flight) & np.isclose(table["dt_ctrl_ms"], 1e3 * dt)]
        for name in ("converged", "unsettled"):
            assert (g["outcome"] == name).mean() == pytest.approx(float(r[name].iloc[0]))
        assert (g["outcome"] == "diverged").mean() == pytest.approx(float(r.failure_rate.iloc[0]))
        assert (g["converged"] == (g["outcome"] == "converged")).all()
    assert os.path.exists(os.path.join(out, "tuned", "smc-sat", "gains.toml"))
    with pytest.raises(ConfigError, match="already holds files of this spec; use resume=True"):
        run_compare(spec, out, progress=lines.append)  # the same flags as every study
    again = run_compare(spec, out, progress=lines.append, resume=True)  # nothing left: reused
    assert any("reused" in line for line in lines)
    pd.testing.assert_frame_equal(again, df)


def test_the_outcome_columns_are_the_summarys_counts():
    # converged, unsettled (an attitude error left), diverged; judged at the population's
    # tolerance, here 0.1 rad: a final error of 0.07 converged, not at the default 0.05
    errors, diverged = [0.0, 0.07, 0.3, np.nan], [False, False, False, True]
    df = pd.DataFrame(
        {
            "flight": "smc-tuned",
            "controller": "smc",
            "gains": "tuned",
            "settings.dt_ctrl": 1e-3,
            "diverged": diverged,
            **{f"{ch}.final_error": errors for ch in CHANNELS},
        }
    )
    report = SimpleNamespace(tolerance=0.1, position_tolerance=0.5)
    spec = SimpleNamespace(population=SimpleNamespace(report=report))
    out = with_outcomes(df, spec)
    assert list(out["outcome"]) == ["converged", "converged", "unsettled", "diverged"]
    assert list(out["converged"]) == [True, True, False, False]
    assert list(out["lost"]) == [None] * 4 and out["t_lost"].isna().all()
    counted = outcomes(df, 0.1, 0.5)
    for name in ("converged", "diverged", "lost", "unsettled"):
        assert (out["outcome"] == name).sum() == counted[name]
