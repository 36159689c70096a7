"""The single-start gradient loop's search state between iterations and its moves: the
best iterate by ``val_score`` and the patience (:func:`judge`), the early stop
(:func:`out_of_patience`), and the step (:func:`advance`: the optax update, a skipped
non-finite step, or a backtracking retry). :mod:`jaxquad.tuning.loop` runs the iterations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import jax
import optax

from jaxquad.spec.tune_options import TuneOptions


@dataclass
class Search:
    """The optimiser's state between iterations: the iterate, the best one so far, the
    patience count and, for backtracking, the step that left the best iterate."""

    theta: Any  # (G,) log-gains
    state: Any  # optax state at theta
    best: float = math.inf  # least val_score so far (jaxquad.tuning.validation)
    best_theta: Any = None
    stale: int = 0  # iterations since the last significant improvement
    skipped: int = 0  # steps skipped for a non-finite gradient
    scale: float = 1.0  # step-length factor (backtracking)
    best_state: Any = None  # optax state and gradient at the best iterate (backtracking)
    best_grad: Any = None
    reference: float = math.inf  # the value at the last significant improvement (patience)


def judge(search: Search, true_value: float, finite: bool, opts: TuneOptions) -> bool:
    """Fold the current iterate's ``val_score`` (true law, validation plants) into the best
    and the patience count; returns whether it improved on the best (backtracking accepts
    the step that led here)."""
    improved = math.isfinite(true_value) and true_value < search.best
    # patience counts steps since the last improvement of min_improvement over the value
    # at the previous such improvement, so many small gains add up
    if math.isfinite(true_value) and true_value < search.reference * (1 - opts.min_improvement):
        search.stale, search.reference = 0, true_value
    else:
        search.stale += 1
    if improved:
        search.best, search.best_theta = true_value, search.theta
        if opts.backtrack and not finite:
            # no usable step from here yet: the next finite gradient anchors the retries
            search.best_state, search.best_grad = search.state, None
    return improved


def out_of_patience(search: Search, opts: TuneOptions, progress) -> bool:
    """Whether to stop early: ``patience`` iterations without a significant improvement."""
    if search.stale < opts.patience:
        return False
    if progress:
        progress(
            f"early stop: no improvement of {opts.min_improvement:.0e} on the validation "
            f"plants in {search.stale} steps"
        )
    return True


def advance(search: Search, grad, finite, improved, optimiser, opts, progress, k) -> None:
    """Move to the next iterate: retry from the best one shorter (backtracking, not
    improved), stay (non-finite gradient: the step is skipped), or take the optax step."""
    if opts.backtrack and not improved and search.best_grad is not None:
        # Undo: retry the step from the best iterate, shorter.
        search.scale *= opts.backtrack_factor
        search.theta, search.state, grad = search.best_theta, search.best_state, search.best_grad
        if progress:
            progress(
                f"step {k:3d}: true objective not improved, back to the best iterate, "
                f"step scale {search.scale:.3g}"
            )
    elif not finite:  # non-finite guard: skip the step, keep the optimiser state
        search.skipped += 1
        if progress:
            progress(f"step {k:3d}: non-finite gradient, step skipped ({search.skipped} so far)")
        return
    elif opts.backtrack:
        search.best_state, search.best_grad = search.state, grad
        search.scale = min(1.0, search.scale / math.sqrt(opts.backtrack_factor))
    # optax multiplies its int32 step count into floats, which strict promotion (the
    # test suite's) refuses; everything of jaxquad's own stays strict
    with jax.numpy_dtype_promotion("standard"):
        updates, search.state = optimiser.update(grad, search.state, search.theta)
    search.theta = optax.apply_updates(
        search.theta, jax.tree.map(lambda u, s=search.scale: s * u, updates)
    )
