"""jaxquad falsify: the spec's checks, the surrogate gradient against central differences,
equal rollout budgets, and the worst case replayed alone to the same score."""

import os

import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.errors import ConfigError
from jaxquad.reports.falsify import replay, write_report
from jaxquad.studies.falsify import _gradient_function, falsify, score
from jaxquad.studies.falsify_spec import parse_falsify_spec


def _raw(**falsify):
    return {
        "name": "fz",
        "T": 0.3,
        "x64": True,
        "seed": 4,
        # a budget of 16: every batch the methods score fits one 16-row compiled shape
        "falsify": {"budget": 16, "screen": 8, "starts": 2, "learning_rate": 0.2, **falsify},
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
    assert set(df["rollouts"]) == {16}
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
