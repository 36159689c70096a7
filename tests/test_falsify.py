"""jaxquad falsify: the spec's checks, the surrogate gradient against central differences,
equal rollout budgets over repeated runs, the outcome columns, the methods' paired verdicts
over the runs, and the worst case replayed alone to the same score."""

import os

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from jaxquad.errors import ConfigError
from jaxquad.reports.falsify import _verdict, replay, write_report
from jaxquad.sim.convergence import outcomes
from jaxquad.studies.falsify import _gradient_function, falsify, score
from jaxquad.studies.falsify_spec import parse_falsify_spec


def _raw(**falsify):
    return {
        "name": "fz",
        "T": 0.3,
        "x64": True,
        "seed": 4,
        # a budget of 16: every batch the methods score fits one 16-row compiled shape
        "falsify": {
            "budget": 16,
            "screen": 8,
            "starts": 2,
            "learning_rate": 0.2,
            "repeats": 2,
            **falsify,
        },
        "objective": {"z": {"ITAE": 1.0}, "phi": {"ITAE": 10.0}},
        "box": {
            "plant.m": {"low": 0.7, "high": 1.3, "relative": True},
            "disturbance.fz.const": {"low": -1.0, "high": 1.0},
        },
    }


@pytest.mark.parametrize(
    "change, message",
    [
        ({"falsify": {"budget": 10}}, r"budget: value 10 leaves no gradient step"),
        ({"falsify": {"starts": 9}}, "starts: value 9 exceeds screen = 8"),
        ({"falsify": {"eps": -1.0}}, r"eps: value -1.0 is out of range"),
        ({"falsify": {"speed": 1}}, "speed: unknown key"),
        ({"falsify": {"repeats": 0}}, "repeats: value 0"),
        ({"box": {}}, r"\[box\]"),
        ({"box": {"plant.m": {"low": 0.5, "hi": 2}}}, r"\[box\] plant.m: a table"),
        ({"objective": {}}, r"\[objective\]: empty"),
        ({"fixed": {"noise.phi": 0.01}}, "noise"),
        ({"fixed": {"wind.turbulence.w20": 5.0}}, "turbulence"),
    ],
)
def test_bad_falsification_specs_are_one_line_errors(change, message):
    raw = _raw()
    for key, value in change.items():
        raw[key] = {**raw["falsify"], **value} if key == "falsify" else value
    with pytest.raises(ConfigError, match=message):
        parse_falsify_spec(raw)


def test_the_ascent_direction_is_the_surrogates_gradient():
    spec = parse_falsify_spec(_raw())
    grad_fn, dtype = _gradient_function(spec)
    # two starts, the shape falsify's ascent flies (its compiled program is this one)
    u = jnp.asarray([[0.3, 0.6], [0.8, 0.2]], dtype)
    J, g = grad_fn(u)
    h = 1e-5
    for i in range(2):
        e = np.zeros((2, 2))
        e[:, i] = h
        fd = (grad_fn(u + e)[0] - grad_fn(u - e)[0]) / (2 * h)
        for row in range(2):
            np.testing.assert_allclose(
                float(g[row, i]), float(fd[row]), rtol=1e-4, atol=1e-9, err_msg=f"{row}, {i}"
            )


def test_methods_spend_equal_budgets_and_the_worst_replays_alone(tmp_path):
    spec = parse_falsify_spec(_raw())
    df = falsify(spec, progress=lambda line: None)
    assert set(df["method"]) == {"montecarlo", "gradient", "cmaes"}
    assert set(df["rollouts"]) == {16}  # every run of every method
    assert df.groupby("method")["repeat"].unique().map(list).to_dict() == {
        m: [0, 1] for m in ("montecarlo", "gradient", "cmaes")
    }
    # the outcome columns are what the summary counts, per method
    for _, g in df.groupby("method"):
        counted = outcomes(g, spec.sweep.report.tolerance, spec.sweep.report.position_tolerance)
        for name in ("converged", "diverged", "lost", "unsettled"):
            assert (g["outcome"] == name).sum() == counted[name]
        assert (g["converged"] == (g["outcome"] == "converged")).all()
        assert g["lost"].isna().all() and g["t_lost"].isna().all()  # attitude: never lost
    # the box is respected and every kept row is scored with the true law
    assert df["plant.m"].between(0.35, 0.65).all()
    assert df["disturbance.fz.const"].between(-1.0, 1.0).all()
    worst = df.loc[df["J"].idxmax()]
    again = replay(spec, worst, record=True)  # recorded as the report replays it: one program
    J = float(np.asarray(score(again, spec.weights, spec.diverged_penalty, spec.sweep.settings.T)))
    assert J == pytest.approx(float(worst["J"]), rel=1e-6)
    path = write_report(spec, df, str(tmp_path / "out"))
    text = open(path).read()
    assert "jaxquad simulate --controller st-equivalent" in text
    assert "2 run(s) of each" in text and "over 2 paired runs" in text
    assert {"worst.parquet", "worst.png", "summary.md"} <= set(os.listdir(tmp_path / "out"))


