"""Tuning as a study: the run flags (steps, plants, baselines) checked before anything
compiles and in the folder's identity, history.parquet with a row per iteration and start,
and a tuning interrupted midway that resumes to the same gains and history bit for bit.

The tuner is the real one on tests/tiny_tuning.py's spec (its compiled shapes: 3 plants);
the held-out comparison is replaced by a stand-in (tests/test_tuning.py runs the real one)."""

import json
import os

import numpy as np
import pandas as pd
import pytest
from tiny_tuning import tiny_tune_raw

from jaxquad.errors import ConfigError
from jaxquad.runs import tune as tuning
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.spec.tune_run import run_flags
from jaxquad.tuning.record import tune_identity


def _fake_compare(spec, result, devices=None, baselines=True, progress=None):
    from jaxquad.spec.values import public_key

    gains = dict(zip(map(public_key, spec.keys), map(float, result.gains)))
    return tuning.Comparison(
        labels=["initial gains", "tuned gains"],
        gains={"initial gains": gains, "tuned gains": gains},
        heldout_objective=[2.0, 1.0],
        change_vs_initial=[0.0, -0.5],
        rollouts=[0, result.rollouts],
        stability_holds=None,
        random_search_wall_s=0.0,
        warnings=[],
    )


@pytest.fixture
def no_compare(monkeypatch):
    monkeypatch.setattr(tuning, "compare", _fake_compare)


def test_run_flags_are_checked_first_and_only_a_changed_value_changes_the_identity(tmp_path):
    spec = parse_tune_spec(tiny_tune_raw())
    for kwargs, name in (
        ({"steps": 0}, "steps="),
        ({"plants": 2.5}, "plants="),
        ({"baselines": "tpe"}, "baselines="),
    ):
        with pytest.raises(ConfigError, match=f"^{name}: value"):
            tuning.run_tuning(spec, str(tmp_path / "out"), progress=None, **kwargs)
    assert not os.path.exists(tmp_path / "out")  # refused before OUT was touched
    with pytest.raises(ConfigError, match="^--plants: value 0 is out of range"):
        run_flags(spec, plants=0, cli=True)
    plain = tune_identity(spec)
    assert plain == tune_identity(spec, flags=run_flags(spec, steps=6, plants=3))  # the spec's
    assert plain == tune_identity(spec, baselines="all")
    assert tune_identity(spec, baselines=False) == tune_identity(spec, baselines="none")
    three = tune_identity(spec, flags=run_flags(spec, steps=3))
    assert three["spec_sha256"] != plain["spec_sha256"] and three["flags"] == {"steps": 3}
    assert "flags" not in plain
    cma = tune_identity(spec, baselines="cmaes")["spec_sha256"]
    assert cma not in (plain["spec_sha256"], tune_identity(spec, baselines=False)["spec_sha256"])


def _interrupt_at(step: int):
    def progress(line):
        if line.startswith(f"step {step:3d} "):
            raise KeyboardInterrupt

    return progress


def test_an_interrupted_tuning_resumes_to_the_same_gains_and_history(tmp_path, no_compare):
    spec = parse_tune_spec(tiny_tune_raw(backtrack=True, resample=True))
    kw = dict(steps=4, baselines="none", report=False)
    whole, _ = tuning.run_tuning(spec, str(tmp_path / "whole"), progress=None, **kw)
    out = str(tmp_path / "cut")
    with pytest.raises(KeyboardInterrupt):  # killed in iteration 2, after 0 and 1 were saved
        tuning.run_tuning(spec, out, progress=_interrupt_at(2), **kw)
    manifest = json.load(open(os.path.join(out, "manifest.json")))
    assert {"history.parquet", "tune-state.npz"} <= set(manifest["files"])
    assert len(pd.read_parquet(os.path.join(out, "history.parquet"))) == 2
    with pytest.raises(ConfigError, match="use resume=True to continue it"):
        tuning.run_tuning(spec, out, progress=None, **kw)
    with pytest.raises(ConfigError, match="holds a run of a different spec"):  # not steps=4's
        tuning.run_tuning(spec, out, progress=None, resume=True, report=False)
    lines = []
    resumed, _ = tuning.run_tuning(spec, out, progress=lines.append, resume=True, **kw)
    assert lines[0] == "resumed after iteration 1 of 4" and lines[1].startswith("step   2 ")
    np.testing.assert_array_equal(resumed.gains, whole.gains)
    assert resumed.history == whole.history and resumed.rollouts == whole.rollouts
    a = pd.read_parquet(tmp_path / "whole" / "history.parquet")
    b = pd.read_parquet(os.path.join(out, "history.parquet"))
    pd.testing.assert_frame_equal(a.drop(columns="wall_s"), b.drop(columns="wall_s"))
    assert b["wall_s"].is_monotonic_increasing


def _toml(raw: dict) -> str:
    """The tiny spec's mapping as TOML (scalars, lists, tables, inline tables of fields)."""

    def value(v):
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        return json.dumps(v) if not isinstance(v, bool) else str(v).lower()

    lines, tables = [], []
    for k, v in raw.items():
        (tables if isinstance(v, dict) else lines).append((k, v))
    text = [f"{k} = {value(v)}" for k, v in lines]

    def table(name, t):
        text.append(f"[{name}]")
        subs = [(k, v) for k, v in t.items() if isinstance(v, dict)]
        text.extend(f"{k} = {value(v)}" for k, v in t.items() if not isinstance(v, dict))
        for k, v in subs:
            table(f"{name}.{json.dumps(k) if '.' in k else k}", v)

    for k, v in tables:
        table(k, v)
    return "\n".join(text) + "\n"


def test_the_command_line_tune_writes_the_history_with_its_flags(tmp_path, no_compare, capsys):
    from jaxquad.cli import main

    raw = tiny_tune_raw()
    raw["montecarlo"]["samples"] = 2  # --plants 3: the tiny spec's shapes
    path = tmp_path / "t.toml"
    path.write_text(_toml(raw))
    out = tmp_path / "out"
    argv = ["tune", str(path), "--steps", "3", "--plants", "3", "--baselines", "none"]
    assert main([*argv, "--out", str(out)]) == 0
    table = pd.read_parquet(out / "history.parquet")
    assert list(table["iteration"]) == [0, 1, 2] and set(table["start"]) == {0}
    assert list(table.columns[:6]) == [
        "iteration",
        "start",
        "gains.z.lambda",
        "gains.z.alpha",
        "gains.phi.lambda",
        "gains.phi.alpha",
    ]
    assert list(table["rollouts"]) == [6 * (k + 1) for k in range(3)]  # 2 x 3 plants a step
    assert {"objective", "true_score", "wall_s"} <= set(table.columns)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["identity"]["flags"] == {"steps": 3, "plants": 3}
    assert "history.parquet" in manifest["files"] and (out / "convergence.png").exists()
    assert main(["tune", str(path), "--steps", "0", "--out", str(tmp_path / "x")]) == 2
    assert "--steps: value 0 is out of range" in capsys.readouterr().err
