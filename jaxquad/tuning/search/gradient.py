"""``gradient``: one start moved by optax on the smooth (or straight-through) law.

Each iteration takes the gradient of the robust objective on the training plants (the fixed
ones, or ``resample``: a batch drawn from ``seed + 1000 + k``), plants that diverged or
whose gradient is not finite masked (:mod:`jaxquad.tuning.masked`), and scores the iterate
with the TRUE law on the same plants (``true_score``; with backtracking on the fixed
training plants); the loop scores it on the validation plants. The start is the initial
gains, or (``init_candidates`` > 0) the best of that many random candidates if it beats
them. With ``backtrack``, a step that did not improve the best ``val_score`` is retried
from the best iterate, shorter (:mod:`jaxquad.tuning.search.gradient_step`). With ``[tune]
adversary``, falsification rounds feed the worst plants found back into the training batch
(:mod:`jaxquad.tuning.adversary`; their rollouts count, and the patience restarts).
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import optax

from jaxquad import portable
from jaxquad._xla import compiler
from jaxquad._xla.kept import kept
from jaxquad._xla.overlap import compile_beside
from jaxquad.spec.optimiser import build_optimiser
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Gradient, TuneOptions
from jaxquad.spec.values import public_key
from jaxquad.tuning import masked
from jaxquad.tuning.objective import (
    draw_plants,
    evaluate,
    initial_log_gains,
    make_per_plant,
    objective_key,
    random_search,
    robust_statistic,
)
from jaxquad.tuning.result import eps_at
from jaxquad.tuning.search import gradient_step
from jaxquad.tuning.search.base import Feedback, Row, Search, Told


def compiled_objectives(spec: TuneSpec, smooth, true, devices: int | None):
    """``(value_and_grad, true_per_plant)``: the jitted smooth-law objective with its
    gradient and the plants it masked (:func:`jaxquad.tuning.masked.single_start`) and the
    true law's per-plant J (:func:`~jaxquad.tuning.objective.make_per_plant`).

    Each is a fresh closure, which jit would compile again (~7 s on 2 cores) every time a
    spec with the same objective is tuned (a notebook's re-run, a reproducibility check,
    plain tuning beside min-max): they are kept by :func:`objective_key`, everything of the
    spec and settings they read."""
    vg = kept(
        ("masked_value_and_grad", objective_key(spec, smooth, devices, statistic=True)),
        lambda: compiler.jit(masked.single_start(spec, smooth, devices)),
    )
    per = kept(
        ("per_plant", objective_key(spec, true, devices)),
        lambda: compiler.jit(make_per_plant(spec, true, devices)),
    )
    return vg, per


def iteration_rollouts(opts: TuneOptions, plants: int) -> int:
    """Rollouts of one iteration without an adversary's round: the gradient's ``plants``,
    the true score's (unless the gradient's forward pass is it) and the validation's."""
    true = 0 if _value_is_true_score(opts, None) else plants
    return plants + true + opts.validation_plants


def _value_is_true_score(opts: TuneOptions, game) -> bool:
    """Whether the gradient's own forward pass is the true law on the plants the true
    score is taken on: straight-through (the true law forward) on fixed training plants,
    and no adversary (whose rounds read every plant's J). Then no second rollout is spent
    on the score."""
    return opts.gradient is Gradient.STRAIGHT_THROUGH and not opts.resample and game is None


def make(spec: TuneSpec, devices, progress, seed_shift: int = 0) -> GradientSearch:
    """The ``gradient`` search of ``spec`` (the registry's factory)."""
    return GradientSearch(spec, devices, progress, seed_shift)


