"""``cmaes-gradient``: a CMA-ES run, then its ``starts`` best distinct candidates polished by
the multi-start gradient (:mod:`jaxquad.tuning.search.multistart`).

The CMA-ES run is this search's first phase (:meth:`~jaxquad.tuning.search.base.Search.
start`): it runs through the same loop (:func:`jaxquad.tuning.loop.run`), its result chosen
on the validation plants, for ``global_rollouts`` training rollouts with the spec's
``global_patience``; its rows are its curve (:attr:`~jaxquad.tuning.result.TuneResult.
global_search`), not the tuning's history. Start 0 of the polish is that result, the others
the best distinct candidates on the training plants (the best repeated where there are fewer
than K), so the result is never worse on the validation plants than the CMA-ES run alone.
A run interrupted during the CMA-ES phase runs it again (it is deterministic).
"""

from __future__ import annotations

import numpy as np

from jaxquad import portable
from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.search.batches import compile_population, search_budget
from jaxquad.tuning.search.cmaes import CMASearch
from jaxquad.tuning.search.multistart import StartsSearch


def make(spec: TuneSpec, devices, progress, seed_shift: int, seed: int) -> Polish:
    """The ``cmaes-gradient`` search of ``spec``; ``seed``: its CMA-ES run's seed offset
    (:data:`jaxquad.tuning.methods.CMAES_SEED`)."""
    compile_population(spec, devices)
    cma = CMASearch(
        spec,
        devices,
        "cmaes-gradient (CMA-ES)",
        budget=search_budget(spec)[0],
        seed=spec.sweep.seed + seed + seed_shift,
    )
    return Polish(spec, devices, progress, cma)


class Polish(StartsSearch):
    """The multi-start gradient from the candidates of the CMA-ES search ``cma``."""

    def __init__(self, spec: TuneSpec, devices, progress, cma: CMASearch):
        super().__init__(spec, devices, progress, "cmaes-gradient", self._global)
        self.cma = cma
        self.curve = {}

    def _global(self, nested) -> tuple[np.ndarray, int]:
        """The CMA-ES run (``nested``: the loop's) result and its K - 1 best distinct other
        candidates as (K, G) log-gains, and the run's rollouts."""
        K = self.spec.options.starts
        found = nested(self.cma)
        self.curve = found.global_search
        others = [g for g in self.cma.ranked_gains() if not np.array_equal(g, found.gains)]
        theta = portable.log(np.asarray([found.gains, *others][:K], float))
        if len(theta) < K:  # fewer distinct candidates than starts: the best repeated
            theta = np.vstack([theta, np.repeat(theta[:1], K - len(theta), axis=0)])
        if self.progress:
            self.progress(f"cmaes-gradient: polishing the {K} best")
        return theta, found.rollouts

    def global_search(self, history: list, marks: list) -> dict:
        return self.curve

    def state(self) -> dict:
        return {**super().state(), "curve": self.curve}

    def load(self, state: dict) -> None:
        super().load(state)
        self.curve = state["curve"]
