"""The tuning methods beside the single-start gradient (issue 31): K starts in one batch
against K single-start objectives, forward-mode sensitivities against reverse mode and
central differences, one optimiser per start, CMA-ES's polish never worse than CMA-ES,
history rows per start and a resume to the same gains; the target sentence at equal wall
time flipped by its numbers."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pandas as pd
import pytest
from tiny_tuning import interrupt_at, stand_in_comparison, tiny_tune_raw

from jaxquad.errors import ConfigError
from jaxquad.paired import Paired, judge
from jaxquad.runs import tune as tuning
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.tuning import multistart as ms
from jaxquad.tuning.loop import tune
from jaxquad.tuning.objective import draw_plants, evaluate, initial_log_gains, make_objective
from jaxquad.tuning.verdicts import wall_time_target


def _spec(**tune_options):
    return parse_tune_spec(tiny_tune_raw(**tune_options))


def _thetas(spec, K: int = 2) -> jnp.ndarray:
    g0 = initial_log_gains(spec)
    return jnp.asarray(g0 + np.random.default_rng(1).uniform(-0.4, 0.4, (K, len(g0))))


def test_starts_gradient_is_each_starts_own_forward_equals_reverse_and_differences():
    spec = _spec()
    smooth = dataclasses.replace(spec.settings, smooth=True)
    plants = {k: jnp.asarray(v) for k, v in draw_plants(spec, 3, 0).items()}
    theta, eps = _thetas(spec), jnp.asarray(0.05)
    reverse, _ = ms.compiled_starts(spec, smooth, spec.settings, None, "reverse")
    forward, _ = ms.compiled_starts(spec, smooth, spec.settings, None, "forward")
    values, grad, masked = reverse(theta, plants, eps)
    f_values, f_grad, f_masked = forward(theta, plants, eps)
    assert masked.tolist() == f_masked.tolist() == [0, 0]  # nothing diverged
    single = jax.jit(jax.value_and_grad(make_objective(spec, smooth)))
    for k in range(theta.shape[0]):  # each start as if it were tuned alone
        v, g = single(theta[k], plants, eps)
        assert float(values[k]) == pytest.approx(float(v), rel=1e-12)
        np.testing.assert_allclose(np.asarray(grad[k]), np.asarray(g), rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(np.asarray(f_values), np.asarray(values), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(f_grad), np.asarray(grad), rtol=1e-8, atol=1e-14)
    h = 1e-5
    for i in range(theta.shape[1]):  # start 1, every gain; the values of the reverse program
        e = jnp.zeros_like(theta).at[1, i].set(h)
        fd = (reverse(theta + e, plants, eps)[0][1] - reverse(theta - e, plants, eps)[0][1]) / 2 / h
        assert float(grad[1, i]) == pytest.approx(float(fd), rel=1e-4, abs=1e-10), i


def test_every_start_has_its_own_optimiser_and_a_non_finite_gradient_stays():
    spec = _spec()
    loop = ms.StartsLoop(
        spec,
        None,
        None,
        optax.chain(optax.clip_by_global_norm(1.0), optax.adam(0.1)),
        jnp.float64,
        {},
        False,
        None,
    )
    theta = np.array([[0.0, 1.0, 2.0, 3.0], [1.0, 1.0, 1.0, 1.0], [2.0, 0.0, 0.0, 2.0]])
    grads = [np.array([3.0, -4.0, 0.0, 0.0]), np.array([0.1, 0.2, 0.3, 0.4]), np.zeros(4)]
    starts = ms.initial_starts(loop.optimiser, theta, jnp.float64)
    for _ in range(2):  # two steps: the second one sees each start's own moments
        before = np.asarray(starts.theta)
        finite = np.array([True, True, False])
        ms._step(loop, starts, jnp.asarray(before), np.stack(grads), finite)
    # each start alone, by optax itself (the global-norm clip is the start's own norm)
    for k in range(2):
        opt = loop.optimiser
        x, state = jnp.asarray(theta[k]), opt.init(jnp.asarray(theta[k]))
        for _ in range(2):
            with jax.numpy_dtype_promotion("standard"):  # optax's int32 step count
                u, state = opt.update(jnp.asarray(grads[k]), state, x)
            x = optax.apply_updates(x, u)
        np.testing.assert_allclose(np.asarray(starts.theta[k]), np.asarray(x), rtol=1e-14)
    np.testing.assert_array_equal(np.asarray(starts.theta[2]), theta[2])


def test_cmaes_gradient_starts_at_cmaes_result_and_is_never_worse_on_the_validation_plants():
    common = dict(steps=2, starts=2, global_rollouts=30)
    alone = tune(_spec(method="cmaes", **common), progress=None)
    polished = tune(_spec(method="cmaes-gradient", **common), progress=None)
    spec = _spec(method="cmaes", **common)
    train = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
    cma = float(evaluate(spec, alone.gains[None], train)[0])  # simulate_batch's true law
    first = polished.history[0]
    assert (first["step"], first["start"]) == (0, 0)
    np.testing.assert_allclose(first["gains"], alone.gains, rtol=1e-12)
    assert first["true_objective"] == pytest.approx(cma, rel=1e-10)  # the batch's own path
    # start 0 is CMA-ES's result, scored at iteration 0: the polish can only improve on it
    # where the result is chosen, on the validation plants
    cma_val = min(e["val_score"] for e in alone.history)  # its result
    assert first["val_score"] == pytest.approx(cma_val, rel=1e-10)
    best = min(e["val_score"] for e in polished.history)
    assert best <= cma_val
    validation = draw_plants(spec, spec.options.validation_plants, spec.validation_seed)
    again = float(evaluate(spec, polished.gains[None], validation)[0])
    assert again == pytest.approx(best, rel=1e-10)
    # CMA-ES's 30 candidate rollouts plus one validation batch per new best; then every
    # iteration of each start: gradient and true law on the training plants, and validation
    V, P = spec.options.validation_plants, spec.sweep.samples
    assert (alone.rollouts - 30) % V == 0 and alone.rollouts > 30
    assert polished.rollouts == alone.rollouts + 2 * 2 * (2 * P + V)
    assert polished.global_search["rollouts"][-1] == alone.rollouts


def test_multistart_history_has_a_row_per_iteration_and_start_and_resumes(tmp_path, monkeypatch):
    monkeypatch.setattr(tuning, "compare", stand_in_comparison)
    spec = _spec(method="multistart", starts=2, init_candidates=4, resample=True)
    kw = dict(steps=3, baselines="none", report=False)
    whole, _ = tuning.run_tuning(spec, str(tmp_path / "whole"), progress=None, **kw)
    table = pd.read_parquet(tmp_path / "whole" / "history.parquet")
    assert list(zip(table["iteration"], table["start"])) == [
        (i, s) for i in range(3) for s in (0, 1)
    ]
    assert table["rollouts"].is_monotonic_increasing and table["wall_s"].is_monotonic_increasing
    # start 0 begins at the spec's gains
    np.testing.assert_allclose(table.iloc[0, 2:6], np.exp(initial_log_gains(spec)), rtol=1e-12)
    out = str(tmp_path / "cut")
    with pytest.raises(KeyboardInterrupt):  # killed in iteration 2, after 0 and 1 were saved
        tuning.run_tuning(spec, out, progress=interrupt_at(2), **kw)
    assert len(pd.read_parquet(f"{out}/history.parquet")) == 4
    lines = []
    resumed, _ = tuning.run_tuning(spec, out, progress=lines.append, resume=True, **kw)
    assert lines[0] == "resumed after iteration 1 of 3" and lines[1].startswith("step   2 ")
    np.testing.assert_array_equal(resumed.gains, whole.gains)
    assert resumed.history == whole.history and resumed.rollouts == whole.rollouts
    again = pd.read_parquet(f"{out}/history.parquet")
    pd.testing.assert_frame_equal(table.drop(columns="wall_s"), again.drop(columns="wall_s"))


@pytest.mark.parametrize(
    "options, key",
    [
        ({"method": "bfgs"}, "method"),
        ({"method": "multistart", "backtrack": True}, "backtrack"),
        ({"method": "cmaes-gradient", "adversary": {"every": 2}}, "adversary"),
        ({"method": "tpe-cmaes", "backtrack": True}, "backtrack"),
        ({"starts": 0}, "starts"),
        ({"global_rollouts": 0}, "global_rollouts"),
        ({"sensitivities": "adjoint"}, "sensitivities"),
    ],
)
def test_bad_method_options_name_the_key(options, key):
    with pytest.raises(ConfigError, match=rf"\[tune\] {key}"):
        _spec(**options)


def _pair(lo: float, hi: float, ratio: float) -> Paired:
    """A hand-made paired comparison tuned / baseline over 64 plants, its verdict judged."""
    return Paired("baseline", "mean", ratio, (lo, hi), judge(lo, hi), 64)


def test_the_equal_wall_time_target_is_decided_by_its_paired_verdicts():
    covers = _pair(0.97, 1.1, 1.033)  # 3.3 % above the best, the interval covers 1
    rows = [
        ("CMA-ES, 100 rollouts", 1.0, 5.0, _pair(0.9, 0.96, 0.93)),
        ("TPE, 1000", 0.9, 50.0, covers),
    ]
    met = wall_time_target(0.93, 10.0, rows)  # the faster one is worse than the tuned gains
    assert met.startswith("Target met") and "not distinguishable from the best baseline" in met
    assert "TPE, 1000 (0.9, 50.0 s)" in met and "1.1 over 64 plants): not distinguishable" in met
    assert "no baseline that took less wall time is better (paired)" in met
    # worse than the best (an interval above 1): within 5 % by its ratio, or not
    near = [rows[0], ("TPE, 1000", 0.9, 50.0, _pair(1.01, 1.05, 1.033))]
    assert wall_time_target(0.93, 10.0, near).startswith("Target met")
    assert "are worse than the best" in wall_time_target(0.93, 10.0, near)
    assert "): worse, within 5% of it by the ratio" in wall_time_target(0.93, 10.0, near)
    far = wall_time_target(0.96, 10.0, [rows[0], ("TPE, 1000", 0.9, 50.0, _pair(1.03, 1.1, 1.067))])
    assert far.startswith("Target not met") and "not within 5%" in far
    # a faster baseline the tuned gains are worse than (paired) fails the target; one whose
    # interval covers 1 does not, though its point value is lower
    quick = ("CMA-ES, 100 rollouts", 0.92, 5.0, _pair(1.005, 1.02, 1.011))
    faster = wall_time_target(0.93, 10.0, [quick, rows[1]])
    assert faster.startswith("Target not met") and "CMA-ES, 100 rollouts 0.92 in 5.0 s" in faster
    noisy = ("CMA-ES, 100 rollouts", 0.92, 5.0, _pair(0.99, 1.03, 1.011))
    assert wall_time_target(0.93, 10.0, [noisy, rows[1]]).startswith("Target met")
    slower = (quick[0], 0.92, 11.0, quick[3])
    assert wall_time_target(0.93, 10.0, [slower, rows[1]]).startswith("Target met")


def test_tpe_cmaes_is_never_worse_than_its_own_tpe_half_and_spends_its_budget():
    from jaxquad.tuning.baselines import tpe_search
    from jaxquad.tuning.methods import TPE_CMAES_SEEDS
    from jaxquad.tuning.validation import Validation

    spec = _spec(method="tpe-cmaes", global_rollouts=60)
    result = tune(spec, progress=None)
    train = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
    seed = spec.sweep.seed + TPE_CMAES_SEEDS[0]
    alone = tpe_search(spec, 30, train, seed=seed, validation=Validation(spec))
    curve = result.global_search
    # the result is the candidate of least val_score over both halves; TPE's half is
    # the same search as TPE alone, so the result is never worse there
    chosen = min(e["val_score"] for e in result.history)
    assert chosen <= alone.val_score
    np.testing.assert_allclose(
        [e for e in result.history if e["val_score"] == chosen][0]["gains"],
        result.gains,
        rtol=1e-12,
    )
    assert curve["objective"] == sorted(curve["objective"], reverse=True)  # best so far
    # 60 rollouts of the searches on the training plants, plus a validation batch for
    # every new best (counted: the rollouts are what was flown)
    V = spec.options.validation_plants
    assert result.rollouts == curve["rollouts"][-1]
    assert 60 < result.rollouts <= 60 + V * len(curve["objective"])  # one batch at most each
    # a row per batch of the search: the best so far on the training plants
    assert [e["true_objective"] for e in result.history] == curve["objective"]
    assert [e["step"] for e in result.history] == list(range(len(curve["objective"])))


def test_a_search_killed_before_it_was_saved_runs_again_to_the_same_gains(tmp_path, monkeypatch):
    monkeypatch.setattr(tuning, "compare", stand_in_comparison)
    spec = _spec(method="tpe-cmaes", global_rollouts=60)
    kw = dict(baselines="none", report=False)
    whole, _ = tuning.run_tuning(spec, str(tmp_path / "whole"), progress=None, **kw)

    def killed(line):  # the search has finished, its position not yet saved
        if line.startswith("tpe-cmaes: ") and "rollouts, chosen on" in line:
            raise KeyboardInterrupt

    out = str(tmp_path / "cut")
    with pytest.raises(KeyboardInterrupt):
        tuning.run_tuning(spec, out, progress=killed, **kw)
    resumed, _ = tuning.run_tuning(spec, out, progress=None, resume=True, **kw)
    np.testing.assert_array_equal(resumed.gains, whole.gains)
    assert resumed.rollouts == whole.rollouts > 60  # 60 on training, the rest validation
    history = pd.read_parquet(f"{out}/history.parquet")
    assert list(history["iteration"]) == list(range(len(whole.history)))
    assert list(history["true_score"]) == [e["true_objective"] for e in whole.history]


def test_sep_cmaes_runs_the_separable_search_and_reports_its_best_candidate():
    from jaxquad.tuning.baselines import cmaes_search
    from jaxquad.tuning.methods import CMAES_SEED

    spec = _spec(method="sep-cmaes", steps=4, global_rollouts=10_000)
    result = tune(spec, progress=None)
    train = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
    seed = spec.sweep.seed + CMAES_SEED
    sep = cmaes_search(spec, 4 * 8 * 3, train, seed=seed, separable=True)
    full = cmaes_search(spec, 4 * 8 * 3, train, seed=seed)
    np.testing.assert_array_equal(result.gains, sep.gains)  # the separable search's best
    assert not np.array_equal(sep.best_gains[-1], full.best_gains[-1])  # another search
    value = float(evaluate(spec, result.gains[None], train)[0])  # scored again, true law
    assert value == pytest.approx(sep.objective, rel=1e-12) == min(sep.best_so_far)
    # another seed of the method (jaxquad tune --seeds): the search's seed shifted, the
    # training plants the same
    other = tune(spec, progress=None, seed_shift=1000)
    shifted = cmaes_search(spec, 4 * 8 * 3, train, seed=seed + 1000, separable=True)
    np.testing.assert_array_equal(other.gains, shifted.gains)
    assert not np.array_equal(other.gains, result.gains)


def test_a_derivative_free_search_steps_the_progress_bar_once_per_batch(tmp_path, monkeypatch):
    from jaxquad.sweep.progress import Progress

    monkeypatch.setattr(tuning, "compare", stand_in_comparison)
    steps, real = [], Progress.advance

    def advance(bar, n):
        steps.append((n, bar.done))
        real(bar, n)

    monkeypatch.setattr(Progress, "advance", advance)
    spec = _spec(method="sep-cmaes", steps=3, global_rollouts=10_000)
    kw = dict(baselines="none", report=False, bar=False)
    result, _ = tuning.run_tuning(spec, str(tmp_path), progress=None, **kw)
    # a step as each of the 3 batches ends, none left when the search's position is recorded
    assert steps == [(1, 0), (1, 1), (1, 2), (0, 3)] and len(result.history) == 3


@pytest.mark.parametrize("method", ["tpe-cmaes", "cmaes", "sep-cmaes"])
def test_steps_count_the_batches_of_a_derivative_free_method(method, monkeypatch):
    from jaxquad.tuning.validation import Validation

    scored = []  # the gain sets scored on the validation plants
    score = Validation.score
    monkeypatch.setattr(Validation, "score", lambda v, g: scored.append(len(g)) or score(v, g))
    spec = _spec(method=method, steps=3, global_rollouts=10_000)
    result = tune(spec, progress=None)
    assert [e["step"] for e in result.history] == [0, 1, 2]
    # 3 batches of a population of 8 on 3 plants, and each new best on the validation plants
    assert 1 <= sum(scored) <= 3 * (2 if method == "tpe-cmaes" else 1)
    assert result.rollouts == 3 * 8 * 3 + sum(scored) * spec.options.validation_plants
