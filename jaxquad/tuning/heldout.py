"""The tuned gains on held-out plants, with the true law: :func:`compare` scores the initial
gains, the tuned gains, and random search (the tuner's rollouts and 10x), CMA-ES (1x, 3x,
10x and the tuner's wall time) and TPE (1x, 3x) (:mod:`jaxquad.tuning.baselines`; TPE's
cost grows with the square of its trials, so 10x of a CMA-ES-sized budget would take
longer than every other row together) (with ``[tune] adversary``, also plain
tuning with the mean and with CVaR at the same rollouts: :func:`plain_tuning`), into a
:class:`Comparison` (data) with its plain sentences: :func:`verdict`, :func:`cmaes_target`
(does the tuner reach CMA-ES's held-out objective with at most a third of its rollouts?),
:func:`minmax_verdict`.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxquad import portable
from jaxquad._xla.precision import float64
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Statistic
from jaxquad.spec.values import public_key
from jaxquad.tuning import baselines as tune_baselines
from jaxquad.tuning.loop import TuneResult, _tune
from jaxquad.tuning.objective import (
    draw_plants,
    evaluate_per_plant,
    initial_log_gains,
    random_search,
    robust_statistic,
    stability_share,
)
from jaxquad.tuning.verdicts import cmaes_target, minmax_verdict, verdict, wall_time_target

#: The baselines beside random search (:mod:`jaxquad.tuning.baselines`): label prefix,
#: search function name, (budget as a multiple of the tuner's, seed offset) per run. CMA-ES
#: also runs at 3x: the budget at which the target (:func:`cmaes_target`) is judged.
BASELINES = (
    ("CMA-ES", "cmaes_search", ((1, 9), (3, 13), (10, 10))),
    ("TPE (optuna)", "tpe_search", ((1, 11), (3, 12))),
)
#: The CMA-ES run given the tuner's wall time instead of a rollout budget (seed offset 14):
#: the comparison at equal wall time; its rollouts are whatever that time bought.
EQUAL_WALL_SEED = 14


@dataclass(frozen=True)
class Comparison:
    """Gain sets scored on the held-out plants with the TRUE law (:func:`compare`).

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


def compare(
    spec: TuneSpec,
    result: TuneResult,
    devices: int | None = None,
    baselines: bool | str = True,
    progress=None,
) -> Comparison:
    """Score the initial gains, ``result``'s gains and random search with the same and with
    10x its rollouts (best on the training plants) on the held-out plants, true law; with
    ``baselines`` (True or ``"all"``; ``"cmaes"``: CMA-ES only; False or ``"none"``: neither),
    also CMA-ES (at 1x, 3x, 10x and the tuner's wall time) and TPE (1x and 3x)
    (:mod:`jaxquad.tuning.baselines`); every batch split over ``devices`` local devices
    (None: all). ``progress``: called with one line per baseline search (None: silent)."""
    with float64(spec.settings.x64):
        return _compare(spec, result, devices, baselines, progress)


def _timed(f, *args, **kwargs):
    t0 = time.time()
    out = f(*args, **kwargs)
    return out, time.time() - t0


@dataclass
class _Sets:
    """The gain sets compared, in ``labels`` order, with their rollouts and wall times."""

    labels: list
    gains: list
    rollouts: list
    wall: list
    curves: dict = dataclasses.field(default_factory=dict)

    def add(self, label: str, gains, rollouts: int, wall: float) -> None:
        self.labels.append(label)
        self.gains.append(gains)
        self.rollouts.append(rollouts)
        self.wall.append(wall)


