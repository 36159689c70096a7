"""Min-max tuning ([tune] adversary): the option's checks, the box and the pool, and one
tiny min-max run: its round's plants (inside the box, no better than their seeds, re-flown
alone), its rollouts counted exactly, reproducible by seed and resumable after a kill, and
compared with plain tuning (mean, CVaR) at the same budget."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from tiny_tuning import interrupt_at, stand_in_comparison, tiny_tune_raw

from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import get
from jaxquad.reports.tuning import write_report
from jaxquad.runs import tune as tuning
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.tuning import adversary as minmax
from jaxquad.tuning.adversary import Game, box
from jaxquad.tuning.ascent import projected_ascent
from jaxquad.tuning.heldout import compare
from jaxquad.tuning.loop import tune
from jaxquad.tuning.objective import (
    draw_plants,
    evaluate_per_plant,
)

# (starts = the 3 training plants: the round's true scores reuse the tuner's compiled batch)
ADVERSARY = {"every": 2, "starts": 3, "steps": 2, "learning_rate": 0.3, "keep": 1, "pool": 1}


def _raw(adversary=None, **tune):
    # the shapes of tests/test_tuning.py's tiny spec: 0.3 s, 3 plants, z and phi
    adversary = dict(ADVERSARY) if adversary is None else adversary
    steps = tune.pop("steps", 4)
    return tiny_tune_raw(steps=steps, adversary=adversary, **tune)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"every": 0}, r"adversary.every: value 0 out of range; allowed: integer >= 1"),
        ({"steps": 1.5}, r"adversary.steps: value 1.5 out of range; allowed: integer >= 1"),
        ({"starts": True}, r"adversary.starts: value True out of range"),
        ({"learning_rate": -0.1}, r"adversary.learning_rate: value -0.1 out of range; allowed"),
        (
            {"keep": 4, "pool": 4},
            r"adversary.keep: value 4 out of range; allowed: integer in \[1, ",
        ),
        ({"keep": 2, "pool": 1}, r"adversary.pool: value 1 out of range; allowed: integer >= "),
        ({"starts": 4, "keep": 1}, r"adversary.starts: value 4 .*\[1, samples = 3\]"),
        ({"pool": 3}, r"adversary.pool: value 3 .*samples - 1 = 2\]"),
        ({"rounds": 3}, r"adversary.rounds: unknown key; allowed: every, starts, steps"),
    ],
)
def test_bad_adversary_options_name_the_key_and_the_allowed_range(change, message):
    with pytest.raises(ConfigError, match=r"\[tune\] " + message):
        parse_tune_spec(_raw({**ADVERSARY, **change}))


def test_the_adversary_needs_a_table_a_bounded_box_and_no_backtracking():
    with pytest.raises(ConfigError, match=r"\[tune\] adversary: must be a table"):
        parse_tune_spec(_raw(3))
    with pytest.raises(ConfigError, match=r"\[tune\] adversary: not combined with backtrack"):
        parse_tune_spec(_raw(backtrack=True))
    raw = _raw()
    raw["montecarlo"]["fields"]["plant.m"] = {"dist": "lognormal", "median": 1.0, "sigma": 0.1}
    with pytest.raises(ConfigError, match=r"plant.m: lognormal is unbounded"):
        parse_tune_spec(raw)
    raw = _raw()
    raw["fixed"] = {"wind.turbulence.w20": 5.0}
    with pytest.raises(ConfigError, match=r"\[tune\] adversary: not with turbulence"):
        parse_tune_spec(raw)
    with pytest.raises(ConfigError, match=r"adversary.starts: value 4"):  # the defaults'
        parse_tune_spec(_raw({}))
    assert parse_tune_spec(_raw(None, steps=2)).options.adversary.keep == 1
    raw = _raw()
    del raw["tune"]["adversary"]
    assert parse_tune_spec(raw).options.adversary is None  # off by default


def test_the_box_is_the_fields_supports_and_the_pool_replaces_the_last_rows():
    spec = parse_tune_spec(_raw())
    keys, low, high = box(spec)
    m0 = float(get(spec.sweep.base, "plant.m"))
    assert keys == ("plant.m",)
    np.testing.assert_allclose([low[0], high[0]], [0.8 * m0, 1.2 * m0])
    # nothing compiles until a round runs
    game = Game(spec, dataclasses.replace(spec.settings, smooth=True), None, None, jnp.float64)
    plants = {"plant.m": np.array([0.41, 0.5, 0.59])}
    assert game.batch(plants) is plants  # empty pool
    np.testing.assert_allclose(game.coordinates(plants, [0, 2]), [[0.05], [0.95]])
    game.pool_u = np.array([[1.0]])
    np.testing.assert_allclose(game.batch(plants)["plant.m"], [0.41, 0.5, 1.2 * m0])
    assert [game.due(k) for k in range(4)] == [False, True, False, False]  # not after the last


def test_a_tiny_min_max_run_is_reproducible_counts_every_rollout_and_is_compared(
    tmp_path, monkeypatch
):
    spec = parse_tune_spec(_raw())
    lines, counted = [], []

    def counting(value_and_grad, score, *args):
        # every rollout of the adversary goes through the ascent: count what it flies
        def vg(u):
            counted.append(len(u))
            return value_and_grad(u)

        def sc(u):
            counted.append(len(u))
            return score(u)

        yield from projected_ascent(vg, sc, *args)

    with monkeypatch.context() as m:
        m.setattr(minmax, "projected_ascent", counting)
        a = tune(spec, progress=lines.append)
    # 4 iterations of 3 plants (gradient + true law) and 3 validation plants, and one round
    # (after iteration 1, none after the last) of 3 starts x 2 steps x (gradient + true
    # score), counted exactly
    assert len(a.history) == 4 and len(a.rounds) == 1 and a.rounds[0].step == 1
    assert spec.options.validation_plants == 3
    assert a.rollouts == (2 * 3 + 3) * 4 + sum(counted) and sum(counted) == 3 * 2 * 2
    assert any(line.startswith("adversary after step   1") for line in lines)
    # the round's plants: inside the box, re-flown alone (simulate_batch, true law) under
    # the round's gains they score what the round says, and no better than their seeds
    r, (_, low, high) = a.rounds[0], box(spec)
    found = r.found["plant.m"]
    assert np.all((found >= low[0]) & (found <= high[0]))
    gains = np.asarray(a.history[r.step]["gains"])[None]
    again = evaluate_per_plant(spec, gains, {"plant.m": found})[0]
    np.testing.assert_allclose(again, r.found_J, rtol=1e-9)
    assert np.all(again >= r.seed_J * (1 - 1e-12)) and again.max() > r.seed_J.max()
    distinct = np.unique(np.round((found - low[0]) / (high[0] - low[0]), 6))
    assert r.added == r.pool == min(1, len(distinct))  # keep = pool = 1
    # reproducible by seed, and resumable: killed in iteration 3 (0-2 and the round after 1
    # saved), the resumed run ends where the uninterrupted one did, round and pool restored
    monkeypatch.setattr(tuning, "compare", stand_in_comparison)
    out, kw = str(tmp_path / "cut"), dict(baselines="none", report=False)
    with pytest.raises(KeyboardInterrupt):
        tuning.run_tuning(spec, out, progress=interrupt_at(3), **kw)
    assert len(pd.read_parquet(f"{out}/history.parquet")) == 3
    lines = []
    b, _ = tuning.run_tuning(spec, out, progress=lines.append, resume=True, **kw)
    assert lines[0] == "resumed after iteration 2 of 4" and lines[1].startswith("step   3 ")
    np.testing.assert_array_equal(a.gains, b.gains)
    assert b.history == a.history and b.rollouts == a.rollouts and len(b.rounds) == 1
    np.testing.assert_array_equal(a.rounds[0].found_J, b.rounds[0].found_J)
    np.testing.assert_array_equal(a.rounds[0].found["plant.m"], b.rounds[0].found["plant.m"])
    # compared with plain tuning (mean, CVaR) at the same budget: of the min-max run's 48
    # rollouts, 5 iterations of 9 fit 45
    held = compare(spec, a, baselines=False)
    assert held.labels[1] == "tuned gains (min-max)"
    assert held.labels[-2:] == [
        "plain tuning (mean), 45 rollouts",
        "plain tuning (CVaR 0.8), 45 rollouts",
    ]
    heldout = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)
    sets = np.array([list(held.gains[lab].values()) for lab in held.labels])
    per = evaluate_per_plant(spec, sets, heldout)
    np.testing.assert_allclose(held.heldout_worst, per.max(axis=1), rtol=1e-12)
    np.testing.assert_allclose(held.heldout_mean, held.heldout_objective, rtol=1e-12)  # mean
    write_report(spec, a, held, str(tmp_path))
    summary = (tmp_path / "summary.md").read_text()
    assert "## Min-max against plain robust tuning" in summary and held.minmax in summary
    assert held.minmax.count("min-max helped on") + held.minmax.count("did not help on") >= 1
