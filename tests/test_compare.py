"""jaxquad compare: the spec's checks, one tiny end-to-end run (tuned alike, flown on one
population, resumable), and the verdicts read against hand-made tables."""

import dataclasses
import json
import os
import re
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from tiny_tuning import COMPARE_TUNE as TUNE

from jaxquad.errors import ConfigError
from jaxquad.physics.state import CHANNELS
from jaxquad.runs.compare import run_compare, with_outcomes
from jaxquad.sim.convergence import outcomes
from jaxquad.studies.compare import parse_compare_spec, tuning_spec
from jaxquad.tuning.record import tune_identity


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


def _lagged(tmp_path, tune=TUNE, seed=5):
    """A population with motor lag, noise and a disturbance of random size (what the
    committed comparison's tuning once lacked), and its comparison spec."""
    (tmp_path / "tune.toml").write_text(tune)
    raw = {
        "T": 0.3,
        "dt": 1e-3,
        "reference": "attitude",
        "seed": seed,
        "fixed": {"plant.tau_motor": 0.015, "noise.phi": 2e-4, "disturbance.fz.freq": 0.5},
        "montecarlo": {
            "samples": 50,
            "sampler": "lhs",
            "fields": {
                "plant.m": {"dist": "uniform", "low": 0.7, "high": 1.3, "relative": True},
                "disturbance.fz.amp": {"dist": "uniform", "low": 0.0, "high": 0.5},
            },
        },
        "compare": {"controllers": ["pid", "smc"], "dt_ctrl": [2e-3, 1e-3], "tune": "tune.toml"},
    }
    return raw, parse_compare_spec(raw, str(tmp_path / "c.toml"))


def test_the_training_plants_are_the_populations_own_with_other_seeds(tmp_path):
    from jaxquad.physics.param_keys import get
    from jaxquad.physics.params import Params
    from jaxquad.spec.sampling import variant_table

    raw, spec = _lagged(tmp_path)
    for controller in ("pid", "smc"):
        t = tuning_spec(spec, controller)
        assert t.sweep.settings.controller == controller
        # the population's fixed values, the motor lag among them, on every training plant
        assert t.sweep.fixed == {k: float(v) for k, v in raw["fixed"].items()}
        assert float(get(t.sweep.base, "plant.tau_motor")) == 0.015
        # its distributions, as the population's raw table gives them
        fields = raw["montecarlo"]["fields"]
        assert [d.key for d in t.sweep.mc] == list(fields)
        for d in t.sweep.mc:
            want = fields[d.key]
            assert (d.dist, d.support(), d.relative) == (
                want["dist"],
                (want["low"], want["high"]),
                want.get("relative", False),
            )
        # its settings, at the first sample time listed; the tuning's own size and sampler
        st = t.sweep.settings
        assert (st.T, st.dt, st.reference, st.dt_ctrl) == (0.3, 1e-3, "attitude", 2e-3)
        assert st.noise and st.disturbance
        assert (t.sweep.samples, t.sweep.sampler, t.heldout_samples) == (1, "lhs", 2)
        # other seeds than the population's: other plants
        assert 5 not in {t.sweep.seed, t.heldout_seed, getattr(t, "validation_seed", None)}
    train = variant_table(dataclasses.replace(t.sweep, samples=50))
    population = variant_table(spec.population)
    for key in ("plant.m", "disturbance.fz.amp"):
        lo, hi = fields[key]["low"], fields[key]["high"]
        # relative: a factor on the paper vehicle's value (Table II)
        scale = float(get(Params(), key)) if fields[key].get("relative") else 1.0
        assert ((train[key] >= lo * scale) & (train[key] <= hi * scale)).all()
        assert not set(train[key]) & set(population[key])
    assert spec.tuning.channels == ("z",)
    assert (spec.tuning.seed, spec.tuning.dt_ctrl, spec.tuning.T) == (13, 2e-3, 0.3)


def test_the_shipped_pid_tuning_flies_the_populations_motor_lag():
    # the committed diagnosis: the tuned pid failed 54 % of a population whose motor lag its
    # training plants lacked
    from jaxquad.spec.values import read_toml
    from jaxquad.studies.compare import load_compare_spec

    path = os.path.join(os.path.dirname(__file__), "..", "sweeps", "compare_controllers.toml")
    spec, raw = load_compare_spec(path), read_toml(path)
    t = tuning_spec(spec, "pid")
    lag = {d.key: d for d in t.sweep.mc}["plant.tau_motor"]
    want = raw["montecarlo"]["fields"]["plant.tau_motor"]
    assert (lag.dist, lag.support()) == (want["dist"], (want["low"], want["high"]))
    assert t.sweep.fixed == {k: float(v) for k, v in raw["fixed"].items()}  # noise, wave
    assert [d.key for d in t.sweep.mc] == list(raw["montecarlo"]["fields"])
    assert raw["seed"] not in {t.sweep.seed, t.heldout_seed}


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("seed = 13\n", "seed = 13\nT = 1.0\n", "tune.toml: T: set by the comparison's population"),
        ("seed = 13\n", 'seed = 13\nvehicle = "crazyflie"\n', "tune.toml: vehicle: set by the"),
        ("[heldout]", '[fixed]\n"plant.tau_motor" = 0.0\n[heldout]', "tune.toml: fixed: set by"),
        (
            "samples = 1\n[heldout]",
            'samples = 1\nfields = { "plant.m" = { dist = "uniform", low = 0.9, high = 1.1 } }\n'
            "[heldout]",
            "tune.toml: [montecarlo] fields: the training plants' fields is the population's",
        ),
    ],
)
def test_a_tuning_spec_may_not_say_what_it_tunes_on(tmp_path, old, new, message):
    assert old in TUNE
    with pytest.raises(ConfigError, match=re.escape(message)):
        _lagged(tmp_path, TUNE.replace(old, new, 1))


