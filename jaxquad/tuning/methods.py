"""The tuning methods of ``[tune] method`` behind one entry point, :func:`run_method`.

* ``gradient``: one start, the loop of :mod:`jaxquad.tuning.loop` (backtracking, min-max);
* ``multistart``: ``starts`` gradient starts at once (:mod:`jaxquad.tuning.multistart`),
  the initial gains and the best of a quasi-random (scrambled Sobol) screen of the box;
* ``cmaes``: CMA-ES alone on the training plants (:func:`~jaxquad.tuning.baselines.
  cmaes_search`, ``global_rollouts`` rollouts, the baseline's settings and seed);
* ``sep-cmaes``: the same run with sep-CMA-ES, whose covariance is diagonal (fewer
  parameters to adapt; ahead where the objective is nearly a sum over the channels);
* ``cmaes-gradient``: that CMA-ES run, then its ``starts`` best distinct candidates polished
  by the multi-start gradient; the best candidate itself is start 0, so the result is never
  worse on the training plants than the CMA-ES run alone;
* ``tpe-cmaes``: TPE (optuna) for half of ``global_rollouts`` over the whole box, then
  CMA-ES started at TPE's best candidate with a step of an eighth of the box (ln(box) / 8)
  for the rest: TPE's global exploration, CMA-ES's local convergence.

Every method judges its candidates with the TRUE law on the fixed training plants (the
plants every baseline is judged on), chooses its result and stops early on the fixed
validation plants (:mod:`jaxquad.tuning.validation`) and returns a :class:`~jaxquad.tuning.loop.TuneResult`
whose rollouts and wall time cover every phase (the global search's included).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from jaxquad import portable
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Method
from jaxquad.tuning import multistart as ms
from jaxquad.tuning.objective import draw_plants, evaluate, initial_log_gains
from jaxquad.tuning.result import TuneResult, eps_at
from jaxquad.tuning.study import Position

#: The seed offset of the methods' CMA-ES run (the 10x baseline's: the same search, so
#: that baseline continues where ``cmaes`` stops).
CMAES_SEED = 10
#: The seed offsets of ``tpe-cmaes``'s two searches (no baseline's).
TPE_CMAES_SEEDS = (16, 17)
#: ``tpe-cmaes``'s CMA-ES step, in units of ln(box): a local search around TPE's best.
TPE_CMAES_SIGMA = 1 / 8


def run_method(spec: TuneSpec, progress, devices, study=None, seed_shift: int = 0):
    """Tune ``spec`` by its ``[tune] method`` (:func:`jaxquad.tuning.loop.tune` calls this
    for every method but ``gradient``); ``study`` as there (resumable after each iteration;
    a global search interrupted midway runs again, it is deterministic). ``seed_shift``:
    added to the seed of every random draw of the search (the Sobol screen, CMA-ES, TPE),
    not to the training plants': another seed of the same method (``jaxquad tune
    --seeds``)."""
    o = spec.options
    loop = ms.starts_loop(spec, devices, o.sensitivities)
    at = _restored(loop, study, progress)
    if at is None:
        # a derivative-free method's iterations are its search's batches: each one a step
        # of the study's progress bar as it ends, not all of them when the search returns
        on_batch = None if o.method.gradient_steps else getattr(study, "batch_done", None)
        at, global_curve = _first_position(spec, loop, progress, devices, on_batch, seed_shift)
        if study is not None:
            study.record(at, None)
    else:  # resumed: a search's curve is its history (a polish's search is not kept)
        global_curve = {} if o.method.gradient_steps else _curve_of(at)
    starts = at.search
    steps = o.steps if o.method.gradient_steps else 0
    ms.timed_iterations(loop, starts, lambda k: eps_at(o, k), steps, at, study, progress)
    s, value, theta = ms.best_of(starts)
    if progress:
        progress(f"{o.method.value}: chosen on the validation plants, {value:.5g} (start {s})")
    return TuneResult(
        keys=spec.keys,
        gains=portable.exp(theta),
        history=at.history,
        rollouts=at.rollouts,
        wall_s=at.wall_s,
        marks=[list(m) for m in at.marks],
        global_search=global_curve,
    )


def _curve_of(at: Position) -> dict:
    """The best-so-far curve of a derivative-free method from its saved history."""
    return {
        "rollouts": [int(m[0]) for m in at.marks],
        "wall_s": [float(m[1]) for m in at.marks],
        "objective": [e["true_objective"] for e in at.history],
    }


def _restored(loop: ms.StartsLoop, study, progress) -> Position | None:
    """The position an interrupted run of the same identity saved (None: none)."""
    if study is None:
        return None
    spec = loop.spec
    K = spec.options.starts if spec.options.method.gradient_steps else 1
    theta = np.zeros((K, len(spec.keys)))
    t = ms.initial_starts(loop.optimiser, theta, loop.dtype)
    templates = {"theta": t.theta, "state": t.state, "best": t.best, "best_theta": t.best_theta}
    at = study.restore(templates, ms.Starts, None)
    if at is not None and progress:
        progress(f"resumed after iteration {at.next - 1} of {spec.options.steps}")
    return at


def _first_position(
    spec: TuneSpec, loop: ms.StartsLoop, progress, devices, on_batch=None, seed_shift: int = 0
):
    """The starts of a fresh run and the global search's curve: the position before the
    first gradient iteration (its rollouts and wall time those of the global phase);
    ``on_batch``: called after every batch of the global search (None: not);
    ``seed_shift``: :func:`run_method`'s."""
    o = spec.options
    train = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)  # the judged plants
    if o.method is not Method.MULTISTART:
        _compile_population(spec, train, devices)
    t0 = time.time()
    curve, history, marks = {}, [], []
    if o.method is Method.MULTISTART:
        theta, rollouts = _screened_starts(spec, train, devices, progress, seed_shift)
    else:
        theta, rollouts, curve, (history, marks), chosen_val = _global_starts(
            spec, train, devices, progress, loop.validation, on_batch, seed_shift
        )
    starts = ms.initial_starts(loop.optimiser, theta, loop.dtype)
    wall = time.time() - t0
    at = Position(starts, rollouts, [], wall_s=wall)
    if not o.method.gradient_steps:  # the search's batches are the iterations
        starts.best, starts.best_theta = np.array([chosen_val]), theta.copy()
        at.history, at.marks, at.next, at.done = history, marks, len(history), True
    return at, curve