class GradientSearch(Search):
    """One start: ``ask`` gives its (1, G) iterate, ``tell`` its smooth-law gradient and
    true-law score, ``advance`` the optax step (:func:`gradient_step.gradient_update`)."""

    def __init__(self, spec: TuneSpec, devices, progress, seed_shift: int = 0):
        o = spec.options
        super().__init__("gradient", patience=o.patience)
        self.spec, self.devices, self.progress, self.seed_shift = (
            spec,
            devices,
            progress,
            seed_shift,
        )
        smooth = dataclasses.replace(spec.settings, smooth=o.gradient.settings_smooth)
        true = dataclasses.replace(spec.settings, smooth=False)
        self.dtype = jnp.float64 if smooth.x64 else jnp.float32
        self.value_and_grad, self.true_per_plant = compiled_objectives(spec, smooth, true, devices)
        if o.adversary is not None:
            from jaxquad.tuning.adversary import Game

            self.game = Game(spec, smooth, self.true_per_plant, devices, self.dtype)
        self.optimiser = build_optimiser(o)
        self.rows = jnp.arange(spec.sweep.samples)
        # the fixed training plants; with backtracking the true law scores every iterate
        # on them (``true_score``), on the devices
        self.fixed = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
        self.judge = {key: jnp.asarray(v, self.dtype) for key, v in self.fixed.items()}
        self.step = None  # gradient_step.Step: start() or load()
        self._now = None  # what tell() found, for judged() and advance()
        self._compiled = False  # the first tell() compiles its programs side by side

    def start(self, nested) -> int:
        start, rollouts = _multi_start(
            self.spec, self.fixed, self.progress, self.devices, self.seed_shift
        )
        theta = jnp.asarray(start, self.dtype)
        state = self.optimiser.init(theta)
        self.step = gradient_step.Step(theta, state, best_theta=theta, best_state=state)
        return rollouts

    def done(self, k: int, room) -> bool:
        return k >= self.spec.options.steps

    def ask(self, room) -> np.ndarray:
        return np.asarray(self.step.theta, float)[None]

    def tell(self, k: int, candidates: np.ndarray) -> Told:
        spec, opts, dtype = self.spec, self.spec.options, self.dtype
        b = spec.sweep.samples
        eps = eps_at(opts, k)
        plants = draw_plants(spec, b, spec.sweep.seed + 1000 + k) if opts.resample else self.fixed
        if self.game is not None:
            plants = self.game.batch(plants)
        plants = {key: jnp.asarray(v, dtype) for key, v in plants.items()}
        # (an uncommitted copy: the optimiser's step leaves the iterate on the devices of
        # the batch's split, a sharding the first call did not see, which would compile
        # both functions a second time)
        theta = jnp.asarray(np.asarray(self.step.theta), dtype)
        width = jnp.asarray(eps, dtype)
        on = self.judge if opts.backtrack else plants  # the true score's plants
        if not self._compiled:
            self._compile(candidates, theta, plants, on, width)
        value, grad, n_masked = self.value_and_grad(theta, plants, width)
        spent = b
        if _value_is_true_score(opts, self.game):
            per, true_value = None, float(value)
        else:
            # (the variant indices given: the adversary's scores of as many starts then
            # reuse this compiled function)
            per = self.true_per_plant(theta, on, width, self.rows)
            true_value = float(robust_statistic(per, opts.statistic, opts.cvar_level))
            spent += b
        entry, finite = _entry(k, value, true_value, grad, eps, self.step)
        entry["masked"] = int(n_masked)
        self._now = dict(theta=theta, eps=eps, plants=plants, per=per, entry=entry)
        self._now.update(grad=grad, finite=finite, improved=False)
        return Told([Row(np.asarray(self.step.theta, float), entry)], spent)

    def _compile(self, candidates, theta, plants, on, eps) -> None:
        """The first iteration's programs: the gradient compiled here while another thread
        scores the candidates on the validation plants (``prepare``) and compiles the true
        score (:func:`jaxquad._xla.overlap.compile_beside`; what it saves:
        benchmarks/README.md, note 41)."""
        self._compiled = True
        beside = []
        if not _value_is_true_score(self.spec.options, self.game):
            beside.append(lambda: self.true_per_plant.lower(theta, on, eps, self.rows).compile())
        if self.prepare is not None:
            beside.append(lambda: self.prepare(candidates))
        compile_beside(self.value_and_grad, (theta, plants, eps), beside, self.spec.settings.x64)

    def judged(self, k: int, val: np.ndarray, improved: np.ndarray) -> Feedback:
        now = self._now
        now["improved"] = bool(improved[0])
        gradient_step.judged(self.step, now["improved"], now["finite"], self.spec.options)
        if self.game is None or not self.game.due(k):
            return Feedback()
        return Feedback(rollouts=self._round(k), restart=True)

    def advance(self, k: int) -> None:
        now = self._now
        gradient_step.gradient_update(
            self.step,
            now["grad"],
            now["finite"],
            now["improved"],
            self.optimiser,
            self.spec.options,
            self.progress,
            k,
        )

    def fallback(self) -> np.ndarray:
        return np.asarray(self.step.best_theta, float)

    def line(self, k: int, entries: list) -> str:
        return _step_line(self.spec, entries[0])

    def state(self) -> dict:
        # (not dataclasses.asdict: it would copy the optax states' arrays into lists)
        return vars(self.step).copy()

    def templates(self) -> dict:
        theta = jnp.asarray(initial_log_gains(self.spec), self.dtype)
        state = self.optimiser.init(theta)
        return dict(theta=theta, best_theta=theta, best_grad=theta, state=state, best_state=state)

    def load(self, state: dict) -> None:
        self.step = gradient_step.Step(**state)

    def _round(self, k: int) -> int:
        """The adversary's falsification round after iteration k (recorded in its history
        entry); the training set changes, so the loop restarts the patience (the best
        iterate stands: it is chosen on the fixed validation plants). Returns the round's
        rollouts."""
        now, game = self._now, self.game
        eps = jnp.asarray(now["eps"], self.dtype)
        played = game.round(k, now["theta"], eps, now["plants"], np.asarray(now["per"]))
        now["entry"]["adversary"] = {
            "worst_seed": float(played.seed_J.max()),
            "worst_found": float(played.found_J.max()),
            "pool": played.pool,
        }
        if self.progress:
            self.progress(game.line(played))
        return played.rollouts


