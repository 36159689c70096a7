"""A plant cannot void a step, and every method chooses its result on the validation plants.

The masked gradient (jaxquad.tuning.masked) is checked against the plain gradient of the
plants that were not masked (another code path: jax.value_and_grad of the robust
objective); the chosen iterate against the argmin of ``val_score`` in the history, and
``val_score`` against an independent true-law evaluation on freshly drawn validation plants.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_tuning import tiny_tune_raw

from jaxquad.errors import ConfigError
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.tuning import masked
from jaxquad.tuning.loop import tune
from jaxquad.tuning.objective import draw_plants, evaluate, initial_log_gains, make_objective
from jaxquad.tuning.study import Position, history_table


def _smooth(spec):
    return dataclasses.replace(spec.settings, smooth=True)


def test_a_plant_whose_gradient_overflows_is_masked_not_the_whole_step():
    """float32, plant.m = 0.02 (1/25 of the nominal mass): that plant's tangent dynamics
    overflow, and the plain gradient of the batch is NaN in every gain. Masked, the step is
    the gradient of the two other plants, weighted as the mean weighs them (2/3)."""
    raw = tiny_tune_raw()
    raw["x64"] = False
    spec = parse_tune_spec(raw)
    smooth = _smooth(spec)
    theta = jnp.asarray(initial_log_gains(spec), jnp.float32)
    eps = jnp.float32(0.05)
    plants = {"plant.m": jnp.asarray([1.0, 1.1, 0.02], jnp.float32)}
    plain_objective = jax.jit(jax.value_and_grad(make_objective(spec, smooth, 1)))
    plain_value, plain = plain_objective(theta, plants, eps)
    assert not np.isfinite(np.asarray(plain)).any()  # what the mask is for
    value, grad, n_masked = masked.single_start(spec, smooth, 1)(theta, plants, eps)
    good = {"plant.m": plants["plant.m"][:2]}
    _, good_grad = plain_objective(theta, good, eps)
    assert int(n_masked) == 1
    assert np.isfinite(np.asarray(grad)).all()
    np.testing.assert_allclose(np.asarray(grad), 2 / 3 * np.asarray(good_grad), rtol=1e-4)
    # the masked plant still counts in the value: the statistic over all three
    assert float(value) == pytest.approx(float(plain_value))

    # the K starts' version: per start, the same masking
    both = jnp.stack([theta, theta + 0.1])
    values, grads, per_start = masked.many_starts(spec, smooth, 1)(both, plants, eps)
    assert per_start.tolist() == [1, 1]
    np.testing.assert_allclose(np.asarray(grads[0]), np.asarray(grad), rtol=1e-5)
    assert np.isfinite(np.asarray(grads)).all() and np.isfinite(np.asarray(values)).all()


def test_a_diverged_plant_contributes_its_penalty_with_a_zero_gradient():
    """plant.Ixx = 1e-7 kg m^2 diverges within the 0.3 s run: its J holds the penalty (100),
    its gradient is zero, and the step is the other plants' (weighted 1/3 each)."""
    spec = parse_tune_spec(tiny_tune_raw())
    smooth = _smooth(spec)
    theta = jnp.asarray(initial_log_gains(spec))
    eps = 0.05
    plants = {"plant.Ixx": jnp.asarray([5e-3, 5e-3, 1e-7])}
    value, grad, n_masked = masked.single_start(spec, smooth, 1)(theta, plants, eps)
    good = {"plant.Ixx": plants["plant.Ixx"][:2]}
    _, good_grad = jax.value_and_grad(make_objective(spec, smooth, 1))(theta, good, eps)
    assert int(n_masked) == 1
    assert float(value) > spec.options.diverged_penalty / 3  # the penalty is in the mean
    np.testing.assert_allclose(np.asarray(grad), 2 / 3 * np.asarray(good_grad), rtol=1e-9)


@pytest.mark.parametrize("method", ["gradient", "multistart", "sep-cmaes"])
def test_the_result_is_the_iterate_of_least_val_score(method):
    """Each method's result is the history row of least ``val_score``; that score is the
    true-law objective of those gains on validation plants drawn anew from the spec's seed
    (an independent evaluation), plants that are neither training nor held-out plants."""
    extra = {} if method == "gradient" else {"starts": 2, "global_rollouts": 60}
    spec = parse_tune_spec(tiny_tune_raw(steps=3, method=method, **extra))
    result = tune(spec, progress=None, devices=1)
    table = history_table(spec.keys, Position(None, 0, result.history, marks=result.marks))
    assert np.isfinite(table["val_score"]).all()
    best = table.iloc[int(np.argmin(table["val_score"].to_numpy()))]
    names = [c for c in table.columns if c.startswith("gains.")]
    np.testing.assert_allclose(best[names].to_numpy(float), result.gains, rtol=1e-12)

    o = spec.options
    validation = draw_plants(spec, o.validation_plants, spec.validation_seed)
    again = evaluate(spec, result.gains[None], validation, devices=1)[0]
    assert again == pytest.approx(best["val_score"], rel=1e-9)
    training = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)["plant.m"]
    heldout = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)["plant.m"]
    assert not set(validation["plant.m"]) & (set(training) | set(heldout))
    if method != "sep-cmaes":
        assert table["masked"].notna().all()
    else:  # no gradient was taken
        assert table["masked"].isna().all()


@pytest.mark.parametrize(
    "tune_extra, why",
    [
        ({"validation_seed": 3}, "the training plants' seed"),
        ({"validation_seed": 9}, "the [heldout] seed"),
        ({"validation_seed": 1004}, "step 1's resampled training plants"),
    ],
)
def test_a_validation_seed_of_other_plants_is_refused(tune_extra, why):
    with pytest.raises(ConfigError, match=r"\[tune\] validation_seed") as info:
        parse_tune_spec(tiny_tune_raw(**tune_extra))
    assert why in str(info.value)
    # fixed training plants: no step draws from seed + 1000 + k
    parse_tune_spec(tiny_tune_raw(validation_seed=1004, resample=False))


def test_validation_plants_are_checked():
    with pytest.raises(ConfigError, match=r"\[tune\] validation_plants.*integer 1"):
        parse_tune_spec(tiny_tune_raw(validation_plants=0))