def _compile_population(spec: TuneSpec, train: dict, devices) -> None:
    """Compile the true-law batch of one population on the training plants before the clock
    starts: the baselines the tuner is compared with run the same batch shape after it and
    find it compiled, so every row's wall time leaves this one compilation out alike."""
    from jaxquad.tuning.baselines import population_size

    g0 = portable.exp(initial_log_gains(spec))
    evaluate(spec, np.repeat(g0[None], population_size(len(g0)), axis=0), train, devices=devices)


def _screened_starts(
    spec: TuneSpec, train: dict, devices, progress, seed_shift: int = 0
) -> tuple[np.ndarray, int]:
    """(K, G) log-gains: the initial gains and the K - 1 best of a scrambled Sobol screen of
    the box (``init_candidates`` candidates, 0: 8 per start), true law, training plants."""
    from scipy.stats import qmc

    o = spec.options
    K = o.starts
    n = o.init_candidates or 8 * K
    g0 = initial_log_gains(spec)
    box = math.log(o.random_search_box)
    with warnings.catch_warnings():  # a screen of any size, not only a power of 2
        warnings.simplefilter("ignore", UserWarning)
        u = qmc.Sobol(len(g0), scramble=True, seed=spec.sweep.seed + 5 + seed_shift)
        u = u.random(n)
    theta = g0 + box * (2.0 * u - 1.0)
    values = evaluate(spec, portable.exp(theta), train, devices=devices)
    order = np.argsort(np.where(np.isfinite(values), values, np.inf), kind="stable")
    starts = np.vstack([g0[None], theta[order[: K - 1]]])
    if progress:
        progress(
            f"multistart: {K} starts, the initial gains and the best {K - 1} of {n} "
            f"screened ({values[order[0]]:.5g} the best screened)"
        )
    return starts, n * spec.sweep.samples


def _global_starts(
    spec: TuneSpec,
    train: dict,
    devices,
    progress,
    validation,
    on_batch=None,
    seed_shift: int = 0,
):
    """The method's global search on the training plants, its result chosen on the
    ``validation`` plants: (K, G) log-gains of the result and the K - 1 best distinct other
    candidates (K = 1 without gradient steps), its rollouts, its best-so-far curve
    (:meth:`~jaxquad.tuning.baselines.SearchResult.curve`), one history entry per batch
    (the best candidate so far; :func:`_search_history`) and the result's ``val_score``."""
    o = spec.options
    K = o.starts if o.method.gradient_steps else 1
    budget, first = search_budget(spec)
    if o.method is Method.TPE_CMAES:
        found = _tpe_then_cmaes(
            spec, budget, first, train, devices, on_batch, seed_shift, validation=validation
        )
    else:
        separable = o.method is Method.SEP_CMAES
        found = _cmaes(
            spec,
            budget,
            train,
            CMAES_SEED + seed_shift,
            devices,
            separable=separable,
            on_batch=on_batch,
            validation=validation,
        )
    # the result (the least val_score) first, then the best distinct others on training
    others = [g for g in found.ranked if not np.array_equal(g, found.gains)]
    theta = portable.log(np.asarray([found.gains, *others][:K], float))
    if len(theta) < K:  # fewer distinct candidates than starts: the best repeated
        theta = np.vstack([theta, np.repeat(theta[:1], K - len(theta), axis=0)])
    if progress:
        progress(
            f"{o.method.value}: {found.rollouts} rollouts, chosen on the validation plants "
            f"{found.val_score:.5g} (training objective {found.objective:.5g})"
            + (f"; polishing its {K} best" if o.method.gradient_steps else "")
        )
    return theta, found.rollouts, found.curve(), _search_history(found), found.val_score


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


