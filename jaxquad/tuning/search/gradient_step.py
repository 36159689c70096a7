"""The single-start gradient search's iterate between iterations (:class:`Step`) and its
move (:func:`gradient_update`: the optax update, a skipped non-finite step, or a
backtracking retry). :mod:`jaxquad.tuning.search.gradient` runs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import jax
import optax

from jaxquad.spec.tune_options import TuneOptions


@dataclass
class Step:
    """The optimiser's state between iterations: the iterate, for backtracking the best
    one (least ``val_score``) with its optax state and the step that left it."""

    theta: Any  # (G,) log-gains
    state: Any  # optax state at theta
    best_theta: Any = None  # the iterate of least val_score (backtracking's anchor)
    skipped: int = 0  # steps skipped for a non-finite gradient
    scale: float = 1.0  # step-length factor (backtracking)
    best_state: Any = None  # optax state and gradient at the best iterate (backtracking)
    best_grad: Any = None


def judged(step: Step, improved: bool, finite: bool, opts: TuneOptions) -> None:
    """The current iterate became the best by ``val_score`` (``improved``): it anchors the
    backtracking retries."""
    if improved:
        step.best_theta = step.theta
        if opts.backtrack and not finite:
            # no usable step from here yet: the next finite gradient anchors the retries
            step.best_state, step.best_grad = step.state, None


def gradient_update(step: Step, grad, finite, improved, optimiser, opts, progress, k) -> None:
    """Move to the next iterate: retry from the best one shorter (backtracking, not
    improved), stay (non-finite gradient: the step is skipped), or take the optax step,
    scaled by the backtracking factor."""
    if opts.backtrack and not improved and step.best_grad is not None:
        # Undo: retry the step from the best iterate, shorter.
        step.scale *= opts.backtrack_factor
        step.theta, step.state, grad = step.best_theta, step.best_state, step.best_grad
        if progress:
            progress(
                f"step {k:3d}: true objective not improved, back to the best iterate, "
                f"step scale {step.scale:.3g}"
            )
    elif not finite:  # non-finite guard: skip the step, keep the optimiser state
        step.skipped += 1
        if progress:
            progress(f"step {k:3d}: non-finite gradient, step skipped ({step.skipped} so far)")
        return
    elif opts.backtrack:
        step.best_state, step.best_grad = step.state, grad
        step.scale = min(1.0, step.scale / math.sqrt(opts.backtrack_factor))
    # optax multiplies its int32 step count into floats, which strict promotion (the
    # test suite's) refuses; everything of jaxquad's own stays strict
    with jax.numpy_dtype_promotion("standard"):
        updates, step.state = optimiser.update(grad, step.state, step.theta)
    step.theta = optax.apply_updates(
        step.theta, jax.tree.map(lambda u, s=step.scale: s * u, updates)
    )
