"""Derivative-free baselines for the tuner: CMA-ES and TPE at a rollout budget.

Both search the parameterisation random search samples from
(:func:`~jaxquad.tuning.objective.random_search`): the offset x of the log-gains from
the spec's initial gains, in the box ``|x_i| <= ln(random_search_box)``, so gains lie in
``[g0/box, g0*box]``. Every candidate is scored as random search scores it: the robust
objective on the training plants with the TRUE law
(:func:`~jaxquad.tuning.objective.evaluate`). Given a ``validation``
(:class:`~jaxquad.tuning.validation.Validation`), every new best on the training plants is
also scored on the validation plants, the result is the one of least ``val_score`` and the
patience counts on it; without one, the result is the best candidate seen on the training
plants.

* :func:`cmaes_search`: CMA-ES (the ``cmaes`` package; or its separable variant, a
  diagonal covariance), mean at the initial gains (x = 0),
  step size sigma0 = ln(box) / 2 (a quarter of the box's width), the box as bounds, its
  default population 4 + floor(3 ln G) for G gains;
* :func:`tpe_search`: optuna's Tree-structured Parzen Estimator (multivariate, with the
  constant liar for the trials asked together), driven by ask and tell.

Both evaluate a whole population (TPE: the same number of trials) in one batched call, so a
search compiles one batch shape and dispatches once per generation, never per candidate. A
candidate costs one rollout per training plant; a budget of R rollouts buys
``R // plants`` candidates, all of them spent: a last, shorter batch is padded to the
population's shape by repeating its last candidate (the padding is not counted, as
:func:`~jaxquad.sim.batch.simulate_batch` does not count its own padding rows).
"""

from __future__ import annotations

import math
import time
import warnings
from typing import NamedTuple

import numpy as np

from jaxquad import portable
from jaxquad.sim.batch import padded_rows
from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.objective import evaluate, initial_log_gains


