"""The fixed validation batch on which every tuning method chooses its result and stops.

The training plants steer a search. Were they also to choose its result, the result would be
the iterate luckiest on them: with ``resample = true`` each iterate is scored on its own
batch, so the best score is partly the best batch (issue 41: kept at 0.1234 on its batch,
0.1278 held out). The tuning loop (:func:`jaxquad.tuning.loop.run`, for every method's
search) and the baselines' searches (:mod:`jaxquad.tuning.baselines`) therefore score the
candidates for the result on one fixed batch of ``[tune] validation_plants`` plants drawn
with their own seed (:attr:`jaxquad.spec.tune.TuneSpec.validation_seed`; the spec refuses a
seed that any training batch or the held-out plants use), with the true law and the spec's
statistic: ``val_score`` in ``history.parquet``. The result is the candidate of least
``val_score``; patience counts iterations without a relative improvement of
``min_improvement`` in the best ``val_score``. The held-out plants are flown once, on the
result (:mod:`jaxquad.tuning.heldout`).

The validation plants share the training plants' distributions and their measurement-noise
and turbulence streams (the variant index picks them; row n of both batches draws the same
stream), so what differs between them is the plants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.objective import draw_plants, evaluate


class Validation:
    """The validation plants of ``spec`` and the true-law scores of gain sets on them.

    Attributes:
        plants: dotted key -> (V,) values of the V = ``validation_plants`` plants.
        rollouts: rollouts spent scoring so far (V per gain set).
    """

    def __init__(self, spec: TuneSpec, devices: int | None = None):
        self.spec, self.devices = spec, devices
        self.plants = draw_plants(spec, spec.options.validation_plants, spec.validation_seed)
        self.rollouts = 0
        self._ahead = {}  # what prepare() scored: the gains' bytes -> values

    def score(self, gains: np.ndarray) -> np.ndarray:
        """(K,) true-law robust objectives of the (K, G) ``gains`` (not logs) on the
        validation plants; a non-finite one as +inf (it can never be chosen)."""
        gains = np.atleast_2d(np.asarray(gains, float))
        values = self._ahead.pop(gains.tobytes(), None)
        if values is None:
            values = self._evaluate(gains)
        self.rollouts += gains.shape[0] * self.spec.options.validation_plants
        return np.where(np.isfinite(values), values, math.inf)

    def prepare(self, gains: np.ndarray) -> None:
        """Score ``gains`` ahead of the :meth:`score` call that asks for exactly these
        (compiling the validation batch on the way): a gradient method runs this beside the
        compilation of its first gradient (:func:`jaxquad._xla.overlap.compile_beside`).
        The rollouts are counted when :meth:`score` takes the values."""
        gains = np.atleast_2d(np.asarray(gains, float))
        self._ahead[gains.tobytes()] = self._evaluate(gains)

    def _evaluate(self, gains: np.ndarray) -> np.ndarray:
        return evaluate(self.spec, gains, self.plants, devices=self.devices)


@dataclass
class Choice:
    """The best candidate by ``val_score`` so far and the patience count (scalars only, so
    that a saved tuning restores it bit for bit).

    Attributes:
        best: least ``val_score`` so far (inf: none yet).
        stale: iterations since the best improved by ``min_improvement`` on ``reference``.
        reference: the best at the last such improvement.
    """

    best: float = math.inf
    stale: int = 0
    reference: float = math.inf

    def fold(self, value: float, min_improvement: float) -> bool:
        """Fold one iteration's best ``val_score`` in; returns whether it is a new best."""
        improved = math.isfinite(value) and value < self.best
        if improved:
            self.best = value
        # patience counts iterations since the last improvement of min_improvement over the
        # best at the previous such improvement, so many small gains add up
        if math.isfinite(value) and value < self.reference * (1 - min_improvement):
            self.stale, self.reference = 0, value
        else:
            self.stale += 1
        return improved


def chosen(history: list) -> int:
    """Index of the history entry of least ``val_score`` (the first of equals): the result."""
    values = np.array([e.get("val_score", math.inf) for e in history], float)
    return int(np.argmin(np.where(np.isfinite(values), values, math.inf)))