def _compare(
    spec: TuneSpec, result: TuneResult, devices: int | None, baselines=True, progress=None
) -> Comparison:
    b = spec.sweep.samples
    train = draw_plants(spec, b, spec.sweep.seed)
    heldout = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)
    n_same = max(1, result.rollouts // b)  # candidates for the same rollout budget
    sets, searches_wall = _random_searches(spec, result, train, n_same, devices)
    if baselines not in (False, "none"):
        only = "CMA-ES" if baselines == "cmaes" else None
        _baselines(spec, sets, train, n_same * b, devices, progress, only)
    iterations = [len(result.history)]  # min-max's, then the plain runs'
    if spec.options.adversary is not None:
        iterations += _plain_runs(spec, sets, result.rollouts, devices, progress)
    return _scored(spec, result, sets, heldout, searches_wall, iterations, devices)


def _random_searches(spec: TuneSpec, result: TuneResult, train: dict, n_same: int, devices):
    """The initial gains, the tuned gains and random search with the same and with 10x the
    tuner's rollouts (best on the training plants); returns them and the searches' wall
    time [s]."""
    b = spec.sweep.samples
    budgets = (n_same * b, 10 * n_same * b)
    (rs1, _), rs1_wall = _timed(
        random_search, spec, n_same, train, seed=spec.sweep.seed + 7, devices=devices
    )
    (rs10, _), rs10_wall = _timed(
        random_search, spec, 10 * n_same, train, seed=spec.sweep.seed + 8, devices=devices
    )
    table_i = portable.exp(initial_log_gains(spec))
    labels = [
        "initial (spec/Table I) gains",
        "tuned gains" + (" (min-max)" if spec.options.adversary is not None else ""),
        f"random search, {budgets[0]} rollouts",
        f"random search, {budgets[1]} rollouts",
    ]
    sets = _Sets(
        labels,
        [table_i, result.gains, rs1, rs10],
        [0, result.rollouts, *budgets],
        [0.0, result.wall_s, rs1_wall, rs10_wall],
    )
    return sets, rs1_wall + rs10_wall


def _baselines(
    spec: TuneSpec, sets: _Sets, train: dict, budget1: int, devices, progress, only=None
):
    """CMA-ES and TPE at multiples of the tuner's budget (:data:`BASELINES`; ``only``: the
    one of that name), into ``sets``."""
    for name, function, runs in BASELINES:
        if only is not None and name != only:
            continue
        search = getattr(tune_baselines, function)
        for times, offset in runs:
            budget = times * budget1
            found, seconds = _timed(
                search, spec, budget, train, seed=spec.sweep.seed + offset, devices=devices
            )
            label = f"{name}, {budget} rollouts"
            if progress:
                progress(f"{label}: training objective {found.objective:.5g}, {seconds:.0f} s")
            sets.add(label, found.gains, found.rollouts, seconds)
            sets.curves[label] = found.curve()
        if name == "CMA-ES":
            _equal_wall(spec, sets, train, budget1, devices, progress)


def _equal_wall(spec: TuneSpec, sets: _Sets, train: dict, budget1: int, devices, progress):
    """CMA-ES for the tuner's wall time (``sets.wall[1]``; at most 100x its rollouts)."""
    wall = sets.wall[1]
    found, seconds = _timed(
        tune_baselines.cmaes_search,
        spec,
        100 * budget1,
        train,
        seed=spec.sweep.seed + EQUAL_WALL_SEED,
        devices=devices,
        wall_budget=wall,
    )
    label = f"CMA-ES, equal wall time ({found.rollouts} rollouts)"
    if progress:
        progress(f"{label}: training objective {found.objective:.5g}, {seconds:.0f} s")
    sets.add(label, found.gains, found.rollouts, seconds)
    sets.curves[label] = found.curve()


def _plain_runs(spec: TuneSpec, sets: _Sets, budget: int, devices, progress) -> list[int]:
    """Plain tuning with the mean and with CVaR at the min-max run's rollouts, into
    ``sets``; returns their iterations."""
    iterations = []
    for statistic in ("mean", "cvar"):
        plain, plain_wall = _timed(plain_tuning, spec, budget, statistic, devices)
        label = f"{_plain_label(spec, statistic)}, {plain.rollouts} rollouts"
        if progress:
            progress(f"{label}: {len(plain.history)} iterations, {plain_wall:.0f} s")
        sets.add(label, plain.gains, plain.rollouts, plain.wall_s)
        iterations.append(len(plain.history))
    return iterations


def _scored(
    spec: TuneSpec,
    result: TuneResult,
    sets: _Sets,
    heldout: dict,
    searches_wall: float,
    iterations: list,
    devices,
) -> Comparison:
    """Every set on the held-out plants with the true law, as a :class:`Comparison`."""
    labels, rollouts = sets.labels, sets.rollouts
    gains = np.stack(sets.gains)
    per = evaluate_per_plant(spec, gains, heldout, devices=devices)
    o = spec.options
    values = np.array(
        [float(robust_statistic(jnp.asarray(row), o.statistic, o.cvar_level)) for row in per]
    )
    cvar = [float(robust_statistic(jnp.asarray(row), "cvar", o.cvar_level)) for row in per]
    holds = None
    if spec.options.stability_weight > 0:
        holds = stability_share(spec, gains, heldout, devices).tolist()
    cma = [(float(v), r) for lab, v, r in zip(labels, values, rollouts) if lab.startswith("CMA")]
    return Comparison(
        labels=labels,
        gains={
            lab: dict(zip([public_key(k) for k in spec.keys], map(float, g)))
            for lab, g in zip(labels, gains)
        },
        heldout_objective=values.tolist(),
        change_vs_initial=(values / values[0] - 1).tolist(),
        rollouts=rollouts,
        stability_holds=holds,
        random_search_wall_s=searches_wall,
        warnings=verdict(spec, values),
        wall_s=sets.wall,
        target=cmaes_target(float(values[1]), result.rollouts, cma) if cma else "",
        heldout_mean=per.mean(axis=1).tolist(),
        heldout_cvar=cvar,
        heldout_worst=per.max(axis=1).tolist(),
        minmax="" if o.adversary is None else minmax_verdict(spec, per, rollouts, iterations),
        curves=sets.curves,
        wall_target=_wall_target(labels, values, sets.wall),
    )


def _wall_target(labels: list, values: np.ndarray, wall: list) -> str:
    """:func:`wall_time_target` of the tuned gains (row 1) against every search baseline
    (random search, CMA-ES, TPE; not min-max's plain runs); empty without CMA-ES."""
    rows = [
        (lab, float(v), float(w))
        for lab, v, w in zip(labels[2:], values[2:], wall[2:])
        if lab.startswith(("random search", "CMA-ES", "TPE"))
    ]
    if not any(lab.startswith("CMA-ES") for lab, _, _ in rows):
        return ""
    return wall_time_target(float(values[1]), float(wall[1]), rows)


def plain_tuning(spec: TuneSpec, budget: int, statistic: str, devices=None) -> TuneResult:
    """Plain robust tuning (no adversary) of ``spec`` with ``statistic`` (mean or cvar) and as
    many iterations as fit ``budget`` rollouts (2 B an iteration, after the multi-start's);
    it may stop earlier on patience, as any run of the tuner."""
    o = spec.options
    b = spec.sweep.samples
    start = (o.init_candidates + 1) * b if o.init_candidates else 0
    steps = max(1, round((budget - start) / (2 * b)))
    options = dataclasses.replace(o, adversary=None, statistic=Statistic(statistic), steps=steps)
    return _tune(dataclasses.replace(spec, options=options), None, devices)


def _plain_label(spec: TuneSpec, statistic: str) -> str:
    if statistic == "mean":
        return "plain tuning (mean)"
    return f"plain tuning (CVaR {spec.options.cvar_level:g})"
