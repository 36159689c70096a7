"""Min-max tuning: falsification rounds that feed the worst plants back to the tuner.

With ``[tune] adversary = { every, starts, steps, learning_rate, keep, pool }``
(:class:`~jaxquad.spec.tune_options.Adversary`) the tuner (:func:`jaxquad.tuning.loop.tune`)
alternates its gradient steps on the training plants with falsification rounds. A round runs
after every ``every`` iterations, under the CURRENT gains:

1. the ``starts`` worst plants of the iteration's training batch (their true-law J, which the
   tuner has just computed) seed a projected gradient ascent
   (:func:`jaxquad.tuning.ascent.projected_ascent`) of the tuner's own per-plant objective
   J(plant) -- the rollouts the tuner's gradient flies (smooth or straight-through, the
   current eps), differentiated with respect to the plant instead of the gains;
2. the box is the Monte Carlo fields' supports (:func:`box`): the worst case is searched in
   the same box the training plants are drawn from, each field mapped to [0, 1];
3. every iterate is scored with the true law; each start keeps its worst point (its seed
   included, so a start never returns a plant that scores better than its seed);
4. the ``keep`` worst of those (closer than 1e-6 in box units to a plant already kept:
   dropped) join the pool, which then keeps its ``pool`` worst members under the current
   gains.

The pool replaces the LAST rows of every later training batch: the batch keeps its size B
(one compiled shape for the whole run), and the B - P drawn plants left stay an unbiased
sample of the training distribution (the drawn plants are independent, so which rows make
way does not matter). Replacing the best-scoring plants instead would bias the rest of the
batch towards the tail a second time. The robust statistic is then that of a known mixture:
(B - P)/B of the distribution and P/B of worst cases found so far.

A round costs 2 ``starts`` ``steps`` rollouts (gradient and true score of every step), counted
in the tuner's ``rollouts``; the seeds' scores are the tuner's own evaluation (no rollouts).
After a round the training set has changed, so the tuner's best-iterate bookkeeping
(best true objective, patience) restarts: the result is the best iterate, judged by the true
law, since the last round.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._xla import compiler
from jaxquad._xla.kept import kept
from jaxquad.physics.param_keys import get
from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.ascent import projected_ascent
from jaxquad.tuning.objective import make_per_plant, objective_key

#: Two plants closer than this in every box coordinate are the same plant (de-duplication).
SAME_PLANT = 1e-6


def box(spec: TuneSpec) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """The adversary's box: the Monte Carlo fields' keys and their supports' (d,) absolute
    low and high ends (relative fields times their base values)."""
    keys, low, high = [], [], []
    for d in spec.sweep.mc:
        scale = float(np.asarray(get(spec.sweep.base, d.key))) if d.relative else 1.0
        lo, hi = (v * scale for v in d.support())
        keys.append(d.key)
        low.append(min(lo, hi))
        high.append(max(lo, hi))
    return tuple(keys), np.array(low), np.array(high)


@dataclass
class Round:
    """One falsification round (:meth:`Game.round`).

    Attributes:
        step: the tuning iteration it followed (its gains are the round's).
        seeds: (S,) batch rows of the seeds; seed_J: their true J.
        found: {dotted key: (S,) values} of each start's worst point; found_J: their true J
            (>= seed_J elementwise).
        added: how many of them are in the pool after the round (new, distinct, and among
            its ``pool`` worst); pool: the pool's size after the round.
        rollouts: rollouts the round spent.
    """

    step: int
    seeds: np.ndarray
    seed_J: np.ndarray
    found: dict
    found_J: np.ndarray
    added: int
    pool: int
    rollouts: int


class Game:
    """The adversary of one tuning run: the pool of adversarial plants and the rounds.

    Args:
        spec: the tuning spec (``spec.options.adversary`` set).
        gradient_settings: the settings of the tuner's gradient rollouts (smooth or
            straight-through).
        true_per_plant: the tuner's jitted true-law per-plant objective
            (:func:`~jaxquad.tuning.objective.make_per_plant`).
        devices: local devices the starts are split over (None: all).
        dtype: of the gradient's arguments.
    """

    def __init__(self, spec: TuneSpec, gradient_settings, true_per_plant, devices, dtype):
        self.spec = spec
        self.options = spec.options.adversary
        self.keys, low, high = box(spec)
        self.low, self.width = low, high - low
        self.dtype = dtype
        self._true = true_per_plant
        per = make_per_plant(spec, gradient_settings, devices)
        lo, wd = jnp.asarray(low, dtype), jnp.asarray(high - low, dtype)

        def total(u, log_gains, eps, index):
            ov = {k: lo[i] + u[:, i] * wd[i] for i, k in enumerate(self.keys)}
            J = per(log_gains, ov, eps, index)
            return jnp.sum(J), J  # plants are independent: d sum / du is each one's dJ/du

        key = ("adversary", objective_key(spec, gradient_settings, devices), self.keys)
        self._grad = kept(
            (*key, repr(low), repr(high), repr(dtype)),
            lambda: compiler.jit(jax.value_and_grad(total, has_aux=True)),
        )
        self.pool_u = np.zeros((0, len(self.keys)))  # box coordinates of the pool
        self.rounds: list[Round] = []

    # -- coordinates
    def values(self, u: np.ndarray) -> dict:
        """Box coordinates (n, d) -> {dotted key: (n,) values}."""
        return {k: self.low[i] + u[:, i] * self.width[i] for i, k in enumerate(self.keys)}

    def coordinates(self, plants: dict, rows) -> np.ndarray:
        """The box coordinates (n, d) of ``plants``' rows, clipped to [0, 1]."""
        columns = [
            (np.asarray(plants[k], float)[rows] - self.low[i]) / self.width[i]
            for i, k in enumerate(self.keys)
        ]
        return np.clip(np.stack(columns, axis=1), 0.0, 1.0)

    # -- the tuner's side
    def due(self, k: int) -> bool:
        """Whether a round follows iteration k (never after the last one)."""
        return (k + 1) % self.options.every == 0 and k + 1 < self.spec.options.steps

    def batch(self, plants: dict) -> dict:
        """The training batch: ``plants`` (dotted key -> (B,)) with its last rows replaced by
        the pool."""
        p = len(self.pool_u)
        if not p:
            return plants
        pool = self.values(self.pool_u)
        return {
            k: np.concatenate([np.asarray(v, float)[: len(v) - p], pool[k]])
            for k, v in plants.items()
        }

    def round(self, k: int, log_gains, eps, plants: dict, per: np.ndarray) -> Round:
        """The falsification round after iteration k: ``log_gains`` (G,) the current gains,
        ``eps`` the current width, ``plants`` the iteration's batch (:meth:`batch`) and
        ``per`` its (B,) true-law J under those gains. Updates the pool; returns the
        :class:`Round` (its ``rollouts`` for the tuner's counter)."""
        o = self.options
        # uncommitted copies: the tuner's arrays live on its batch's devices, the starts may
        # be split over fewer
        log_gains = jnp.asarray(np.asarray(log_gains), self.dtype)
        eps = jnp.asarray(np.asarray(eps), self.dtype)
        per = np.asarray(per, float)
        n = len(per)
        seeds = np.argsort(-per, kind="stable")[: o.starts]
        index = jnp.asarray(seeds)  # the seeds' variant indices: their rows' keys

        def value_and_grad(u):
            (_, J), g = self._grad(u, log_gains, eps, index)
            return J, g

        def score(u):
            ov = {key: jnp.asarray(v, self.dtype) for key, v in self.values(u).items()}
            return np.asarray(self._true(log_gains, ov, eps, index), float)

        best_u = self.coordinates(plants, seeds)
        best_J = per[seeds].copy()
        for step in projected_ascent(
            value_and_grad, score, best_u, o.steps, o.learning_rate, self.dtype
        ):
            worse = step.J > best_J  # NaN never counts
            best_u[worse], best_J[worse] = step.u[worse], step.J[worse]
        # the pool: its members (the batch's last rows) and the `keep` worst new plants
        p = len(self.pool_u)
        members_u = list(self.pool_u)
        members_J = list(per[n - p :]) if p else []
        for i in np.argsort(-best_J, kind="stable"):
            if len(members_u) - p == o.keep:
                break
            if any(np.max(np.abs(best_u[i] - m)) < SAME_PLANT for m in members_u):
                continue
            members_u.append(best_u[i])
            members_J.append(best_J[i])
        order = np.argsort(-np.asarray(members_J), kind="stable")[: o.pool]
        self.pool_u = np.asarray(members_u)[order].reshape(-1, len(self.keys))
        added = int(np.sum(order >= p))  # new plants that stayed in the pool
        r = Round(
            step=k,
            seeds=seeds,
            seed_J=per[seeds],
            found=self.values(best_u),
            found_J=best_J,
            added=added,
            pool=len(self.pool_u),
            rollouts=o.rollouts(),
        )
        self.rounds.append(r)
        return r

    def line(self, r: Round) -> str:
        """The progress line of a round."""
        return (
            f"adversary after step {r.step:3d}: worst seed J {r.seed_J.max():.5g} -> worst "
            f"found {r.found_J.max():.5g}; {r.added} added, pool {r.pool}, "
            f"{r.rollouts} rollouts"
        )


__all__ = ["Game", "Round", "box"]
