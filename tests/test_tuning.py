"""Tuning: gradients against finite differences, vmap of gradients, NaN-free at sigma = 0,
a small run that lowers the objective reproducibly, and tuning as a study (run flags,
history.parquet, resume to the same gains)."""

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pandas as pd
import pytest
from tiny_tuning import interrupt_at, stand_in_comparison, tiny_tune_raw

from jaxquad.errors import ConfigError
from jaxquad.runs import tune as tuning
from jaxquad.spec.optimiser import build_optimiser
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.spec.tune_run import run_flags
from jaxquad.tuning.loop import tune
from jaxquad.tuning.objective import (
    draw_plants,
    evaluate,
    evaluate_per_plant,
    initial_log_gains,
    make_objective,
    random_search,
    stability_deficit,
)
from jaxquad.tuning.record import tune_identity


def _spec(**over):
    raw = tiny_tune_raw()
    for k, v in over.items():
        raw[k] = v
    raw["tune"].setdefault("method", "gradient")  # this file tests the gradient loop
    return parse_tune_spec(raw)


def _objective(spec, smooth=True):
    settings = dataclasses.replace(spec.sweep.settings, smooth=smooth)
    return make_objective(spec, settings)


_TINY_VALUE_AND_GRAD = {}


def _tiny_value_and_grad():
    """``jax.jit(jax.value_and_grad(...))`` of the tiny spec's smooth objective on all local
    devices, built once: the finite-difference test and the split-over-devices test (3
    plants, the mean) fly the same program, compiled once (~15 s on 2 cores)."""
    if not _TINY_VALUE_AND_GRAD:
        _TINY_VALUE_AND_GRAD["f"] = jax.jit(jax.value_and_grad(_objective(_spec())))
    return _TINY_VALUE_AND_GRAD["f"]


