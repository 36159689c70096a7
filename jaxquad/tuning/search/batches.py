"""What the derivative-free searches share (``cmaes``, ``sep-cmaes``, ``tpe-cmaes``): a
population of log-gain offsets per iteration scored with the TRUE law on the training
plants, and one history row per batch.

A search samples the offset x of the log-gains from the spec's initial gains, in the box
``|x_i| <= ln(random_search_box)`` (random search's: :mod:`jaxquad.tuning.baselines`). A
batch is scored in one fixed shape (a shorter one padded by repeating its last candidate,
the padding not counted); a candidate costs one rollout per training plant. The batch's
row is the best candidate on the training plants so far (its training objective as both
``objective`` and ``true_score``); the loop scores it on the validation plants only when it
is new (:attr:`~jaxquad.tuning.search.base.Row.val`), so a batch that found nothing better
costs no validation rollouts. Each search keeps its own record of the best ``val_score`` it
was told (a composition hands it on: :mod:`jaxquad.tuning.search.tpe_cmaes`).

Resume: the sampler (CMA-ES's, TPE's) is rebuilt from its seed and replayed: every saved
batch asked again (checked against the saved candidates) and told its saved values, so
that it continues bit for bit without a rollout.
"""

from __future__ import annotations

import math

import numpy as np

from jaxquad import portable
from jaxquad.sim.batch import padded_rows
from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.objective import draw_plants, evaluate, initial_log_gains
from jaxquad.tuning.search.base import Feedback, Row, Search, Told

#: Candidates a search keeps, best first (the starts a gradient polish begins from).
RANKED = 64


def ranked(values: np.ndarray, penalty: float) -> np.ndarray:
    """Finite values an optimiser can rank: a non-finite objective (a run that produced NaN)
    ranks behind every finite one of its batch."""
    finite = values[np.isfinite(values)]
    worst = max(2.0 * penalty, 2.0 * float(finite.max())) if len(finite) else 2.0 * penalty
    return np.where(np.isfinite(values), values, worst)


def compile_population(spec: TuneSpec, devices) -> None:
    """Compile the true-law batch of one population on the training plants before the clock
    starts: the baselines the tuner is compared with run the same batch shape after it and
    find it compiled, so every row's wall time leaves this one compilation out alike."""
    from jaxquad.tuning.baselines import population_size

    g0 = portable.exp(initial_log_gains(spec))
    train = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
    evaluate(spec, np.repeat(g0[None], population_size(len(g0)), axis=0), train, devices=devices)