def _multi_start(
    spec: TuneSpec, fixed: dict, progress, devices, seed_shift: int = 0
) -> tuple[np.ndarray, int]:
    """The (G,) log-gains the gradient starts from and the rollouts spent choosing them:
    the initial gains, or (``init_candidates`` > 0) the best of that many random candidates
    if it beats them on the training plants ``fixed`` (true law)."""
    start = initial_log_gains(spec)
    n = spec.options.init_candidates
    if not n:
        return start, 0
    # Global first, local next: the candidates and the initial gains compete on the
    # training plants with the true law; the gradient refines the winner.
    g, v = random_search(spec, n, fixed, seed=spec.sweep.seed + 5 + seed_shift, devices=devices)
    v0 = float(evaluate(spec, portable.exp(start)[None], fixed, devices=devices)[0])
    rollouts = (n + 1) * spec.sweep.samples
    if v < v0:
        start = portable.log(g)
    if progress:
        progress(
            f"multi-start: best of {n} candidates {v:.5g} vs initial "
            f"{v0:.5g}: starting from the {'candidate' if v < v0 else 'initial gains'}"
        )
    return start, rollouts


def _entry(k: int, value, true_value: float, grad, eps: float, step):
    """The history entry of iteration k, and whether its gradient and value are finite."""
    gnorm = float(optax.tree.norm(grad))
    finite = math.isfinite(gnorm) and math.isfinite(float(value))
    entry = {
        "step": k,
        "objective": float(value),
        "true_objective": true_value,
        "grad_norm": gnorm,
        "eps": eps,
        "gains": portable.exp(np.asarray(step.theta)).tolist(),
        "step_scale": step.scale,
    }
    return entry, finite


def _step_line(spec: TuneSpec, entry: dict) -> str:
    """The progress line of one iteration."""
    gains = ", ".join(f"{public_key(key)[6:]}={g:.4g}" for key, g in zip(spec.keys, entry["gains"]))
    return (
        f"step {entry['step']:3d}  smooth {entry['objective']:.5g}  "
        f"true {entry['true_objective']:.5g}  val {entry['val_score']:.5g}  "
        f"|grad| {entry['grad_norm']:.3g}  masked {entry['masked']}  "
        f"eps {entry['eps']:.3g}  {gains}"
    )