@pytest.mark.parametrize(
    "seed, tune_edit, message",
    [
        (13, {}, "tune.toml: seed: the training plants' seed would be 13, the population's"),
        (14, {}, r"tune.toml: \[heldout\] seed: the \[heldout\] seed would be 14"),
        (1013, {}, "tune.toml: seed: step 0's resampled training plants would be 1013"),
        (5, {"[heldout]\n": "[heldout]\nseed = 13\n"}, "value 13 is the training plants' seed"),
    ],
)
def test_a_tuning_that_could_fly_the_populations_plants_is_refused(
    tmp_path, seed, tune_edit, message
):
    tune = TUNE
    for old, new in tune_edit.items():
        tune = tune.replace(old, new)
    with pytest.raises(ConfigError, match=message):
        _lagged(tmp_path, tune, seed=seed)


def test_a_validation_seed_that_is_the_populations_is_refused(tmp_path):
    from jaxquad.spec.tune import TuneSpec

    if not hasattr(TuneSpec, "validation_seed"):
        pytest.skip("this tuner draws no validation plants")
    with pytest.raises(ConfigError, match=r"tune.toml: \[tune\] validation_seed: the validation "):
        _lagged(tmp_path, seed=15)  # the tuning's seed 13 + 2


def test_the_summary_says_how_and_on_what_every_controller_was_tuned(tmp_path):
    from jaxquad.reports.compare import tuning_run_lines

    _, spec = _lagged(tmp_path)
    run, channels = tuning_run_lines(spec)
    assert "on training plants drawn from this population's distributions and fixed values " in run
    assert "(1 per batch, seed 13; its held-out plants 2, seed 14; the population's seed 5)" in run
    assert run.endswith(
        "T = 0.3 s, at dt_ctrl = 2 ms (the first of the sample times, flown at 2, 1 ms)"
    )
    assert channels == "* tuned channels: z; every verdict sums these channels only"
    # tuned on z and psi alone, at 1 ms first: the summary says so
    tune = TUNE.replace('channels = ["z"]', 'channels = ["psi", "z"]')
    raw, _ = _lagged(tmp_path, tune)
    raw["compare"]["dt_ctrl"] = [1e-3, 2e-3]
    run, channels = tuning_run_lines(parse_compare_spec(raw, str(tmp_path / "c.toml")))
    assert "at dt_ctrl = 1 ms (the first of the sample times, flown at 1, 2 ms)" in run
    assert channels.startswith("* tuned channels: z, psi;")


def test_every_controller_has_one_untuned_flight(tmp_path):
    raw, _ = _lagged(tmp_path)
    raw["compare"]["table_one"] = ["smc"]
    spec = parse_compare_spec(raw, str(tmp_path / "c.toml"))
    assert [(f.label, f.controller, f.gains) for f in spec.flights] == [
        ("pid-tuned", "pid", "tuned"),
        ("smc-tuned", "smc", "tuned"),
        ("smc-table1", "smc", "Table I"),
        ("pid-default", "pid", "default"),
    ]
    assert (spec.untuned("pid"), spec.untuned("smc")) == ("pid-default", "smc-table1")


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
    # no claim judged (one controller); did tuning help: tuned against its Table I flight,
    # the objective and the not-converged share at each sample time
    rows = json.loads(open(os.path.join(out, "verdicts.json")).read())
    assert [(r["verdict_id"], r["candidate"], r["baseline"], r["dt_ctrl_ms"]) for r in rows] == [
        ("tuning", "smc-sat-tuned", "smc-sat-table1", dt) for dt in (1.0, 1.0, 2.0, 2.0)
    ]
    summary = open(os.path.join(out, "summary.md")).read()
    assert "* smc-sat (tuned against its Table I gains, `smc-sat-table1`): dt = 1 ms:" in summary
    assert "* tuned channels: z; every verdict sums these channels only" in summary
    # the tuning that ran is the one tuning_spec builds from the population
    manifest = json.load(open(os.path.join(out, "tuned", "smc-sat", "manifest.json")))
    want = tune_identity(tuning_spec(spec, "smc-sat"), baselines=False)["spec_sha256"]
    assert manifest["identity"]["spec_sha256"] == want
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
