"""``tpe-cmaes``: TPE for its share of the budget over the whole box, then CMA-ES started at
TPE's result (its candidate of least ``val_score``) with a step of an eighth of the box
(ln(box) / 8) for the rest: TPE's global exploration, CMA-ES's local convergence.

The two searches are one search to the loop: their batches are consecutive iterations, the
result is the row of least ``val_score`` over both, and the patience (CMA-ES's
``global_patience``; TPE has none) restarts when CMA-ES begins. A CMA-ES row's training
objective is the best of TPE's result and CMA-ES's own best so far, so that the rows read
as one best-so-far curve.
"""

from __future__ import annotations

import math

import numpy as np

from jaxquad import portable
from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.search.base import Feedback, Search, Told
from jaxquad.tuning.search.batches import compile_population, search_budget
from jaxquad.tuning.search.cmaes import CMASearch
from jaxquad.tuning.search.tpe import TPESearch

#: ``tpe-cmaes``'s CMA-ES step, in units of ln(box): a local search around TPE's best.
TPE_CMAES_SIGMA = 1 / 8


def make(spec: TuneSpec, devices, progress, seed_shift: int, seeds) -> TpeThenCmaes:
    """The ``tpe-cmaes`` search of ``spec``; ``seeds``: the seed offsets of its TPE and
    CMA-ES searches (:data:`jaxquad.tuning.methods.TPE_CMAES_SEEDS`)."""
    compile_population(spec, devices)
    return TpeThenCmaes(spec, devices, seed_shift, seeds)


class TpeThenCmaes(Search):
    """TPE, then CMA-ES from its result (module docstring)."""

    def __init__(self, spec: TuneSpec, devices, seed_shift: int, seeds):
        super().__init__("tpe-cmaes")
        self.spec, self.devices = spec, devices
        self.budget, first = search_budget(spec)
        self.seeds = [spec.sweep.seed + s + seed_shift for s in seeds]
        self.tpe = TPESearch(spec, devices, "tpe-cmaes", first, self.seeds[0])
        self.cma = None  # built when TPE has spent its share
        self.cma_mean = None  # (G,) its start, offsets from the initial gains
        self.finished = False

    @property
    def active(self):
        return self.tpe if self.cma is None else self.cma

    def done(self, k: int, room) -> bool:
        return self.finished or (self.cma is not None and self.cma.done(k, room))

    def ask(self, room) -> np.ndarray:
        return self.active.ask(room)

    def tell(self, k: int, candidates: np.ndarray) -> Told:
        told = self.active.tell(k, candidates)
        if self.cma is not None:  # one best-so-far curve over both searches
            e = told.rows[0].entry
            e["objective"] = e["true_objective"] = min(self._tpe_objective(), e["objective"])
        return told

    def judged(self, k: int, val: np.ndarray, improved: np.ndarray) -> Feedback:
        self.active.judged(k, val, improved)
        if self.cma is not None or not self.tpe.done(k, None):
            return Feedback()
        # the budget is the searches' on the training plants; validation comes on top
        left = self.budget - self.tpe.candidates * self.tpe.P
        if left < self.tpe.P:  # no budget left for the local search
            self.finished = True
            return Feedback()
        theta, _ = self.tpe.chosen()
        x0 = portable.log(portable.exp(theta)) - self.tpe.log_g0
        self.cma_mean = x0.tolist()
        self.cma = self._local(left)
        self.patience = self.cma.patience
        return Feedback(restart=True)

    def fallback(self) -> np.ndarray:
        return self.tpe.fallback()

    def global_search(self, history: list, marks: list) -> dict:
        return self.tpe.global_search(history, marks)

    def state(self) -> dict:
        out = {f"tpe.{k}": v for k, v in self.tpe.state().items()}
        if self.cma is not None:
            out.update({f"cma.{k}": v for k, v in self.cma.state().items()})
        return {**out, "cma_mean": self.cma_mean, "finished": self.finished}

    def load(self, state: dict) -> None:
        self.tpe.load({k[4:]: v for k, v in state.items() if k.startswith("tpe.")})
        self.cma_mean, self.finished = state["cma_mean"], state["finished"]
        if self.cma_mean is not None:
            left = self.budget - self.tpe.candidates * self.tpe.P
            self.cma = self._local(left)
            self.cma.load({k[4:]: v for k, v in state.items() if k.startswith("cma.")})
            self.patience = self.cma.patience

    def _local(self, left: int) -> CMASearch:
        sigma = TPE_CMAES_SIGMA * math.log(self.spec.options.random_search_box)
        mean = np.asarray(self.cma_mean, float)
        return CMASearch(
            self.spec, self.devices, "tpe-cmaes", left, self.seeds[1], mean=mean, sigma=sigma
        )

    def _tpe_objective(self) -> float:
        """The training objective of TPE's result."""
        return self.tpe.chosen()[1]
