"""What a tuning returns (:class:`TuneResult`, data only) and the smooth law's width at each
iteration (:func:`eps_at`): shared by every method (:mod:`jaxquad.tuning.loop`,
:mod:`jaxquad.tuning.search`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass
class TuneResult:
    """Outcome of :func:`tune`.

    Attributes:
        keys: canonical dotted keys of the tuned gains (``spec.keys``), G of them.
        gains: (G,) the gains of the iterate of least ``val_score`` (true law, the fixed
            validation plants: :mod:`jaxquad.tuning.validation`).
        history: one dict per iteration: step, objective (smooth law), true_objective
            (training plants), val_score, grad_norm (log-gain units), masked (plants whose
            gradient was masked; None without a gradient), eps, gains (list of G),
            step_scale.
        rollouts: rollouts used (gradient and true-law ones, multi-start and adversary
            rounds included).
        wall_s: wall time of the optimisation [s] (compilation included).
        rounds: the adversary's :class:`~jaxquad.tuning.adversary.Round` s (min-max tuning;
            empty without ``[tune] adversary``).
        marks: (rollouts, wall time [s]) so far after each history entry.
        global_search: the derivative-free search of ``cmaes``, ``sep-cmaes``,
            ``tpe-cmaes`` and ``cmaes-gradient`` (its first phase): its best training
            objective (true law) after each batch against the rollouts and wall time so far
            (:meth:`~jaxquad.tuning.search.base.Search.global_search`); empty otherwise.
    """

    keys: list
    gains: np.ndarray
    history: list
    rollouts: int
    wall_s: float
    rounds: list = dataclasses.field(default_factory=list)
    marks: list = dataclasses.field(default_factory=list)
    global_search: dict = dataclasses.field(default_factory=dict)


def eps_at(opts, k: int) -> float:
    """The smooth-law width at iteration k: geometric from eps_start to eps_end."""
    frac = k / max(opts.steps - 1, 1)
    return opts.eps_start * (opts.eps_end / opts.eps_start) ** frac
