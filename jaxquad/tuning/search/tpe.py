"""TPE over the log-gain offsets: optuna's Tree-structured Parzen Estimator (multivariate,
with the constant liar for the trials asked together), driven by ask and tell in batches of
a CMA-ES population's size (:mod:`jaxquad.tuning.search.batches`); the first half of
``tpe-cmaes`` (:mod:`jaxquad.tuning.search.tpe_cmaes`). The same search as
:func:`jaxquad.tuning.baselines.tpe_search` at the same seed and budget. No patience: TPE
explores its whole budget.
"""

from __future__ import annotations

import contextlib
import math
import warnings

import numpy as np

from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.search.batches import BatchSearch


@contextlib.contextmanager
def _quiet():
    """optuna without its per-trial log lines and its experimental-feature warnings
    (multivariate and constant_liar are flagged experimental by some versions)."""
    import optuna

    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            yield optuna
    finally:
        optuna.logging.set_verbosity(verbosity)


class TPESearch(BatchSearch):
    """TPE with ``budget`` training rollouts from ``seed``."""

    def __init__(self, spec: TuneSpec, devices, name: str, budget: int, seed: int):
        from jaxquad.tuning.baselines import population_size

        G = len(spec.keys)
        super().__init__(spec, devices, name, population_size(G), budget, None)
        box = math.log(spec.options.random_search_box)
        self.names = [f"x{i}" for i in range(G)]
        with _quiet() as optuna:
            self.space = {n: optuna.distributions.FloatDistribution(-box, box) for n in self.names}
            sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
            self.study = optuna.create_study(direction="minimize", sampler=sampler)
        self.trials = []

    def sample(self, n: int) -> np.ndarray:
        with _quiet():
            self.trials = [self.study.ask(self.space) for _ in range(n)]
        return np.array([[t.params[n] for n in self.names] for t in self.trials])

    def learn(self, x: np.ndarray, values: np.ndarray) -> None:
        with _quiet():
            for t, v in zip(self.trials, values):
                self.study.tell(t, float(v))
