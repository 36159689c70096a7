"""What a tuning's held-out comparison is, as data (:class:`Comparison`), and how it is
judged from the gain sets' per-plant costs on the held-out plants (:func:`judged`): every
statistic, every paired comparison of the tuned gains (:mod:`jaxquad.tuning.pairs`) and
every sentence they decide (:mod:`jaxquad.tuning.verdicts`). Pure: the rollouts are
:mod:`jaxquad.tuning.heldout`'s, so hand-made costs give the sentences they imply."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.values import public_key
from jaxquad.tuning import pairs as tune_pairs
from jaxquad.tuning.objective import robust_statistic
from jaxquad.tuning.result import TuneResult
from jaxquad.tuning.verdicts import (
    cmaes_target,
    gradient_goal,
    minmax_verdict,
    verdict,
    wall_time_target,
)

#: The label prefixes of the rows that are searches with a seed (random search, CMA-ES,
#: sep-CMA-ES, TPE).
SEARCH_ROWS = ("random search", "CMA-ES", "sep-CMA-ES", "TPE")
#: The label prefix of the sep-CMA-ES run a gradient method is judged against.
SEP_CMAES_EQUAL_WALL = "sep-CMA-ES, equal wall time"


@dataclass(frozen=True)
class Comparison:
    """Gain sets scored on the held-out plants with the TRUE law
    (:func:`~jaxquad.tuning.heldout.compare`, or :func:`judged` of hand-made costs).

    Attributes (one entry per gain set, in ``labels`` order):
        labels: initial gains, tuned gains, random search (same budget), random search (10x),
            then (with baselines) CMA-ES at the same budget, 3x, 10x and the tuner's wall
            time, and TPE at the same budget and 3x.
        gains: ``{label: {public gain key: value}}``.
        heldout_objective: robust objective on the held-out plants (objective units).
        change_vs_initial: objective / objective of the initial gains - 1 (a fraction;
            negative: lower, i.e. better, than the initial gains: -0.814 is "-81.4 %").
        rollouts: rollouts each set cost (0 for the initial gains).
        stability_holds: share of held-out plants on which (3.4) holds in every tuned channel,
            or None (computed only when ``stability_weight`` > 0).
        random_search_wall_s: wall time of both random searches [s].
        warnings: :func:`verdict`'s statements.
        wall_s: wall time of finding each set [s] (0 for the initial gains; the tuner's
            ``wall_s``; each search's on the training plants, compilation included where it
            compiled a batch shape first; the held-out scoring excluded).
        target: :func:`cmaes_target`'s sentence (empty without the baselines).
        heldout_mean, heldout_cvar, heldout_worst: the mean, the CVaR at ``cvar_level`` and
            the largest per-plant J over the held-out plants (true law), per gain set.
        minmax: with ``[tune] adversary``, :func:`minmax_verdict`'s sentence (the rows
            "plain tuning (mean)" and "plain tuning (CVaR)" then close ``labels``).
        curves: ``{label: {"rollouts": [...], "wall_s": [...], "objective": [...]}}`` of
            every CMA-ES and TPE run: its best training objective (true law) after each
            batch, against its rollouts and wall time so far (the convergence figure).
        wall_target: :func:`~jaxquad.tuning.verdicts.wall_time_target`'s sentence (empty
            without the baselines).
        heldout_per_plant: (sets, plants) the per-plant J of every set on the held-out
            plants (true law), from which every statistic above and every pair is computed.
        paired: the tuned gains against every other set (``labels`` order, the tuned row
            left out), each :meth:`~jaxquad.paired.Paired.as_dict` ``{baseline, statistic,
            ratio, ci95: [lo, hi], verdict}``, ratio tuned / baseline of the tuning's
            robust statistic over the held-out plants.
        seeds: seeds each stochastic search ran (``jaxquad tune --seeds``).
        seed_spread: ``{label: [held-out objective of each seed]}`` for every row that is a
            stochastic search (the first value the row's own); rows left out are
            deterministic (the initial gains, a plain gradient run).
        sensitivity: the tuned gains' 1-D scans across the box on the held-out plants
            (:meth:`~jaxquad.tuning.sensitivity.Scan.as_dict`; empty when not scanned).
        gradient_goal: for a gradient method with the baselines, :func:`gradient_goal`'s
            sentence against the sep-CMA-ES run given the tuner's wall time (empty
            otherwise).
    """

    labels: list[str]
    gains: dict[str, dict[str, float]]
    heldout_objective: list[float]
    change_vs_initial: list[float]
    rollouts: list[int]
    stability_holds: list[float] | None
    random_search_wall_s: float
    warnings: list[str]
    wall_s: list[float] = dataclasses.field(default_factory=list)
    target: str = ""
    heldout_mean: list[float] = dataclasses.field(default_factory=list)
    heldout_cvar: list[float] = dataclasses.field(default_factory=list)
    heldout_worst: list[float] = dataclasses.field(default_factory=list)
    minmax: str = ""
    curves: dict = dataclasses.field(default_factory=dict)
    wall_target: str = ""
    heldout_per_plant: list = dataclasses.field(default_factory=list)
    paired: list = dataclasses.field(default_factory=list)
    seeds: int = 1
    seed_spread: dict = dataclasses.field(default_factory=dict)
    sensitivity: dict = dataclasses.field(default_factory=dict)
    gradient_goal: str = ""


def judged(
    spec: TuneSpec,
    result: TuneResult,
    sets,
    per: np.ndarray,
    holds=None,
    searches_wall: float = 0.0,
    iterations: list | None = None,
    seeds: int = 1,
    spread: dict | None = None,
    scan=None,
) -> Comparison:
    """The :class:`Comparison` of the gain sets ``sets`` from their (S, n) per-plant J on
    the held-out plants ``per`` (row 1 the tuned gains): every statistic, every paired
    comparison of the tuned gains and every sentence computed from them (what
    :func:`~jaxquad.tuning.heldout.compare` flew, or hand-made data). ``holds``: the (3.4) shares or None;
    ``iterations``: min-max's and the plain runs' (with an adversary); ``seeds``,
    ``spread``: as :attr:`Comparison.seed_spread`; ``scan``: a
    :class:`~jaxquad.tuning.sensitivity.Scan` or None."""
    labels, rollouts = sets.labels, sets.rollouts
    per = np.asarray(per, dtype=float)
    o = spec.options
    values = np.array(
        [float(robust_statistic(jnp.asarray(row), o.statistic, o.cvar_level)) for row in per]
    )
    cvar = [float(robust_statistic(jnp.asarray(row), "cvar", o.cvar_level)) for row in per]
    pairs = tune_pairs.against_tuned(spec, labels, per)
    by_row = dict(zip([j for j in range(len(labels)) if j != tune_pairs.TUNED], pairs))
    return Comparison(
        labels=labels,
        gains={
            lab: dict(zip([public_key(k) for k in spec.keys], map(float, g)))
            for lab, g in zip(labels, sets.gains)
        },
        heldout_objective=values.tolist(),
        change_vs_initial=(values / values[0] - 1).tolist(),
        rollouts=rollouts,
        stability_holds=holds,
        random_search_wall_s=searches_wall,
        wall_s=sets.wall,
        heldout_mean=per.mean(axis=1).tolist(),
        heldout_cvar=cvar,
        heldout_worst=per.max(axis=1).tolist(),
        curves=sets.curves,
        heldout_per_plant=per.tolist(),
        paired=[p.as_dict() for p in pairs],
        seeds=seeds,
        seed_spread={} if spread is None else spread,
        sensitivity={} if scan is None else scan.as_dict(),
        **_sentences(spec, result, sets, values, per, by_row, iterations),
    )


def _sentences(spec, result, sets, values, per, by_row: dict, iterations) -> dict:
    """The comparison's sentences, each decided by its pairs (``by_row``: row ->
    :class:`~jaxquad.paired.Paired` of the tuned gains against that row): the warnings, the
    CMA-ES target, the equal-wall-time target and min-max's verdict."""
    labels, rollouts = sets.labels, sets.rollouts
    cma = [
        (float(values[j]), rollouts[j], by_row[j])
        for j, lab in enumerate(labels)
        if lab.startswith("CMA")
    ]
    o = spec.options
    return {
        "warnings": verdict(spec, values, (by_row[0], by_row[2])),
        "target": cmaes_target(float(values[1]), result.rollouts, cma) if cma else "",
        "minmax": ""
        if o.adversary is None
        else minmax_verdict(spec, per, rollouts, iterations or [0, 0, 0]),
        "wall_target": _wall_target(labels, values, sets.wall, by_row),
        "gradient_goal": _gradient_goal(labels, values, sets.wall, by_row),
    }


def _gradient_goal(labels: list, values: np.ndarray, wall: list, by_row: dict) -> str:
    """:func:`gradient_goal` of the tuned gains (row 1) against the sep-CMA-ES row given the
    tuner's wall time; empty when there is none (no gradient method, or no baselines)."""
    for j, lab in enumerate(labels):
        if lab.startswith(SEP_CMAES_EQUAL_WALL):
            return gradient_goal(float(values[1]), float(wall[1]), float(values[j]), by_row[j])
    return ""


def _wall_target(labels: list, values: np.ndarray, wall: list, by_row: dict) -> str:
    """:func:`wall_time_target` of the tuned gains (row 1) against every search baseline
    (random search, CMA-ES, TPE; not min-max's plain runs), with the pairs ``by_row`` (row
    -> :class:`~jaxquad.paired.Paired`); empty without CMA-ES."""
    rows = [
        (labels[j], float(values[j]), float(wall[j]), by_row[j])
        for j in range(2, len(labels))
        if labels[j].startswith(SEARCH_ROWS)
    ]
    if not any(r[0].startswith("CMA-ES") for r in rows):
        return ""
    return wall_time_target(float(values[1]), float(wall[1]), rows)
