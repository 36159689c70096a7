"""The interface every tuning method implements, so that one loop runs them all.

:func:`jaxquad.tuning.loop.run` owns what is common to every method: the rollout budget,
the history rows, the validation plants' ``val_score`` of every row and the argmin choice,
the early stop on it with the search's patience, the progress lines and the checkpoint
through the study. A search owns how candidates are proposed and moved. One iteration:

1. ``ask(room)``: the (K, G) log-gain candidates of this iteration (``room``: training
   rollouts left in the budget, None: no budget);
2. ``tell(k, candidates)``: the search scores them on its training plants (the true law for
   a derivative-free search, the smooth law's value and gradient for a gradient one) and
   returns a :class:`Told`: one :class:`Row` per candidate it reports and the rollouts;
3. the loop scores each row's candidate on the validation plants and folds it into the
   choice; ``judged(k, val, improved)`` hands the scores back (backtracking, a min-max
   round, the derivative-free searches' record of their own best) and returns a
   :class:`Feedback`;
4. unless the loop stops early, ``advance(k)`` moves to the next iterate.

``state()`` / ``load(state)`` carry everything the next iteration reads (pytrees of arrays
for an optimiser's state, plain JSON values otherwise), so that a resumed run continues bit
for bit (:mod:`jaxquad.tuning.study`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Row:
    """One history row of an iteration.

    Attributes:
        theta: (G,) log-gains of the candidate the row reports (its ``gains`` are
            ``exp(theta)``); the loop scores them on the validation plants.
        entry: the history entry without ``val_score`` (step, objective, true_objective,
            grad_norm, eps, gains, step_scale, masked, start where K > 1:
            :class:`~jaxquad.tuning.result.TuneResult`).
        val: the row's ``val_score`` if the search knows it already (the same candidate as
            an earlier row: no rollouts spent again), else None.
    """

    theta: np.ndarray
    entry: dict
    val: float | None = None


@dataclass
class Told:
    """What ``tell`` returns: the iteration's rows and its training rollouts."""

    rows: list
    rollouts: int


@dataclass
class Feedback:
    """What ``judged`` returns: rollouts it spent (a min-max round's) and whether the
    patience restarts (the training set changed, or a new phase of the search began)."""

    rollouts: int = 0
    restart: bool = False


@dataclass
class Search:
    """The base of every search (see the module docstring); subclasses override the
    methods. ``name``: the method's name in progress lines; ``patience``: iterations
    without a relative improvement of ``min_improvement`` in the best ``val_score`` before
    the loop stops (None: never); ``budget``: training rollouts the search may spend (None:
    no budget; its ``done`` decides); ``game``: the min-max adversary whose pool and rounds
    the study saves (None: none); ``prepare``: see the attribute."""

    name: str
    patience: int | None = None
    budget: int | None = None
    game: object = None
    #: Set by the loop: ``prepare(thetas)`` scores (K, G) log-gains on the validation plants
    #: ahead of the loop asking (a gradient search runs it beside its first compilation).
    prepare: object = None

    def start(self, nested) -> int:
        """A fresh run's first phase (a screen of the box, a global search); returns its
        rollouts. Not called on a resumed run. ``nested(search)``: runs another search
        through the same loop (no study) and returns its
        :class:`~jaxquad.tuning.result.TuneResult`."""
        return 0

    def done(self, k: int, room: int | None) -> bool:
        """Whether the search has no iteration k (its steps or its budget are spent)."""
        raise NotImplementedError

    def ask(self, room: int | None) -> np.ndarray:
        """(K, G) log-gains of this iteration's candidates."""
        raise NotImplementedError

    def tell(self, k: int, candidates: np.ndarray) -> Told:
        """Score ``candidates`` on the training plants; the rows of iteration k."""
        raise NotImplementedError

    def judged(self, k: int, val: np.ndarray, improved: np.ndarray) -> Feedback:
        """The rows' (K,) ``val_score`` and whether each became the loop's best."""
        return Feedback()

    def advance(self, k: int) -> None:
        """Move to the next iterate (not called when the loop stops early)."""

    def fallback(self) -> np.ndarray:
        """(G,) log-gains of the result when no row has a finite ``val_score``."""
        raise NotImplementedError

    def line(self, k: int, entries: list) -> str | None:
        """The progress line of iteration k (its entries with ``val_score``), or None."""
        return None

    def global_search(self, history: list, marks: list) -> dict:
        """The global phase's best training objective against rollouts and wall time
        (:attr:`~jaxquad.tuning.result.TuneResult.global_search`; empty: none)."""
        return {}

    def state(self) -> dict:
        """Everything the next iteration reads: name -> a pytree of arrays (an optimiser's
        state) or a plain JSON value (numbers, lists, dicts of them)."""
        return {}

    def templates(self) -> dict:
        """name -> a pytree of the structure of each array entry of :meth:`state`."""
        return {}

    def load(self, state: dict) -> None:
        """Restore what :meth:`state` returned."""


def finite_min(values) -> float:
    """The least finite value of ``values`` (inf: none)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return float(v.min()) if len(v) else math.inf