class SearchResult(NamedTuple):
    """A baseline's outcome.

    Attributes:
        gains: (G,) the best candidate's gains (``spec.keys`` order), as random search's.
        objective: its robust objective on the training plants (true law).
        rollouts: rollouts spent (candidates x training plants).
        best_so_far: the best training objective after each batch of candidates.
        wall_s: the search's wall time after each batch [s] (its first batch's compilation
            included).
        ranked: the gains of the best distinct candidates seen, best first (at most
            :data:`RANKED`; the starts a gradient polish begins from).
        ranked_objective: their training objectives, in the same order.
        best_gains: the (G,) gains of the best candidate after each batch.
        val_scores: the ``val_score`` of that candidate after each batch (empty without a
            validation batch).
        val_score: the result's ``val_score`` (NaN without a validation batch).
        val_rollouts: the rollouts of ``rollouts`` spent on the validation plants.
    """

    gains: np.ndarray
    objective: float
    rollouts: int
    best_so_far: list[float]
    wall_s: list[float] = []
    ranked: list = []
    ranked_objective: list = []
    best_gains: list = []
    val_scores: list = []
    val_score: float = math.nan
    val_rollouts: int = 0

    def curve(self) -> dict:
        """The best training objective after each batch against the rollouts and the wall
        time so far (:attr:`~jaxquad.tuning.heldout.Comparison.curves`); batches are equal
        but the last."""
        n = len(self.best_so_far)
        per = -(-self.rollouts // max(n, 1))
        rollouts = [min(per * (i + 1), self.rollouts) for i in range(n)]
        return {"rollouts": rollouts, "wall_s": list(self.wall_s), "objective": self.best_so_far}


def population_size(n_gains: int) -> int:
    """CMA-ES's default population for ``n_gains`` dimensions, 4 + floor(3 ln G): the batch of
    candidates both baselines evaluate per call."""
    return 4 + int(math.floor(3 * math.log(n_gains)))


#: Candidates a search keeps, best first (:attr:`SearchResult.ranked`).
RANKED = 64


class _Scorer:
    """True-law training objectives of batches of log-gain offsets, in one fixed batch shape,
    keeping the best candidate seen."""

    def __init__(
        self, spec: TuneSpec, plants: dict, size: int, devices, on_batch=None, validation=None
    ):
        self.spec, self.plants, self.size, self.devices = spec, plants, size, devices
        self.on_batch = on_batch  # called after every batch (a progress bar's step)
        self.validation = validation
        self.val_now = math.inf  # val_score of the current training best
        self.val_best, self.val_x, self.val_train = math.inf, None, math.inf
        self.val_scores: list[float] = []
        self.val_rollouts = 0
        self.log_g0 = initial_log_gains(spec)
        self.plants_n = len(next(iter(plants.values())))
        self.candidates = 0
        self.best_x, self.best = None, math.inf
        self.best_so_far: list[float] = []
        self.wall_s: list[float] = []
        self.kept: list[tuple[float, int, np.ndarray]] = []  # (value, order seen, offset)
        self.best_gains: list[np.ndarray] = []
        self.t0 = time.time()

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(k,) objectives of the (k, G) offsets (k <= size; non-finite ones as +inf)."""
        k = len(x)
        rows = padded_rows(k, max(self.size, k))
        sets = portable.exp(self.log_g0 + x[rows])
        values = evaluate(self.spec, sets, self.plants, devices=self.devices)[:k]
        values = np.where(np.isfinite(values), values, np.inf)
        self.candidates += k
        i = int(np.argmin(values))
        if values[i] < self.best:
            self.best, self.best_x = float(values[i]), x[i].copy()
            if self.validation is not None:
                self._validate()
        self.best_so_far.append(self.best)
        if self.validation is not None:
            self.val_scores.append(self.val_now)
        self.wall_s.append(time.time() - self.t0)
        self.best_gains.append(
            portable.exp(self.log_g0 + (x[i] if self.best_x is None else self.best_x))
        )
        self._keep(x, values)
        if self.on_batch is not None:
            self.on_batch()
        return values

    def _validate(self) -> None:
        """Score the new training best on the validation plants; keep it if it is the best
        there."""
        gains = portable.exp(self.log_g0 + self.best_x)
        self.val_now = float(self.validation.score(gains[None])[0])
        self.val_rollouts += self.spec.options.validation_plants
        if self.val_now < self.val_best:
            self.val_best, self.val_x, self.val_train = self.val_now, self.best_x, self.best

    @property
    def selected(self) -> float:
        """What chooses the result and counts the patience: the best ``val_score`` with a
        validation batch, else the best training objective."""
        return self.best if self.validation is None else self.val_best

    def _keep(self, x: np.ndarray, values: np.ndarray) -> None:
        """Fold a batch into the :data:`RANKED` best distinct candidates (finite only)."""
        seen = {tuple(k[2]) for k in self.kept}
        for i in np.flatnonzero(np.isfinite(values)):
            if tuple(x[i]) not in seen:
                seen.add(tuple(x[i]))
                self.kept.append((float(values[i]), self.candidates - len(x) + int(i), x[i].copy()))
        self.kept = sorted(self.kept, key=lambda k: (k[0], k[1]))[:RANKED]

    def result(self) -> SearchResult:
        x, objective = self.best_x, self.best
        if self.validation is not None and self.val_x is not None:
            x, objective = self.val_x, self.val_train
        x = np.zeros_like(self.log_g0) if x is None else x
        validated = self.validation is not None
        return SearchResult(
            gains=portable.exp(self.log_g0 + x),
            objective=objective,
            rollouts=self.candidates * self.plants_n + self.val_rollouts,
            best_so_far=self.best_so_far,
            wall_s=self.wall_s,
            ranked=[portable.exp(self.log_g0 + k[2]) for k in self.kept],
            ranked_objective=[k[0] for k in self.kept],
            best_gains=self.best_gains,
            val_scores=self.val_scores,
            val_score=self.val_best if validated else math.nan,
            val_rollouts=self.val_rollouts,
        )


def _ranked(values: np.ndarray, penalty: float) -> np.ndarray:
    """Finite values an optimiser can rank: a non-finite objective (a run that produced NaN)
    ranks behind every finite one of its batch."""
    finite = values[np.isfinite(values)]
    worst = max(2.0 * penalty, 2.0 * float(finite.max())) if len(finite) else 2.0 * penalty
    return np.where(np.isfinite(values), values, worst)


def _candidates(rollouts_budget: int, plants: dict) -> int:
    n = len(next(iter(plants.values())))
    if rollouts_budget < n:
        raise ValueError(
            f"a rollout budget of {rollouts_budget} buys no candidate on {n} training plants"
        )
    return rollouts_budget // n


def cmaes_search(
    spec: TuneSpec,
    rollouts_budget: int,
    plants: dict,
    seed: int,
    devices: int | None = None,
    wall_budget: float | None = None,
    patience: int | None = None,
    min_improvement: float = 0.0,
    mean: np.ndarray | None = None,
    sigma: float | None = None,
    separable: bool = False,
    on_batch=None,
    validation=None,
) -> SearchResult:
    """CMA-ES over the log-gain offsets (module docstring) with at most ``rollouts_budget``
    rollouts on the training ``plants`` (true law; batches sharded over ``devices``, None:
    all). Deterministic for a given seed; with ``wall_budget`` [s] it also stops at the
    first generation that ends past that wall time (its rollouts then depend on the
    machine); with ``patience``, after that many generations in which the best did not
    improve by ``min_improvement`` (relative) on the best at the last such improvement.
    ``mean``, ``sigma``: the search's start (a (G,) log-gain offset, default 0: the initial
    gains) and step size (default ln(box) / 2). ``separable``: sep-CMA-ES (Ros & Hansen,
    2008; ``cmaes.SepCMA``), which adapts a diagonal covariance only: fewer parameters to
    learn from the same generations, so it gets further on nearly separable objectives, as
    a sum of per-channel terms is (benchmarks/README.md, note 36). ``on_batch``: called
    with no argument after every batch (a progress bar's step), or None. ``validation``:
    the :class:`~jaxquad.tuning.validation.Validation` that chooses the result and counts
    the patience (module docstring), or None."""
    from cmaes import CMA, SepCMA

    candidates = _candidates(rollouts_budget, plants)
    G = len(spec.keys)
    box = math.log(spec.options.random_search_box)
    cma = (SepCMA if separable else CMA)(
        mean=np.zeros(G) if mean is None else np.clip(mean, -box, box),
        sigma=box / 2 if sigma is None else sigma,
        bounds=np.tile([-box, box], (G, 1)),
        population_size=population_size(G),
        seed=seed,
    )
    lam = cma.population_size
    score = _Scorer(spec, plants, lam, devices, on_batch, validation)
    stale, reference = 0, math.inf
    while candidates - score.candidates >= lam:
        if wall_budget is not None and score.wall_s and score.wall_s[-1] >= wall_budget:
            return score.result()
        if patience is not None and stale >= patience:
            return score.result()
        x = np.array([cma.ask() for _ in range(lam)])
        values = _ranked(score(x), spec.options.diverged_penalty)
        cma.tell(list(zip(x, values)))
        if score.selected < reference * (1 - min_improvement):
            stale, reference = 0, score.selected
        else:
            stale += 1
    left = candidates - score.candidates
    if left and wall_budget is None:  # the rest of the budget: sampled, not told
        score(np.array([cma.ask() for _ in range(left)]))
    return score.result()


def tpe_search(
    spec: TuneSpec,
    rollouts_budget: int,
    plants: dict,
    seed: int,
    devices: int | None = None,
    on_batch=None,
    validation=None,
) -> SearchResult:
    """optuna's TPE over the log-gain offsets (module docstring) with at most
    ``rollouts_budget`` rollouts on the training ``plants`` (true law; batches sharded over
    ``devices``, None: all), in batches of :func:`population_size` trials asked together.
    Deterministic for a given seed. ``on_batch``, ``validation``: as :func:`cmaes_search`'s."""
    import optuna

    candidates = _candidates(rollouts_budget, plants)
    G = len(spec.keys)
    box = math.log(spec.options.random_search_box)
    batch = population_size(G)
    names = [f"x{i}" for i in range(G)]
    space = {n: optuna.distributions.FloatDistribution(-box, box) for n in names}
    score = _Scorer(spec, plants, batch, devices, on_batch, validation)
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            # multivariate and constant_liar are flagged experimental by some optuna versions
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            sampler = optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
            study = optuna.create_study(direction="minimize", sampler=sampler)
            while score.candidates < candidates:
                k = min(batch, candidates - score.candidates)
                trials = [study.ask(space) for _ in range(k)]
                x = np.array([[t.params[n] for n in names] for t in trials])
                values = _ranked(score(x), spec.options.diverged_penalty)
                for t, v in zip(trials, values):
                    study.tell(t, float(v))
    finally:
        optuna.logging.set_verbosity(verbosity)
    return score.result()


__all__ = ["SearchResult", "cmaes_search", "population_size", "tpe_search"]
