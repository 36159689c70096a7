"""Projected gradient ascent on box coordinates: S starts at once, Adam, clipped to [0, 1];
the search of falsification's ``gradient`` method (:mod:`jaxquad.studies.falsify`) and of
min-max tuning's adversary (:mod:`jaxquad.tuning.adversary`)."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax


@dataclass(frozen=True)
class AscentStep:
    """One step of :func:`projected_ascent`: its number (from 1), the new iterate u (S, d)
    in [0, 1], its true score J (S,), the surrogate's J (S,) at the iterate before the step,
    and how many starts had no finite gradient (they held still)."""

    step: int
    u: np.ndarray
    J: np.ndarray
    surrogate: np.ndarray
    nonfinite: int


def projected_ascent(value_and_grad, score, u, steps: int, learning_rate: float, dtype):
    """Projected gradient ascent of S starts at once (Adam on box coordinates, clipped to
    [0, 1]), yielding an :class:`AscentStep` per step.

    Args:
        value_and_grad: ``u (S, d) -> (surrogate J (S,), dJ/du (S, d))`` (jitted).
        score: ``u (S, d) -> true J (S,)`` (counts its own rollouts).
        u: (S, d) starting box coordinates.
        steps: ascent steps; learning_rate: Adam's, in box units; dtype: of the gradient's
            arguments.

    Used by falsification's ``gradient`` method and by min-max tuning
    (:mod:`jaxquad.tuning.adversary`); the caller counts the gradient's rollouts (S a step).
    """
    u = np.asarray(u, float)
    opt = optax.adam(learning_rate)
    state = opt.init(jnp.asarray(u, dtype))
    for k in range(steps):
        smooth, g = value_and_grad(jnp.asarray(u, dtype))
        g = np.asarray(g, float)
        bad = int((~np.isfinite(g).all(axis=1)).sum())
        g = np.where(np.isfinite(g), g, 0.0)  # a start with no finite gradient holds still
        # (optax's step count is an int32 in its float arithmetic: standard promotion)
        with jax.numpy_dtype_promotion("standard"):
            updates, state = opt.update(jnp.asarray(-g, dtype), state)  # ascent
        u = np.clip(u + np.asarray(updates, float), 0.0, 1.0)
        J = np.asarray(score(u))
        yield AscentStep(k + 1, u, J, np.asarray(smooth), bad)
