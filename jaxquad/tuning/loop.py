"""The tuning loop: any search of :mod:`jaxquad.tuning.search` run to a :class:`TuneResult`.

Gains are searched in log space (they stay positive) on the robust objective of
:mod:`jaxquad.tuning.objective`, over training plants drawn from the spec's Monte Carlo
fields (:mod:`jaxquad.spec.tune` lists every ``[tune]`` key). :func:`run` knows no method:
a search (:mod:`jaxquad.tuning.search.base`) proposes candidates and scores them on its
training plants; the loop spends the budget, scores every row's candidate with the TRUE law
on the fixed validation plants (``val_score``, :mod:`jaxquad.tuning.validation`), chooses
the result as the row of least ``val_score``, stops early when the best ``val_score`` has
not improved by ``min_improvement`` in the search's ``patience`` iterations, and hands its
position to the study after every iteration (resumable bit for bit:
:mod:`jaxquad.tuning.study`). :func:`tune` picks the search by ``[tune] method``
(:data:`jaxquad.tuning.methods.FACTORIES`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from jaxquad import portable
from jaxquad._xla.precision import float64
from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.result import TuneResult
from jaxquad.tuning.search.base import Search, finite_min
from jaxquad.tuning.study import Position
from jaxquad.tuning.validation import Choice, Validation, chosen

__all__ = ["TuneResult", "run", "tune"]


def tune(
    spec: TuneSpec,
    progress=print,
    devices: int | None = None,
    steps: int | None = None,
    plants: int | None = None,
    study=None,
    seed_shift: int = 0,
) -> TuneResult:
    """Tune ``spec`` by its ``[tune] method`` (see the module docstring). Deterministic for a
    fixed spec seed.

    ``progress``: called with one line of text per event (None: silent). ``devices``: local
    devices the plants of every rollout batch are split over (None: all). ``steps``,
    ``plants``: iterations and training plants per step in place of the spec's ``[tune]
    steps`` and ``[montecarlo] samples`` (:mod:`jaxquad.spec.tune_run`). ``study``: an
    object with ``restore(templates, make_search, game)`` (the
    :class:`~jaxquad.tuning.study.Position` an interrupted run saved, or None) and
    ``record(position, game)`` (called after every iteration): a resumable tuning
    (:mod:`jaxquad.runs.tune` writes it into the study folder). ``seed_shift``: added to
    the seed of every random draw of the search (a multi-start's candidates, a global
    search's), not to the plants': another seed of the same method (``jaxquad tune
    --seeds``; 0: the spec's run).
    """
    if steps is not None or plants is not None:
        from jaxquad.spec.tune_run import apply_flags, run_flags

        spec = apply_flags(spec, run_flags(spec, steps, plants))
    from jaxquad.tuning.methods import FACTORIES

    with float64(spec.settings.x64):
        factory = FACTORIES[spec.options.method]
        return run(spec, factory, progress, devices, study, seed_shift)


@dataclass
class _Books:
    """The loop's own state between iterations: the choice and patience (``val_score``),
    the chosen row's (G,) log-gains and the training rollouts spent (the budget's)."""

    choice: Choice
    best_theta: list | None = None
    spent: int = 0

    def saved(self, search: Search) -> dict:
        c = self.choice
        out = dict(best=c.best, stale=c.stale, reference=c.reference, spent=self.spent)
        out["best_theta"] = self.best_theta
        out.update({f"search.{k}": v for k, v in search.state().items()})
        return out


def run(
    spec: TuneSpec,
    factory,
    progress=None,
    devices: int | None = None,
    study=None,
    seed_shift: int = 0,
) -> TuneResult:
    """Run the search ``factory(spec, devices, progress, seed_shift)`` builds (a
    :class:`~jaxquad.tuning.search.base.Search`) through the loop of the module docstring;
    ``study``, ``seed_shift``: as :func:`tune`'s."""
    search = factory(spec, devices, progress, seed_shift)
    validation = Validation(spec, devices)
    search.prepare = lambda thetas: validation.prepare(portable.exp(np.asarray(thetas, float)))
    o = spec.options
    t0 = time.time()
    at, books = _restored(spec, search, study, progress)
    if at is None:
        books = _Books(Choice())

        def nested(inner: Search) -> TuneResult:  # a first phase run through this loop
            return run(spec, lambda *_: inner, progress, devices)

        at = Position(None, search.start(nested), [])
        at.wall_s = time.time() - t0
        if at.rollouts:  # a first phase worth keeping
            _record(study, at, books, search)
    t0 = time.time() - at.wall_s  # a resumed run's wall time counts its earlier sessions'
    k = at.next
    while not at.done:
        room = None if search.budget is None else search.budget - books.spent
        if search.done(k, room):
            break
        told = search.tell(k, search.ask(room))
        books.spent += told.rollouts
        val, val_rollouts = _validated(validation, told.rows)
        improved = _fold(books, told.rows, val, o.min_improvement)
        entries = [row.entry for row in told.rows]
        at.history.extend(entries)
        line = search.line(k, entries)
        if progress and line:
            progress(line)
        feedback = search.judged(k, val, improved)
        if feedback.restart:
            books.choice.stale, books.choice.reference = 0, math.inf
        at.rollouts += told.rollouts + val_rollouts + feedback.rollouts
        at.done = _out_of_patience(search, books.choice, o.min_improvement, progress)
        if not at.done:
            search.advance(k)
        k = at.next = k + 1
        at.wall_s = time.time() - t0
        at.marks.extend([(at.rollouts, at.wall_s)] * len(entries))
        _record(study, at, books, search)
    if not at.done:  # ended by its steps or its budget: recorded as finished
        at.done = True
        _record(study, at, books, search)
    return _result(spec, search, at, books, time.time() - t0, progress)


def _validated(validation: Validation, rows: list) -> tuple[np.ndarray, int]:
    """(K,) ``val_score`` of the rows (the ones the search does not know yet scored in one
    batch) and the validation rollouts spent."""
    fresh = [i for i, row in enumerate(rows) if row.val is None]
    val = np.array([math.nan if row.val is None else row.val for row in rows], float)
    if fresh:
        thetas = np.stack([np.asarray(rows[i].theta, float) for i in fresh])
        val[fresh] = validation.score(portable.exp(thetas))
    for row, v in zip(rows, val):
        row.entry["val_score"] = float(v)
    return val, len(fresh) * validation.spec.options.validation_plants


def _fold(books: _Books, rows: list, val: np.ndarray, min_improvement: float) -> np.ndarray:
    """Fold an iteration's rows into the choice (the first row of least ``val_score``) and
    the patience; returns which rows became the best."""
    improved = np.zeros(len(rows), bool)
    best = books.choice.best
    for i, (row, v) in enumerate(zip(rows, val)):
        if math.isfinite(v) and v < best:
            best, improved[i] = float(v), True
            books.best_theta = np.asarray(row.theta, float).tolist()
    if improved.any():  # only the last of them stays the best
        improved[: int(np.flatnonzero(improved)[-1])] = False
    books.choice.fold(finite_min(val), min_improvement)
    return improved


def _out_of_patience(search: Search, choice: Choice, min_improvement: float, progress) -> bool:
    """Whether to stop early: ``patience`` iterations without a significant improvement."""
    if search.patience is None or choice.stale < search.patience:
        return False
    if progress:
        progress(
            f"early stop: no improvement of {min_improvement:.0e} on the validation "
            f"plants in {choice.stale} steps"
        )
    return True


def _record(study, at: Position, books: _Books, search: Search) -> None:
    at.search = books.saved(search)
    if study is not None:
        study.record(at, search.game)


def _restored(spec: TuneSpec, search: Search, study, progress):
    """The position and books an interrupted run of the same identity saved (None, None:
    none), the search restored to it."""
    if study is None:
        return None, None
    templates = {f"search.{k}": v for k, v in search.templates().items()}
    at = study.restore(templates, dict, search.game)
    if at is None:
        return None, None
    saved = at.search
    choice = Choice(saved["best"], saved["stale"], saved["reference"])
    books = _Books(choice, saved["best_theta"], saved["spent"])
    search.load({k[len("search.") :]: v for k, v in saved.items() if k.startswith("search.")})
    if progress:
        progress(f"resumed after iteration {at.next - 1} of {spec.options.steps}")
    return at, books


def _result(spec: TuneSpec, search: Search, at: Position, books: _Books, wall, progress):
    """The :class:`TuneResult`: the chosen row's gains (the search's fallback where no row
    has a finite ``val_score``)."""
    found = books.best_theta is not None and math.isfinite(books.choice.best)
    theta = np.asarray(books.best_theta if found else search.fallback(), float)
    if progress and at.history:
        i = chosen(at.history)
        e = at.history[i]
        progress(
            f"{search.name}: {at.rollouts} rollouts, chosen on the validation plants "
            f"{books.choice.best:.5g} (iteration {e['step']}, start {e.get('start', 0)}; "
            f"training objective {e['true_objective']:.5g})"
        )
    return TuneResult(
        keys=spec.keys,
        gains=portable.exp(theta),
        history=at.history,
        rollouts=at.rollouts,
        wall_s=wall,
        rounds=[] if search.game is None else search.game.rounds,
        marks=[list(m) for m in at.marks],
        global_search=search.global_search(at.history, at.marks),
    )
