"""The tuned gains on held-out plants, with the true law: :func:`compare` scores the initial
gains, the tuned gains, and random search (the tuner's rollouts and 10x), CMA-ES (1x, 3x,
10x and the tuner's wall time) and TPE (1x, 3x) (:mod:`jaxquad.tuning.baselines`; TPE's
cost grows with the square of its trials, so 10x of a CMA-ES-sized budget would take
longer than every other row together) (with ``[tune] adversary``, also plain
tuning with the mean and with CVaR at the same rollouts: :func:`plain_tuning`), into a
:class:`Comparison` (data, :mod:`jaxquad.tuning.comparison`) with its plain sentences: :func:`verdict`, :func:`cmaes_target`
(does the tuner reach CMA-ES's held-out objective with at most a third of its rollouts?),
:func:`minmax_verdict`, each decided by a paired comparison over the held-out plants
(:mod:`jaxquad.tuning.pairs`; every set flies the same plants in one batch). With
``seeds`` > 1 every stochastic search (random search, CMA-ES, TPE, and the tuner itself
when its method draws at random) runs that many seeds, all scored in the same batch: the
table's rows are the first seed's, :attr:`Comparison.seed_spread` holds every seed's
held-out objective. The tuned gains' 1-D scans across the box
(:mod:`jaxquad.tuning.sensitivity`) close the comparison.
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
from jaxquad.spec.tune_options import Method, Statistic
from jaxquad.tuning import baselines as tune_baselines
from jaxquad.tuning import sensitivity as tune_sensitivity
from jaxquad.tuning.comparison import SEARCH_ROWS, SEP_CMAES_EQUAL_WALL, Comparison, judged
from jaxquad.tuning.loop import TuneResult, run
from jaxquad.tuning.objective import (
    draw_plants,
    evaluate_per_plant,
    initial_log_gains,
    random_search,
    robust_statistic,
    stability_share,
)
from jaxquad.tuning.verdicts import (  # noqa: F401  (this module's sentences, re-exported)
    cmaes_target,
    minmax_verdict,
    verdict,
    wall_time_target,
)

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
#: The same for sep-CMA-ES, run beside it when the tuner is a gradient method.
SEP_EQUAL_WALL_SEED = 15
#: Seed k of a stochastic search (``seeds`` > 1) adds k times this to each of its seeds
#: (k = 0: the run the table shows, the seeds above).
SEED_STRIDE = 1000


def compare(
    spec: TuneSpec,
    result: TuneResult,
    devices: int | None = None,
    baselines: bool | str = True,
    progress=None,
    seeds: int = 1,
    sensitivity: bool = True,
) -> Comparison:
    """Score the initial gains, ``result``'s gains and random search with the same and with
    10x its rollouts (best on the training plants) on the held-out plants, true law; with
    ``baselines`` (True or ``"all"``; ``"cmaes"``: CMA-ES only; False or ``"none"``: neither),
    also CMA-ES (at 1x, 3x, 10x and the tuner's wall time) and TPE (1x and 3x)
    (:mod:`jaxquad.tuning.baselines`); every batch split over ``devices`` local devices
    (None: all). ``progress``: called with one line per baseline search (None: silent).
    ``seeds``: seeds of every stochastic search (the tuner's too, when
    :func:`stochastic_tuner`); ``sensitivity``: also scan the tuned gains across the box."""
    with float64(spec.settings.x64):
        return _compare(spec, result, devices, baselines, progress, seeds, sensitivity)


def stochastic_tuner(spec: TuneSpec) -> bool:
    """Whether the tuner's method draws at random (a global search, a scrambled screen, a
    multi-start's random candidates), so that another seed may find other gains; the
    plain gradient from the initial gains is deterministic."""
    o = spec.options
    return o.method is not Method.GRADIENT or o.init_candidates > 0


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
    spec: TuneSpec,
    result: TuneResult,
    devices: int | None,
    baselines=True,
    progress=None,
    seeds: int = 1,
    sensitivity: bool = True,
) -> Comparison:
    b = spec.sweep.samples
    train = draw_plants(spec, b, spec.sweep.seed)
    heldout = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)
    n_same = max(1, result.rollouts // b)  # candidates for the same rollout budget
    sets, searches_wall = _random_searches(spec, result, train, n_same, devices)
    only = "CMA-ES" if baselines == "cmaes" else None
    if baselines not in (False, "none"):
        _baselines(spec, sets, train, n_same * b, devices, progress, only)
    iterations = [len(result.history)]  # min-max's, then the plain runs'
    if spec.options.adversary is not None:
        iterations += _plain_runs(spec, sets, result.rollouts, devices, progress)
    stochastic = _stochastic_rows(spec, sets)
    others = {i: [] for i in stochastic}  # row -> its gains of seeds 1 .. seeds - 1
    for k in range(1, seeds):
        _other_seed(
            spec, result, sets, train, n_same, devices, progress, baselines, only, k, others
        )
    scan = tune_sensitivity.scan(spec, result.gains, heldout, devices) if sensitivity else None
    return _scored(
        spec, result, sets, heldout, searches_wall, iterations, devices, (seeds, others), scan
    )


def _stochastic_rows(spec: TuneSpec, sets: _Sets) -> list[int]:
    """The rows of ``sets`` that are one seed of a stochastic search: every random search,
    CMA-ES and TPE row, and the tuned gains when :func:`stochastic_tuner`."""
    rows = [i for i, lab in enumerate(sets.labels) if lab.startswith(SEARCH_ROWS)]
    return ([1] if stochastic_tuner(spec) else []) + rows


def _other_seed(
    spec, result, sets, train, n_same, devices, progress, baselines, only, k: int, others
):
    """Seed ``k`` of every stochastic row (its seeds shifted by k x :data:`SEED_STRIDE`):
    the same searches, the tuner run again when stochastic, their gains into ``others``
    (row -> list)."""
    shift = k * SEED_STRIDE
    again, _ = _random_searches(spec, result, train, n_same, devices, shift)
    if baselines not in (False, "none"):
        _baselines(spec, again, train, n_same * spec.sweep.samples, devices, None, only, shift)
    if 1 in others:
        from jaxquad.tuning.loop import tune

        tuned = tune(spec, progress=None, devices=devices, seed_shift=shift)
        again.gains[1] = tuned.gains
    for i in others:  # the same rows in the same order, seed 0's plain runs excepted
        others[i].append(again.gains[i])
    if progress:
        progress(f"seed {k + 1} of every stochastic search done ({len(others)} rows)")


def _random_searches(
    spec: TuneSpec, result: TuneResult, train: dict, n_same: int, devices, shift: int = 0
):
    """The initial gains, the tuned gains and random search with the same and with 10x the
    tuner's rollouts (best on the training plants; seeds shifted by ``shift``); returns them
    and the searches' wall time [s]."""
    b = spec.sweep.samples
    budgets = (n_same * b, 10 * n_same * b)
    seed = spec.sweep.seed + shift
    (rs1, _), rs1_wall = _timed(random_search, spec, n_same, train, seed=seed + 7, devices=devices)
    (rs10, _), rs10_wall = _timed(
        random_search, spec, 10 * n_same, train, seed=seed + 8, devices=devices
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
    spec: TuneSpec,
    sets: _Sets,
    train: dict,
    budget1: int,
    devices,
    progress,
    only=None,
    shift: int = 0,
):
    """CMA-ES and TPE at multiples of the tuner's budget (:data:`BASELINES`; ``only``: the
    one of that name; seeds shifted by ``shift``), into ``sets``."""
    for name, function, runs in BASELINES:
        if only is not None and name != only:
            continue
        search = getattr(tune_baselines, function)
        for times, offset in runs:
            budget = times * budget1
            found, seconds = _timed(
                search,
                spec,
                budget,
                train,
                seed=spec.sweep.seed + offset + shift,
                devices=devices,
                validation=_validation(spec, devices),
            )
            label = f"{name}, {budget} rollouts"
            if progress:
                progress(f"{label}: training objective {found.objective:.5g}, {seconds:.0f} s")
            sets.add(label, found.gains, found.rollouts, seconds)
            sets.curves[label] = found.curve()
        if name == "CMA-ES":
            _equal_wall(spec, sets, train, budget1, devices, progress, shift)


def _equal_wall(
    spec: TuneSpec, sets: _Sets, train: dict, budget1: int, devices, progress, shift: int = 0
):
    """CMA-ES for the tuner's wall time (``sets.wall[1]``; at most 100x its rollouts), and
    for a gradient method sep-CMA-ES too: the default method, against which its goal is
    judged (:func:`jaxquad.tuning.verdicts.gradient_goal`)."""
    runs = [("CMA-ES, equal wall time", EQUAL_WALL_SEED, False)]
    if spec.options.method.gradient_steps:
        runs.append((SEP_CMAES_EQUAL_WALL, SEP_EQUAL_WALL_SEED, True))
    for head, offset, separable in runs:
        found, seconds = _timed(
            tune_baselines.cmaes_search,
            spec,
            100 * budget1,
            train,
            seed=spec.sweep.seed + offset + shift,
            devices=devices,
            wall_budget=sets.wall[1],
            validation=_validation(spec, devices),
            separable=separable,
        )
        label = f"{head} ({found.rollouts} rollouts)"
        if progress:
            progress(f"{label}: training objective {found.objective:.5g}, {seconds:.0f} s")
        sets.add(label, found.gains, found.rollouts, seconds)
        sets.curves[label] = found.curve()


def _validation(spec: TuneSpec, devices):
    """The validation plants of ``spec`` (:class:`~jaxquad.tuning.validation.Validation`):
    every baseline chooses its result on them, as the tuner does, so that no row is the
    luckiest candidate on its own training plants."""
    from jaxquad.tuning.validation import Validation

    return Validation(spec, devices)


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
    seeded: tuple[int, dict] = (1, {}),
    scan=None,
) -> Comparison:
    """Every set (and every other seed's, ``seeded``: (seeds, row -> gains of seeds 1 ..))
    on the held-out plants with the true law, in one batch, as a :class:`Comparison`."""
    seeds, others = seeded
    gains = np.stack(sets.gains)
    extra = [g for i in others for g in others[i]]
    per = evaluate_per_plant(
        spec, np.vstack([gains, *extra]) if extra else gains, heldout, devices=devices
    )
    o = spec.options
    values = np.array(
        [float(robust_statistic(jnp.asarray(row), o.statistic, o.cvar_level)) for row in per]
    )
    S = len(sets.labels)
    spread, at = {}, S
    for i in others:
        spread[sets.labels[i]] = [float(values[i]), *map(float, values[at : at + len(others[i])])]
        at += len(others[i])
    holds = None
    if spec.options.stability_weight > 0:
        holds = stability_share(spec, gains, heldout, devices).tolist()
    return judged(
        spec,
        result,
        sets,
        per[:S],
        holds=holds,
        searches_wall=searches_wall,
        iterations=iterations,
        seeds=seeds,
        spread=spread,
        scan=scan,
    )


def plain_tuning(spec: TuneSpec, budget: int, statistic: str, devices=None) -> TuneResult:
    """Plain robust tuning (no adversary) of ``spec`` with ``statistic`` (mean or cvar) and as
    many iterations as fit ``budget`` rollouts (an iteration: the gradient's B, the true
    score's B unless the gradient's forward pass is it, the validation plants; after the
    multi-start's); it may stop earlier on patience, as any run of the tuner."""
    from jaxquad.tuning.search import gradient

    o = spec.options
    b = spec.sweep.samples
    start = (o.init_candidates + 1) * b if o.init_candidates else 0
    options = dataclasses.replace(o, adversary=None, statistic=Statistic(statistic))
    steps = max(1, round((budget - start) / gradient.iteration_rollouts(options, b)))
    options = dataclasses.replace(options, steps=steps)
    return run(dataclasses.replace(spec, options=options), gradient.make, None, devices)


def _plain_label(spec: TuneSpec, statistic: str) -> str:
    if statistic == "mean":
        return "plain tuning (mean)"
    return f"plain tuning (CVaR {spec.options.cvar_level:g})"