# ------------------------------------------------------------------ the tuner's runs
# These tests fly the tuner itself and share its compiled programs (kept by what they
# compute), so they come first in the file, together: a file starts with the fewest
# programs in memory (tests/conftest.py clears them between files past its limit), so the
# clear past its in-file limit falls after them, among tests that compile their own.
def test_small_tuning_run_lowers_the_true_objective_is_reproducible_and_writes_the_folder(
    tmp_path,
):
    from jaxquad.runs.tune import run_tuning

    spec = _spec()
    lines = []
    # b first: the tuner's programs are compiled before a's wall clock starts, so the CMA-ES
    # row given a's wall time (twice, --seeds 2) searches for the run's seconds, not for the
    # compilation's
    b = tune(spec, progress=None)
    a, held = run_tuning(spec, str(tmp_path), progress=lines.append, seeds=2)
    np.testing.assert_array_equal(a.gains, b.gains)
    plants = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
    before, after = evaluate(spec, np.stack([np.exp(initial_log_gains(spec)), a.gains]), plants)
    assert after < before
    # each iteration: the gradient and the true law on the training plants, then validation
    assert a.rollouts == (2 * spec.sweep.samples + spec.options.validation_plants) * len(a.history)
    # the folder jaxquad tune writes, from the Python API
    assert sorted(os.listdir(tmp_path)) == [
        ".jaxquad.lock",
        "convergence.png",
        "gains.toml",
        "history.parquet",
        "manifest.json",
        "sensitivity.png",
        "summary.md",
        "tune-state.npz",
        "tuning.json",
    ]
    table = pd.read_parquet(tmp_path / "history.parquet")  # a row per iteration and start
    assert list(table["iteration"]) == [h["step"] for h in a.history]
    assert list(table["true_score"]) == [h["true_objective"] for h in a.history]
    assert table["rollouts"].iloc[-1] == a.rollouts and table["wall_s"].iloc[-1] <= a.wall_s
    assert lines[0].startswith("step   0  smooth ")
    assert held.labels[1] == "tuned gains" and held.rollouts[1] == a.rollouts
    summary = (tmp_path / "summary.md").read_text()
    assert "| tuned gains |" in summary and "gradient `smooth` of width eps 0.05 -> 0.01" in summary
    # the baselines beside random search: CMA-ES at the tuner's budget, 3x, 10x and for the
    # tuner's wall time, sep-CMA-ES for the tuner's wall time (a gradient method's goal),
    # TPE at the tuner's budget and 3x
    same, ten = held.rollouts[2], held.rollouts[3]
    assert (same, ten) == (a.rollouts, 10 * a.rollouts)  # a.rollouts is a multiple of 3 plants
    equal, sep_equal = held.rollouts[7], held.rollouts[8]
    assert held.labels[4:] == [
        f"CMA-ES, {same} rollouts",
        f"CMA-ES, {3 * same} rollouts",
        f"CMA-ES, {ten} rollouts",
        f"CMA-ES, equal wall time ({equal} rollouts)",
        f"sep-CMA-ES, equal wall time ({sep_equal} rollouts)",
        f"TPE (optuna), {same} rollouts",
        f"TPE (optuna), {3 * same} rollouts",
    ]
    # each search's budget on the training plants, and a validation batch per new best
    V = spec.options.validation_plants
    budgets = np.array([same, 3 * same, ten, same, 3 * same])
    extra = np.array(held.rollouts[4:7] + held.rollouts[9:11]) - budgets
    assert (extra >= V).all() and (extra % V == 0).all(), extra
    assert len(held.wall_s) == 11 and held.wall_s[1] == a.wall_s and min(held.wall_s[2:]) > 0
    # CMA-ES and sep-CMA-ES given the tuner's wall time stop at the first generation past it
    # (or spent their whole budget of 100x the tuner's on the training plants, with the
    # validation batches on top)
    for row, spent in ((7, equal), (8, sep_equal)):
        curve = held.curves[held.labels[row]]
        assert curve["wall_s"][-1] >= a.wall_s or spent >= 100 * same
        assert all(w < a.wall_s for w in curve["wall_s"][:-1])
    # the gradient's goal, decided by the pair against sep-CMA-ES at equal wall time
    pair = next(p for p in held.paired if p["baseline"] == held.labels[8])
    lo, hi = pair["ci95"]
    head = "Goal met" if hi <= 1.25 else "Goal not met" if lo > 1.25 else "Goal not decided"
    assert held.gradient_goal.startswith(head) and held.gradient_goal in summary
    assert held.wall_target.startswith("Target") and held.wall_target in summary
    assert held.random_search_wall_s == pytest.approx(held.wall_s[2] + held.wall_s[3])
    # every row scored on the same held-out plants with the true law
    sets = np.array(
        [[held.gains[lab][k] for k in held.gains[held.labels[0]]] for lab in held.labels]
    )
    heldout = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)
    np.testing.assert_allclose(evaluate(spec, sets, heldout), held.heldout_objective, rtol=1e-12)
    # the baselines' best gains are no worse than the initial gains on the training plants
    train = evaluate(spec, sets, plants)
    assert np.all(train[4:] <= train[0]), train
    assert held.target.startswith("Target") and held.target in summary
    # judged at 3x: the CMA-ES row budgeted 3x the tuner's, with what it spent (its
    # validation batches included)
    assert held.labels[5] == f"CMA-ES, {3 * same} rollouts"
    assert f" of CMA-ES's {held.rollouts[5]})" in held.target
    assert "| rollouts | wall time [s] |" in summary and "| CMA-ES, " in summary
    # the convergence figure's baselines: best training objective against rollouts, wall time
    cma = held.curves[f"CMA-ES, {same} rollouts"]
    assert cma["rollouts"][-1] == held.rollouts[4]  # its budget and validation batches
    assert len(cma["wall_s"]) == len(cma["objective"])
    assert set(held.curves) == set(held.labels[4:])
    # paired: the tuned gains against every other set on the same held-out plants, the
    # point ratio that of the two reported held-out objectives
    per = np.asarray(held.heldout_per_plant)
    np.testing.assert_allclose(per, evaluate_per_plant(spec, sets, heldout), rtol=1e-12)
    others = [lab for lab in held.labels if lab != "tuned gains"]
    data = json.loads((tmp_path / "tuning.json").read_text())["comparison"]["paired"]
    assert [row["baseline"] for row in data] == others and data == held.paired
    for row in data:
        assert set(row) == {"baseline", "statistic", "ratio", "ci95", "verdict"}
        assert row["statistic"] == "mean" and len(row["ci95"]) == 2
        j = held.labels.index(row["baseline"])
        v = held.heldout_objective
        assert row["ratio"] == pytest.approx(v[1] / v[j], rel=1e-12)
        lo, hi = row["ci95"]
        want = "better" if hi < 1 else "worse" if lo > 1 else "not distinguishable"
        assert lo <= row["ratio"] <= hi and row["verdict"] == want
        assert f"| {row['baseline']} | {row['ratio']:.4g} | {lo:.4g}-{hi:.4g} |" in summary
    # --seeds 2: every search twice, the row the first seed; the second seed of random
    # search at the tuner's budget found again independently
    assert held.seeds == 2 and set(held.seed_spread) == set(held.labels[2:])  # gradient: no draw
    for lab, values in held.seed_spread.items():
        assert len(values) == 2 and values[0] == held.heldout_objective[held.labels.index(lab)]
    from jaxquad.tuning.heldout import SEED_STRIDE

    g, _ = random_search(spec, same // 3, plants, seed=spec.sweep.seed + 7 + SEED_STRIDE)
    again = evaluate(spec, g[None], heldout)[0]
    assert held.seed_spread[held.labels[2]][1] == pytest.approx(again, rel=1e-12)
    spread = held.seed_spread[held.labels[2]]
    assert f"| 2 seeds: {min(spread):.5g}-{max(spread):.5g} (median" in summary
    assert "| - |" in summary.split("| tuned gains |")[1].split("\n")[0]  # deterministic


def test_backtracking_retries_a_rejected_step_shorter_from_the_best_iterate():
    # A learning rate this large overshoots, so some steps are rejected by the true law.
    spec = _spec(
        tune={
            "channels": ["z", "phi"],
            "gains": ["lambda", "alpha"],
            "steps": 8,
            "learning_rate": 3.0,
            "statistic": "mean",
            "eps_start": 0.05,
            "eps_end": 0.01,
            "patience": 8,
            "backtrack": True,
            "resample": False,
        }
    )
    res = tune(spec, progress=None)
    logs = [np.log(np.asarray(h["gains"])) for h in res.history]
    trues = [h["true_objective"] for h in res.history]
    best, best_log, rejected = np.inf, None, 0
    for k in range(len(trues) - 1):
        if trues[k] < best:
            best, best_log = trues[k], logs[k]
        elif best_log is not None:
            rejected += 1
            # the retry lies on the segment from the best iterate to the rejected one, at
            # backtrack_factor of its length
            np.testing.assert_allclose(
                logs[k + 1] - best_log,
                spec.options.backtrack_factor * (logs[k] - best_log),
                rtol=1e-6,
                atol=1e-9,
            )
    assert rejected >= 1
    plants = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
    before, after = evaluate(spec, np.stack([np.exp(initial_log_gains(spec)), res.gains]), plants)
    assert after <= before
    # the result is the iterate the true law judged best
    np.testing.assert_allclose(res.gains, res.history[int(np.argmin(trues))]["gains"], rtol=1e-12)


# ------------------------------------------------------------------ tuning as a study
# The run flags (steps, plants, baselines) checked before anything compiles and in the
# folder's identity, history.parquet, and a tuning interrupted midway that resumes to the
# same gains and history bit for bit: the real tuner on the tiny spec's shapes (here, to
# share this file's compiled programs), the held-out comparison replaced by a stand-in
# (the small tuning run above runs the real one).
@pytest.fixture
def no_compare(monkeypatch):
    monkeypatch.setattr(tuning, "compare", stand_in_comparison)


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
    # --seeds: another run only when not 1
    assert tune_identity(spec, seeds=1) == plain
    two = tune_identity(spec, seeds=2)
    assert two["flags"] == {"seeds": 2} and two["spec_sha256"] != plain["spec_sha256"]
    with pytest.raises(ConfigError, match="^seeds=: value 0 is out of range"):
        tuning.run_tuning(spec, str(tmp_path / "out"), progress=None, seeds=0)
    cma = tune_identity(spec, baselines="cmaes")["spec_sha256"]
    assert cma not in (plain["spec_sha256"], tune_identity(spec, baselines=False)["spec_sha256"])


def test_an_interrupted_tuning_resumes_to_the_same_gains_and_history(tmp_path, no_compare):
    spec = parse_tune_spec(tiny_tune_raw(backtrack=True, resample=True))
    kw = dict(steps=4, baselines="none", report=False)
    whole, _ = tuning.run_tuning(spec, str(tmp_path / "whole"), progress=None, **kw)
    out = str(tmp_path / "cut")
    with pytest.raises(KeyboardInterrupt):  # killed in iteration 2, after 0 and 1 were saved
        tuning.run_tuning(spec, out, progress=interrupt_at(2), **kw)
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
    # 2 x 3 training plants and 3 validation plants a step
    assert list(table["rollouts"]) == [9 * (k + 1) for k in range(3)]
    assert table["val_score"].notna().all() and (table["masked"] == 0).all()
    assert {"objective", "true_score", "wall_s"} <= set(table.columns)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["identity"]["flags"] == {"steps": 3, "plants": 3}
    assert "history.parquet" in manifest["files"] and (out / "convergence.png").exists()
    assert main(["tune", str(path), "--steps", "0", "--out", str(tmp_path / "x")]) == 2
    assert "--steps: value 0 is out of range" in capsys.readouterr().err
    assert main(["tune", str(path), "--seeds", "0", "--out", str(tmp_path / "y")]) == 2
    assert "--seeds: value 0 is out of range; allowed: integer 1 .. 100" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()  # refused before OUT was touched


# ------------------------------------------------------------------ the objective and its parts


def test_gradient_matches_central_finite_differences_on_the_smooth_law():
    spec = _spec()
    f = _tiny_value_and_grad()
    plants = {k: jnp.asarray(v) for k, v in draw_plants(spec, 3, 0).items()}
    theta = jnp.asarray(initial_log_gains(spec))
    eps = jnp.asarray(0.05)
    _, g = f(theta, plants, eps)
    h = 1e-5
    for i in range(theta.shape[0]):
        e = jnp.zeros_like(theta).at[i].set(h)
        fd = (f(theta + e, plants, eps)[0] - f(theta - e, plants, eps)[0]) / (2 * h)
        assert float(g[i]) == pytest.approx(float(fd), rel=1e-4, abs=1e-10), i


def test_vmap_of_the_gradient_over_plants_equals_per_plant_gradients():
    spec = _spec()
    f = _objective(spec)
    plants = draw_plants(spec, 3, 1)
    theta = jnp.asarray(initial_log_gains(spec))
    eps = jnp.asarray(0.05)

    def per_plant(th, m):
        return f(th, {"plant.m": m[None]}, eps)

    # jitted: one plant is one device, where the objective is not jitted itself, and an
    # unjitted grad re-traces the rollout's scan and compiles it anew at every call
    # (~13 s and ~300 MB each; benchmarks/README.md, item 22)
    batched = jax.jit(jax.vmap(jax.grad(per_plant), in_axes=(None, 0)))(
        theta, jnp.asarray(plants["plant.m"])
    )
    single_grad = jax.jit(jax.grad(per_plant))
    for i, m in enumerate(plants["plant.m"]):
        single = single_grad(theta, jnp.asarray(m))
        np.testing.assert_allclose(batched[i], single, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("n_plants, statistic", [(3, "mean"), (8, "cvar")])
def test_objective_split_over_devices_equals_one_device(n_plants, statistic):
    # the suite runs with 4 CPU devices: 3 plants are padded to 4 (a padding row leaking into
    # the mean would change it), 8 split evenly (CVaR); value and gradient must equal the
    # one-device computation
    if len(jax.local_devices()) < 4:
        pytest.skip("needs the suite's 4 forced CPU devices (XLA_FLAGS overridden)")
    # the tiny spec's tune table (z and phi, lambda and alpha, the mean), its statistic set
    tune = tiny_tune_raw()["tune"]
    spec = _spec(tune={**tune, "statistic": statistic, "cvar_level": 0.5})
    settings = dataclasses.replace(spec.sweep.settings, smooth=True)
    plants = {k: jnp.asarray(v) for k, v in draw_plants(spec, n_plants, 2).items()}
    theta = jnp.asarray(initial_log_gains(spec))
    eps = jnp.asarray(0.05)
    # jitted, as the tuner calls them (the one-device objective is not jitted itself); the
    # mean's on all devices is the finite-difference test's program (the tiny spec's)
    v1, g1 = jax.jit(jax.value_and_grad(make_objective(spec, settings, devices=1)))(
        theta, plants, eps
    )
    if statistic == "mean":
        all_devices = _tiny_value_and_grad()
    else:
        all_devices = jax.jit(jax.value_and_grad(make_objective(spec, settings)))
    v4, g4 = all_devices(theta, plants, eps)
    np.testing.assert_allclose(v4, v1, rtol=1e-12)
    np.testing.assert_allclose(g4, g1, rtol=1e-10, atol=1e-14)
    sets = np.exp(np.stack([initial_log_gains(spec), initial_log_gains(spec) + 0.3]))
    np.testing.assert_allclose(
        evaluate(spec, sets, plants), evaluate(spec, sets, plants, devices=1), rtol=1e-12
    )


@pytest.mark.parametrize("smooth", [True, False])
def test_gradient_is_finite_when_sigma_starts_at_zero(smooth):
    # hover at the starting altitude, level: e = de = 0, so sigma = 0 in every channel
    spec = _spec(reference="hover", fixed={"ref.z": 0.0})
    f = _objective(spec, smooth=smooth)
    plants = {k: jnp.asarray(v) for k, v in draw_plants(spec, 3, 0).items()}
    g = jax.grad(f)(jnp.asarray(initial_log_gains(spec)), plants, jnp.asarray(0.05))
    assert np.all(np.isfinite(np.asarray(g)))


def test_bad_tuning_specs_name_the_key():
    with pytest.raises(ConfigError, match=r"\[tune\] gains: unknown gain 'beta'"):
        _spec(tune={"gains": ["beta"]})
    with pytest.raises(ConfigError, match=r"\[objective.z\] ITTE: unknown index"):
        _spec(objective={"z": {"ITTE": 1.0}})
    with pytest.raises(ConfigError, match=r"\[tune\] statistic"):
        _spec(tune={"statistic": "median"})


def test_straight_through_gradient_flies_the_true_law_and_stays_finite():
    spec = _spec(law="paper", tune={"channels": ["z", "phi"], "gradient": "straight-through"})
    true = _objective(spec, smooth=False)
    ste = _objective(spec, smooth="straight-through")
    plants = {k: jnp.asarray(v) for k, v in draw_plants(spec, 3, 0).items()}
    theta = jnp.asarray(initial_log_gains(spec))
    eps = jnp.asarray(0.01)
    value, grad = jax.value_and_grad(ste)(theta, plants, eps)
    assert float(value) == float(true(theta, plants, eps))  # the true law
    assert np.all(np.isfinite(np.asarray(grad))) and float(jnp.abs(grad).max()) > 0


# Targets: the reductions against Table I that the single-start gradient's gains (`--method
# gradient` on these specs) reach in this check, -81.4 % and -98.6 %: the shipped gains,
# found by the default method, must do at least as well.
@pytest.mark.parametrize("name, target", [("tune_equivalent", 0.814), ("tune_paper", 0.986)])
def test_shipped_tuned_gains_hold_in_the_independent_simulator(name, target):
    """The gains in reports/tuning/ flown by benchmarks/baseline_numpy.py (written from the
    spec, not from jaxquad) on plants neither the tuner nor its held-out set saw."""
    import math
    import os
    import sys
    import tomllib

    root = os.path.dirname(os.path.dirname(__file__))
    sys.path.insert(0, os.path.join(root, "benchmarks"))
    import baseline_numpy as bn

    from jaxquad.spec.tune import load_tune_spec

    spec = load_tune_spec(os.path.join(root, "sweeps", f"{name}.toml"))
    with open(os.path.join(root, "reports", "tuning", name, "gains.toml"), "rb") as fh:
        tuned = tomllib.load(fh)
    n = 24
    rng = np.random.default_rng(31337)
    plant = dict(bn.TABLE_II)
    for k in ("m", "k1", "k2", "k3"):  # +/-30 %, as in the spec
        plant[k] = np.tile(bn.TABLE_II[k] * rng.uniform(0.7, 1.3, n), 2)

    # the first n variants fly Table I gains (c = 3), the next n the tuned gains
    def two(a, b):
        return np.r_[np.full(n, a), np.full(n, b)]

    gains = {
        ch: (
            two(bn.TABLE_I[ch][0], tuned[ch]["lambda"]),
            two(bn.TABLE_I[ch][1], tuned[ch]["alpha"]),
        )
        for ch in bn.CH
    }
    slope = {ch: two(3.0, tuned[ch]["c"]) for ch in bn.CH}
    out = bn.simulate(
        plant,
        gains=gains,
        c=slope,
        T=spec.sweep.settings.T,
        dt=spec.sweep.settings.dt,
        law=spec.sweep.settings.controller,
    )
    J = sum(w * out[f"{ch}.{t}"] for ch, terms in spec.weights.items() for t, w in terms.items())
    J = np.where(out["diverged"], spec.options.diverged_penalty, 0.0) + np.nan_to_num(J, nan=0.0)
    k = max(1, math.ceil((1 - spec.options.cvar_level) * n))
    cvar = [np.mean(np.sort(J[i * n : (i + 1) * n])[n - k :]) for i in range(2)]
    assert cvar[1] <= (1 - target) * cvar[0], cvar


def test_stability_deficit_is_zero_exactly_where_condition_3_4_holds():
    from jaxquad.physics.params import ChannelGains
    from jaxquad.stability.a_posteriori import StabilityAccumulator, condition

    rng = np.random.default_rng(5)
    n = 4000
    acc = StabilityAccumulator(
        max_dh=rng.uniform(0, 5, n),
        max_dk=rng.uniform(0, 0.2, n),
        max_h_over_k=rng.uniform(0, 3, n),
        min_k=rng.uniform(0.2, 1.0, n),
        max_k=rng.uniform(1.0, 2.0, n),
    )
    u_max = np.where(rng.uniform(size=n) < 0.5, np.inf, rng.uniform(1, 20, n))
    lam, alpha = np.exp(rng.uniform(-1, 5, n)), np.exp(rng.uniform(-2, 4, n))
    gains = ChannelGains(lam=lam, alpha=alpha, c=np.ones(n), u_max=u_max)
    deficit = np.asarray(stability_deficit(acc, gains, 0.5))
    holds = condition(*acc[:3], acc.min_k, acc.max_k, lam, alpha, u_max, 0.5)["holds"]
    assert holds.any() and (~holds).any()
    assert np.all(deficit >= 0)
    # where it holds the deficit is 0; where not, positive (up to the q < 1 edge and float ties)
    np.testing.assert_array_equal(deficit[holds], 0.0)
    assert np.mean(deficit[~holds] > 0) > 0.99


def test_stability_penalty_moves_the_gains_towards_condition_3_4():
    # equivalent law with +/-20 % mass: alpha_z = 0.01 leaves K_m alpha far below C, so (3.4)
    # fails; a heavy penalty on its deficit must raise alpha and shrink the deficit. alpha
    # alone is tuned: lambda's gradient starts at ~1e-3 (alpha's: 100) and its sign is not
    # robust: one device and four (runs differing by 1e-9 after two steps, from different
    # compiled batch widths) ended at lambda = 469 and 1500, as Adam's normalised steps move
    # it by a whole log-unit whatever the gradient's size
    spec = _spec(
        T=0.3,
        fixed={"gains.z.alpha": 0.01},
        tune={
            "channels": ["z"],
            "gains": ["alpha"],
            "steps": 5,
            "learning_rate": 1.0,
            "statistic": "mean",
            "eps_start": 0.05,
            "eps_end": 0.05,
            "patience": 5,
            "stability_weight": 100.0,
            "resample": False,
        },
        objective={"z": {"ITAE": 1.0}},
    )
    from jaxquad.physics.param_keys import with_values
    from jaxquad.sim.batch import simulate_batch

    res = tune(spec, progress=None)
    plants = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)

    def deficit(g):
        ov = {k: np.full(spec.sweep.samples, g[i]) for i, k in enumerate(spec.keys)}
        ov.update(plants)
        r = simulate_batch(ov, spec.sweep.base, spec.settings)
        return float(
            np.mean(
                stability_deficit(
                    r.stability.z,
                    with_values(spec.sweep.base, ov).gains.z,
                    spec.settings.stability_q,
                )
            )
        )

    g0 = np.exp(initial_log_gains(spec))
    before, after = deficit(g0), deficit(res.gains)
    assert res.gains[0] > 10 * g0[0]  # alpha went up
    assert before > 2 and after < before - 1  # log units: C / (K_m alpha) fell by e or more


def test_any_optax_chain_is_configurable_and_bad_ones_name_the_transform():
    chain = [
        {"transform": "clip_by_global_norm", "max_norm": 1.0},
        {"transform": "add_decayed_weights", "weight_decay": 1e-4},
        {"transform": "adam", "learning_rate": 0.05, "b1": 0.8},
    ]
    spec = _spec(tune={"chain": chain})
    opt = build_optimiser(spec.options)
    # the chain behaves as the same optax chain built by hand, acting on the log-gains in
    # units of ln(box): gradient times L in, parameters divided by L, update times L out
    ref = optax.chain(
        optax.clip_by_global_norm(1.0), optax.add_decayed_weights(1e-4), optax.adam(0.05, b1=0.8)
    )
    L = np.log(spec.options.random_search_box)
    g, p = jnp.asarray([3.0, -4.0]), jnp.asarray([0.5, 2.0])
    with jax.numpy_dtype_promotion("standard"):  # optax mixes its int32 count with floats
        u1, _ = opt.update(g, opt.init(p), p)
        u2, _ = ref.update(L * g, ref.init(p / L), p / L)
    np.testing.assert_allclose(u1, L * u2, rtol=1e-12)
    with pytest.raises(ConfigError, match=r"chain\[1\] transform: unknown optax transform 'adamm'"):
        _spec(tune={"chain": [chain[0], {"transform": "adamm"}]})
    with pytest.raises(ConfigError, match=r"chain\[0\] adam: bad arguments"):
        _spec(tune={"chain": [{"transform": "adam", "learning_rat": 0.1}]})


@pytest.mark.parametrize("box", [3.0, 30.0])
def test_learning_rate_and_clip_are_in_units_of_the_box(box):
    # Adam's first step is lr * sign(g) per coordinate (closed form, up to its eps); in box
    # units it moves each log-gain by lr * ln(box), whatever the gradient's size, and the
    # clipping norm is applied to the gradient in box units, ln(box) * dJ/dtheta
    spec = _spec(tune={"learning_rate": 0.2, "clip": 1.0, "random_search_box": box})
    opt = build_optimiser(spec.options)
    L = np.log(box)
    g, p = jnp.asarray([0.3, -40.0]), jnp.asarray([0.5, 2.0])
    with jax.numpy_dtype_promotion("standard"):
        u, _ = opt.update(g, opt.init(p), p)
    np.testing.assert_allclose(u, -0.2 * L * np.sign(g), rtol=1e-4)
    # plain gradient descent: du = -lr * clip(L g), so theta moves by L * du
    sgd = build_optimiser(
        _spec(
            tune={"optimizer": "sgd", "learning_rate": 0.5, "clip": 1.0, "random_search_box": box}
        ).options
    )
    for scale, norm in [(1e-3, 0.5 * L * L * 1e-3 * np.hypot(3, 4)), (10.0, 0.5 * L)]:
        gs = scale * jnp.asarray([3.0, -4.0])
        with jax.numpy_dtype_promotion("standard"):
            us, _ = sgd.update(gs, sgd.init(p), p)
        assert float(optax.tree.norm(us)) == pytest.approx(norm, rel=1e-6)


def test_stability_deficit_of_a_run_that_never_updated_its_bounds_is_zero_not_nan():
    from jaxquad.physics.params import ChannelGains
    from jaxquad.stability.a_posteriori import init_accumulator

    acc = init_accumulator(jnp.float64)  # as left by a run that failed at t = 0
    g = ChannelGains(
        lam=jnp.asarray(10.0), alpha=jnp.asarray(2.0), c=jnp.asarray(3.0), u_max=jnp.asarray(np.inf)
    )
    assert float(stability_deficit(acc, g, 0.5)) == 0.0
    grad = jax.grad(lambda a: stability_deficit(acc, dataclasses.replace(g, alpha=a), 0.5))(2.0)
    assert np.isfinite(float(grad))


def test_condition_table_and_stability_penalty_agree_on_random_accumulators():
    # the table columns (numpy, float64) and the tuning penalty (jax.numpy) share the formulas
    # of jaxquad.stability.condition: where (3.4)'s alpha part holds, the penalty is the log
    # shortfall of lambda against the table's lambda_min; where it fails, the log of
    # C / (K_m alpha) with the table's C (plus q - 1 when q > 1)
    from jaxquad.physics.params import ChannelGains
    from jaxquad.stability.a_posteriori import StabilityAccumulator, condition

    rng = np.random.default_rng(17)
    n = 64
    acc = StabilityAccumulator(
        max_dh=rng.uniform(0, 5, n),
        max_dk=np.where(rng.uniform(size=n) < 0.25, 0.0, rng.uniform(0, 0.2, n)),
        max_h_over_k=rng.uniform(0, 3, n),
        min_k=rng.uniform(0.2, 1.0, n),
        max_k=rng.uniform(1.0, 2.0, n),
    )
    u_max = np.where(rng.uniform(size=n) < 0.5, np.inf, rng.uniform(1, 20, n))
    lam, alpha = np.exp(rng.uniform(-1, 5, n)), np.exp(rng.uniform(-2, 4, n))
    table = condition(*acc[:3], acc.min_k, acc.max_k, lam, alpha, u_max, 0.5)
    gains = ChannelGains(lam=lam, alpha=alpha, c=np.ones(n), u_max=u_max)
    deficit = np.asarray(
        stability_deficit(StabilityAccumulator(*map(jnp.asarray, acc)), gains, 0.5)
    )
    q, C = table["q"], table["C"]
    drive = acc.min_k * alpha
    alpha_ok = drive > C
    assert alpha_ok.any() and (~alpha_ok).any() and (q > 1).any()
    with np.errstate(invalid="ignore"):  # lambda_min < 0 where q > 1
        lam_part = np.maximum(np.log(table["lambda_min"]) - np.log(lam), 0.0)
    where = alpha_ok & (q < 0.999)  # the penalty caps q at 0.999 in lambda_min
    np.testing.assert_allclose(deficit[where], lam_part[where], rtol=1e-12, atol=1e-15)
    expected = np.log(C) - np.log(drive) + np.maximum(q - 1, 0.0)
    np.testing.assert_allclose(deficit[~alpha_ok], expected[~alpha_ok], rtol=1e-12)


def test_tune_options_are_typed_and_keep_the_toml_defaults():
    from jaxquad.spec.tune_options import TUNE_DEFAULTS, Gradient, Statistic, TuneOptions

    spec = _spec(tune={"gradient": "straight-through", "statistic": "mean"})
    assert spec.options.gradient is Gradient.STRAIGHT_THROUGH
    assert spec.options.gradient.settings_smooth == "straight-through"
    assert spec.options.statistic is Statistic.MEAN
    assert list(TUNE_DEFAULTS) == [
        "channels", "gains", "outer_gains", "steps", "optimizer", "learning_rate", "clip", "resample",
        "statistic", "cvar_level", "eps_start", "eps_end", "patience", "min_improvement",
        "diverged_penalty", "random_search_box", "init_candidates", "stability_weight",
        "gradient", "backtrack", "backtrack_factor", "chain", "adversary", "method", "starts",
        "global_rollouts", "global_patience", "sensitivities", "validation_plants",
        "validation_seed",
    ]  # fmt: skip
    default = TuneOptions.from_table({})
    assert default == TuneOptions() and default.gradient is Gradient.SMOOTH
    assert default.method == "sep-cmaes" and default.starts == 8
    assert default.channels == ("z", "phi", "theta", "psi") and default.cvar_level == 0.8
    with pytest.raises(dataclasses.FrozenInstanceError):
        default.steps = 3
    with pytest.raises(
        ConfigError,
        match=r"\[tune\] gradient: unknown value 'exact'; allowed: smooth, straight-through",
    ):
        _spec(tune={"gradient": "exact"})
    with pytest.raises(
        ConfigError, match=r"\[tune\] steps: value 0 is out of range; allowed: integer 1 .. 100_000"
    ):
        _spec(tune={"steps": 0})
    with pytest.raises(ConfigError, match=r"\[tune\] resample: value 'yes' is not a boolean"):
        _spec(tune={"resample": "yes"})
    with pytest.raises(ConfigError, match=r"\[tune\] diverged_penalty: value -1 is out of range"):
        _spec(tune={"diverged_penalty": -1})


def test_the_engine_does_not_import_matplotlib():
    import subprocess
    import sys

    code = (
        "import sys, jaxquad.runs.tune, jaxquad.tuning.heldout, jaxquad.tuning.objective, "
        "jaxquad.spec.tune; print('matplotlib' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip() == "False", proc.stderr


def _pair(lo: float, hi: float, ratio: float):
    """A hand-made paired comparison tuned / other over 64 plants, its verdict judged."""
    from jaxquad.paired import Paired, judge

    return Paired("other", "mean", ratio, (lo, hi), judge(lo, hi), 64)


def test_the_verdict_says_plainly_when_the_tuner_did_not_pay_off():
    import os

    import numpy as np

    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.tuning.heldout import verdict

    better, covers, worse = _pair(0.1, 0.5, 0.2), _pair(0.95, 1.05, 1.01), _pair(1.05, 1.2, 1.1)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    shipped = load_tune_spec(os.path.join(root, "sweeps", "tune_equivalent.toml"))
    searched = verdict(shipped, np.array([1.0, 1.1, 0.5, 0.1]), (worse, worse))  # its method
    assert 'try a larger global_rollouts (here 6400), method = "cmaes"' in searched[0]
    assert "backtrack" not in searched[0] and "learning_rate" not in searched[0]
    from jaxquad.spec.tune_options import Method

    options = dataclasses.replace(shipped.options, method=Method.GRADIENT)
    spec = dataclasses.replace(shipped, options=options)
    assert verdict(spec, np.array([1.0, 0.2, 0.5, 0.1]), (better, better)) == []
    worse_both = verdict(spec, np.array([1.0, 1.1, 0.5, 0.1]), (worse, worse))
    assert len(worse_both) == 2
    assert worse_both[0].startswith("The tuner did not improve on the initial gains")
    assert "are worse than them" in worse_both[0] and "+10.0%" in worse_both[0]
    assert 'try gradient = "straight-through"' in worse_both[0]
    assert worse_both[1].startswith("Random search with the same rollout budget did better")
    beaten = verdict(spec, np.array([1.0, 0.6, 0.5, 0.1]), (better, worse))
    assert len(beaten) == 1 and "backtrack = true" in beaten[0]
    # the same numbers whose intervals cover 1: not distinguishable, never ranked
    noise = verdict(spec, np.array([1.0, 0.998, 0.997, 0.1]), (covers, covers))
    assert "are not distinguishable from them" in noise[0] and "did better" not in noise[1]
    assert noise[1].startswith("The tuned gains are not distinguishable from random search")
    assert "(95 % CI 0.95-1.05 over 64 plants): not distinguishable" in noise[1]
