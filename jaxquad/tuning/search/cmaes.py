"""``cmaes`` and ``sep-cmaes``: CMA-ES over the log-gain offsets (the ``cmaes`` package;
``separable``: sep-CMA-ES, Ros & Hansen 2008, ``cmaes.SepCMA``, which adapts a diagonal
covariance only: fewer parameters to learn from the same generations, so it gets further
on nearly separable objectives, as a sum of per-channel terms is; benchmarks/README.md,
note 36).

Mean at the initial gains (x = 0) or ``mean``, step size ln(box) / 2 (a quarter of the
box's width) or ``sigma``, the box as bounds, the default population 4 + floor(3 ln G) for
G gains (:func:`~jaxquad.tuning.baselines.population_size`), one batch per iteration
(:mod:`jaxquad.tuning.search.batches`); the last batch, shorter than a population, is
sampled and scored but not told. The same search as
:func:`jaxquad.tuning.baselines.cmaes_search` at the same seed and budget.
"""

from __future__ import annotations

import math

import numpy as np

from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Method
from jaxquad.tuning.search.batches import BatchSearch, compile_population, search_budget


def make(spec: TuneSpec, devices, progress, seed_shift: int, seed: int) -> CMASearch:
    """The ``cmaes`` or ``sep-cmaes`` search of ``spec`` at the method's budget
    (:func:`~jaxquad.tuning.search.batches.search_budget`) and the seed offset ``seed``
    (:data:`jaxquad.tuning.methods.CMAES_SEED`)."""
    o = spec.options
    compile_population(spec, devices)
    return CMASearch(
        spec,
        devices,
        o.method.value,
        budget=search_budget(spec)[0],
        seed=spec.sweep.seed + seed + seed_shift,
        separable=o.method is Method.SEP_CMAES,
    )


class CMASearch(BatchSearch):
    """CMA-ES (``separable``: sep-CMA-ES) with ``budget`` training rollouts, patience
    ``global_patience`` unless given."""

    def __init__(
        self,
        spec: TuneSpec,
        devices,
        name: str,
        budget: int,
        seed: int,
        separable: bool = False,
        mean=None,
        sigma: float | None = None,
    ):
        from jaxquad.tuning.baselines import population_size

        G = len(spec.keys)
        lam = population_size(G)
        patience = spec.options.global_patience
        super().__init__(spec, devices, name, lam, budget, patience)
        self.setup = dict(seed=seed, separable=separable, mean=mean, sigma=sigma)
        self.cma = _sampler(spec, **self.setup)

    def sample(self, n: int) -> np.ndarray:
        return np.array([self.cma.ask() for _ in range(n)])

    def learn(self, x: np.ndarray, values: np.ndarray) -> None:
        if len(x) == self.cma.population_size:  # a last, shorter batch is not told
            self.cma.tell(list(zip(x, values)))


def _sampler(spec: TuneSpec, seed: int, separable: bool, mean, sigma):
    """The ``cmaes`` package's optimiser at its start."""
    from cmaes import CMA, SepCMA

    from jaxquad.tuning.baselines import population_size

    G = len(spec.keys)
    box = math.log(spec.options.random_search_box)
    return (SepCMA if separable else CMA)(
        mean=np.zeros(G) if mean is None else np.clip(np.asarray(mean, float), -box, box),
        sigma=box / 2 if sigma is None else sigma,
        bounds=np.tile([-box, box], (G, 1)),
        population_size=population_size(G),
        seed=seed,
    )