def test_a_gust_box_runs_with_the_wind_on_and_its_gradient_is_finite():
    # deterministic wind in the box: the wind's part of the loop needs the variant's key
    raw = _raw()
    raw["box"] = {
        "wind.gust.z.amp": {"low": -3.0, "high": 3.0},
        "wind.mean.z": {"low": 0, "high": 5},  # vertical: the attitude loop feels it
    }
    raw["fixed"] = {"wind.gust.z.start": 0.1, "wind.gust.z.duration": 0.1}
    spec = parse_falsify_spec(raw)
    assert spec.sweep.settings.wind
    grad_fn, dtype = _gradient_function(spec)
    J, g = grad_fn(jnp.asarray([[0.2, 0.5], [0.9, 0.1]], dtype))
    assert np.all(np.isfinite(np.asarray(g))) and np.any(np.asarray(g) != 0)


def _runs(gradient, montecarlo, cmaes=None):
    """A falsify table with one kept row per run: each run's worst J per method."""
    rows = [("gradient", r, j) for r, j in enumerate(gradient)]
    rows += [("montecarlo", r, j) for r, j in enumerate(montecarlo)]
    rows += [("cmaes", r, j) for r, j in enumerate(cmaes or [])]
    return pd.DataFrame(rows, columns=["method", "repeat", "J"])


def test_the_gradient_against_monte_carlo_is_judged_over_the_runs():
    noise = np.random.default_rng(3).normal(0.0, 0.01, size=8)
    mc = 0.7 + noise
    (line,) = _verdict(_runs(1.2 * mc, mc))
    assert "8 run(s) of each" in line and "over 8 paired runs" in line
    assert "in 8 of 8 runs" in line and line.endswith("**better: it finds worse cases**")
    # as often above as below, by as much as the runs vary: the interval covers 1
    (line,) = _verdict(_runs(mc + np.where(np.arange(8) % 2 == 0, 0.05, -0.05), mc))
    assert "in 4 of 8 runs" in line and line.endswith("**not distinguishable**")
    (line,) = _verdict(_runs(0.8 * mc, mc))
    assert line.endswith("**worse: it finds milder worst cases**")
    # one run: no interval, never a verdict either way
    (line,) = _verdict(_runs([0.9], [0.7]))
    assert "one run: no interval" in line and line.endswith("**not distinguishable**")
    lines = _verdict(_runs(mc, mc, cmaes=list(1.5 * mc)))
    assert lines[-1].startswith("* CMA-ES against the gradient") and "better" in lines[-1]


def test_the_printed_replay_line_of_a_crazyflie_falsification_flies_its_worst_row(tmp_path, capsys):
    import json
    import shlex

    from jaxquad.cli import main

    raw = {**_raw(repeats=1), "vehicle": "crazyflie", "falsify": {**_raw()["falsify"]}}
    raw["falsify"]["repeats"] = 1
    spec = parse_falsify_spec(raw)
    df = falsify(spec, methods=["montecarlo"], progress=lambda line: None)
    text = open(write_report(spec, df, str(tmp_path / "out"))).read()
    line = text.split("```\n")[1].strip()
    assert line.startswith("jaxquad simulate --vehicle crazyflie ")
    worst = df.loc[df["J"].idxmax()]
    capsys.readouterr()
    main([*shlex.split(line)[1:], "--json"])
    got = json.loads(capsys.readouterr().out)["metrics"]
    for ch, name in (("z", "ITAE"), ("phi", "ITAE"), ("z", "ISE")):
        assert got[ch][name] == pytest.approx(float(worst[f"{ch}.{name}"]), rel=1e-6)