def _search_history(found) -> tuple[list, list]:
    """One history entry per batch of a search (iteration = batch, start 0: the best
    candidate on the training plants so far, its training objective as both objective and
    true-law score, its ``val_score``, no gradient) and the (rollouts, wall time) marks
    after each."""
    curve = found.curve()
    entries = [
        {
            "step": i,
            "start": 0,
            "objective": float(v),
            "true_objective": float(v),
            "grad_norm": math.nan,
            "eps": math.nan,
            "gains": np.asarray(g, float).tolist(),
            "step_scale": 1.0,
            "val_score": float(val),
            "masked": None,
        }
        for i, (v, g, val) in enumerate(zip(curve["objective"], found.best_gains, found.val_scores))
    ]
    return entries, list(zip(curve["rollouts"], curve["wall_s"]))


def _cmaes(spec: TuneSpec, budget: int, train: dict, seed: int, devices, **start):
    """The methods' CMA-ES run with the spec's global patience; ``start``: further keywords
    of :func:`~jaxquad.tuning.baselines.cmaes_search` (``mean``, ``sigma``, ``separable``,
    ``on_batch``, ``validation``)."""
    from jaxquad.tuning.baselines import cmaes_search

    o = spec.options
    return cmaes_search(
        spec,
        budget,
        train,
        seed=spec.sweep.seed + seed,
        devices=devices,
        patience=o.global_patience,
        min_improvement=o.min_improvement,
        **start,
    )


def _tpe_then_cmaes(spec: TuneSpec, budget, first, train, devices, on_batch, seed_shift=0, **val):
    """``tpe-cmaes``'s two searches as one :class:`~jaxquad.tuning.baselines.SearchResult`:
    TPE for ``first`` of the ``budget`` rollouts, then CMA-ES from TPE's result for the
    rest; the ranked candidates of both (best first), the result of least ``val_score`` of
    the two, the batches of TPE then CMA-ES; ``val``: ``validation=``, as the searches'."""
    from jaxquad.tuning.baselines import SearchResult, tpe_search

    o = spec.options
    P = spec.sweep.samples
    seed = spec.sweep.seed + TPE_CMAES_SEEDS[0] + seed_shift
    tpe = tpe_search(spec, first, train, seed=seed, devices=devices, on_batch=on_batch, **val)
    # the budget is the searches' on the training plants; validation comes on top
    left = budget - (tpe.rollouts - tpe.val_rollouts)
    if left < P:  # no budget left for the local search
        return tpe
    x0 = portable.log(tpe.gains) - initial_log_gains(spec)
    sigma = TPE_CMAES_SIGMA * math.log(o.random_search_box)
    cma = _cmaes(
        spec,
        left,
        train,
        TPE_CMAES_SEEDS[1] + seed_shift,
        devices,
        mean=x0,
        sigma=sigma,
        on_batch=on_batch,
        **val,
    )
    pairs = sorted(
        zip(
            [*tpe.ranked_objective, *cma.ranked_objective],
            range(len(tpe.ranked) + len(cma.ranked)),
            [*tpe.ranked, *cma.ranked],
        ),
        key=lambda p: (p[0], p[1]),
    )
    # (each batch's entry is its own search's candidate with its val_score: the least of
    # them all is the result)
    cma_won = cma.val_score < tpe.val_score
    return SearchResult(
        gains=cma.gains if cma_won else tpe.gains,
        objective=cma.objective if cma_won else tpe.objective,
        rollouts=tpe.rollouts + cma.rollouts,
        best_so_far=tpe.best_so_far + [min(tpe.objective, v) for v in cma.best_so_far],
        wall_s=tpe.wall_s + [tpe.wall_s[-1] + w for w in cma.wall_s],
        ranked=[p[2] for p in pairs],
        ranked_objective=[p[0] for p in pairs],
        best_gains=tpe.best_gains + cma.best_gains,
        val_scores=tpe.val_scores + cma.val_scores,
        val_score=min(tpe.val_score, cma.val_score),
        val_rollouts=tpe.val_rollouts + cma.val_rollouts,
    )