class BatchSearch(Search):
    """A derivative-free search of batches of ``size`` offsets; subclasses sample
    (:meth:`sample`) and learn (:meth:`learn`). ``budget``: its training rollouts."""

    #: the plain-JSON attributes that :meth:`state` saves
    KEPT = ("candidates", "best", "best_x", "kept", "val_now", "val_best", "val_x", "val_train")

    def __init__(self, spec: TuneSpec, devices, name: str, size: int, budget: int, patience):
        super().__init__(name, patience=patience, budget=budget)
        self.spec, self.devices, self.size = spec, devices, size
        self.plants = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
        self.P = spec.sweep.samples
        if budget < self.P:
            raise ValueError(
                f"a rollout budget of {budget} buys no candidate on {self.P} training plants"
            )
        self.log_g0 = initial_log_gains(spec)
        self.candidates = 0
        self.best, self.best_x = math.inf, None  # the best on the training plants
        self.kept = []  # [value, order seen, offset]: the RANKED best distinct candidates
        self.val_now = math.inf  # val_score of the current training best
        self.val_best, self.val_x, self.val_train = math.inf, None, math.inf
        self.batches = []  # [offsets, values] of every batch: the sampler's replay
        self._fresh = False

    # -- what a subclass implements
    def sample(self, n: int) -> np.ndarray:
        """(n, G) offsets from the sampler (n <= ``size``)."""
        raise NotImplementedError

    def learn(self, x: np.ndarray, values: np.ndarray) -> None:
        """Tell the sampler the batch's (n,) ranked values."""
        raise NotImplementedError

    # -- the search
    def left(self, room: int | None) -> int:
        """Candidates this search's budget and the loop's ``room`` (training rollouts left;
        None: only this search's) still buy."""
        own = self.budget // self.P - self.candidates
        return own if room is None else min(own, room // self.P)

    def done(self, k: int, room) -> bool:
        return self.left(room) <= 0

    def ask(self, room) -> np.ndarray:
        return self.sample(min(self.size, self.left(room)))

    def tell(self, k: int, candidates: np.ndarray) -> Told:
        x = np.asarray(candidates, float)
        n = len(x)
        rows = padded_rows(n, max(self.size, n))
        sets = portable.exp(self.log_g0 + x[rows])
        values = evaluate(self.spec, sets, self.plants, devices=self.devices)[:n]
        values = np.where(np.isfinite(values), values, np.inf)
        self.candidates += n
        i = int(np.argmin(values))
        self._fresh = bool(values[i] < self.best)
        if self._fresh:
            self.best, self.best_x = float(values[i]), x[i].tolist()
        self._keep(x, values)
        self.batches.append([x.tolist(), values.tolist()])
        self.learn(x, ranked(values, self.spec.options.diverged_penalty))
        theta = self.log_g0 + (x[i] if self.best_x is None else np.asarray(self.best_x))
        entry = {
            "step": k,
            "start": 0,
            "objective": self.best,
            "true_objective": self.best,
            "grad_norm": math.nan,
            "eps": math.nan,
            "gains": portable.exp(theta).tolist(),
            "step_scale": 1.0,
            "masked": None,
        }
        return Told([Row(theta, entry, None if self._fresh else self.val_now)], n * self.P)

    def judged(self, k: int, val: np.ndarray, improved: np.ndarray) -> Feedback:
        if self._fresh:
            self.val_now = float(val[0])
            if self.val_now < self.val_best:
                self.val_best, self.val_x, self.val_train = self.val_now, self.best_x, self.best
        return Feedback()

    def chosen(self) -> tuple[np.ndarray, float]:
        """(G,) log-gains of this search's candidate of least ``val_score`` and its training
        objective; without a finite ``val_score`` the best on the training plants (the
        initial gains before any)."""
        x, objective = self.best_x, self.best
        if self.val_x is not None:
            x, objective = self.val_x, self.val_train
        x = np.zeros_like(self.log_g0) if x is None else np.asarray(x, float)
        return self.log_g0 + x, objective

    def fallback(self) -> np.ndarray:
        return self.chosen()[0]

    def ranked_gains(self) -> list:
        """The gains of the best distinct candidates on the training plants, best first."""
        return [portable.exp(self.log_g0 + np.asarray(k[2])) for k in self.kept]

    def global_search(self, history: list, marks: list) -> dict:
        return {
            "rollouts": [int(m[0]) for m in marks],
            "wall_s": [float(m[1]) for m in marks],
            "objective": [e["true_objective"] for e in history],
        }

    def state(self) -> dict:
        out = {name: getattr(self, name) for name in self.KEPT}
        return {**out, "batches": self.batches}

    def load(self, state: dict) -> None:
        for name in self.KEPT:
            setattr(self, name, state[name])
        for x, values in state["batches"]:  # the sampler replayed to where it stood
            x = np.asarray(x, float)
            again = self.sample(len(x))
            if not np.array_equal(again, x):
                raise ValueError(f"{self.name}: the saved search does not replay (another seed?)")
            self.learn(x, ranked(np.asarray(values, float), self.spec.options.diverged_penalty))
        self.batches = [list(b) for b in state["batches"]]

    def _keep(self, x: np.ndarray, values: np.ndarray) -> None:
        """Fold a batch into the :data:`RANKED` best distinct candidates (finite only)."""
        seen = {tuple(k[2]) for k in self.kept}
        for i in np.flatnonzero(np.isfinite(values)):
            if tuple(x[i]) not in seen:
                seen.add(tuple(x[i]))
                self.kept.append(
                    [float(values[i]), self.candidates - len(x) + int(i), x[i].tolist()]
                )
        self.kept = sorted(self.kept, key=lambda k: (k[0], k[1]))[:RANKED]


def search_budget(spec: TuneSpec) -> tuple[int, int]:
    """The global search's rollouts and the share of them ``tpe-cmaes`` gives TPE.

    At most ``global_rollouts``; for the methods without gradient steps (whose iterations are
    the search's batches) also at most ``steps`` batches of one population
    (:func:`~jaxquad.tuning.baselines.population_size`) on the training plants. Where the
    steps bind, the budget is exactly ``steps`` batches (TPE the first ceil(steps / 2) of
    them), so that ``--steps N`` runs N iterations; else TPE gets half the rollouts."""
    from jaxquad.tuning.baselines import population_size

    o = spec.options
    if o.method.gradient_steps:
        return o.global_rollouts, o.global_rollouts // 2
    batch = population_size(len(spec.keys)) * spec.sweep.samples
    if o.steps * batch < o.global_rollouts:
        return o.steps * batch, -(-o.steps // 2) * batch
    return o.global_rollouts, max(spec.sweep.samples, o.global_rollouts // 2)
