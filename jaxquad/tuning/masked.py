"""The gradient of a robust objective with every plant's part masked before the sum.

A batch of N rows (a plant under a gain set each) gives N per-row objectives J_n; the
robust statistic S (a mean or CVaR over a start's plants) weighs them, w_n = dS/dJ_n, and
the gradient of S in a row's log-gains is w_n dJ_n/dtheta_n. A plant that diverged, or
whose own tangent dynamics overflowed (a chattering surrogate's: benchmarks/README.md, note
38), would turn that sum into NaN and void the whole step. Here each row's gradient is
formed on its own (rows do not interact: row n's gains reach only J_n, so one reverse pass
gives all N, or G forward tangents do), and a row that diverged or whose gradient is not
finite is replaced by zero *before* the rows are summed: it contributes its value (the
diverged penalty) to S and nothing to the step. The rows so masked are counted, and
:mod:`jaxquad.tuning.search` records them per step (``masked`` in ``history.parquet``).

The per-row objective (:func:`jaxquad.tuning.objective.make_per_row` with
``with_diverged=True``) already holds a diverged plant's J constant
(:func:`~jaxquad.tuning.objective.penalised_objective`), so its gradient is zero where it is
finite; the mask covers the rows where it is not.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning.objective import make_per_row, robust_statistic


def _masked(grads, diverged):
    """(N, G) row gradients with the diverged or non-finite rows set to 0, and the (N,) mask."""
    masked = diverged | ~jnp.all(jnp.isfinite(grads), axis=-1)
    return jnp.where(masked[:, None], 0.0, grads), masked


def reverse_rows(per_row, statistic):
    """``f(rows, *args) -> (values, (N, G) row gradients, (N,) masked)`` by one reverse pass.

    ``per_row(rows, *args) -> ((N,) J, (N,) diverged)``, ``rows`` (N, G) log-gains;
    ``statistic(J) -> (total, values)``: the scalar whose gradient weighs the rows (the sum
    of every start's statistic) and the statistic's values returned (a scalar, or (K,) for
    K starts). Every row's gradient is already weighted by its w_n: summing a start's rows
    gives that start's gradient."""

    def value_and_rows(rows, *args):
        per, pullback, diverged = jax.vjp(lambda r: per_row(r, *args), rows, has_aux=True)
        (_, values), weights = jax.value_and_grad(statistic, has_aux=True)(per)
        (grads,) = pullback(weights)
        grads, masked = _masked(grads, diverged)
        return values, grads, masked

    return value_and_rows


def forward_rows(per_row, statistic):
    """As :func:`reverse_rows`, by G forward tangents (one per tuned gain, the same direction
    in every row, vmapped): no stored trajectory, the cost of G forward passes."""

    def value_and_rows(rows, *args):
        G = rows.shape[1]

        def along(direction):
            tangent = jnp.broadcast_to(direction, rows.shape)
            return jax.jvp(lambda r: per_row(r, *args), (rows,), (tangent,), has_aux=True)

        per, slopes, diverged = jax.vmap(along)(jnp.eye(G, dtype=rows.dtype))
        per, diverged = per[0], diverged[0]
        (_, values), weights = jax.value_and_grad(statistic, has_aux=True)(per)
        grads, masked = _masked(slopes.T * weights[:, None], diverged)
        return values, grads, masked

    return value_and_rows


#: ``[tune] sensitivities``: how the row gradients are propagated.
MODES = {"reverse": reverse_rows, "forward": forward_rows}


def single_start(spec: TuneSpec, settings, devices: int | None = None):
    """``f(log_gains, plants, eps) -> (objective, (G,) gradient, plants masked)`` of one
    start: ``log_gains`` (G,), ``plants`` dotted key -> (B,) (noise keys 0 .. B - 1), the
    robust objective of the B plants, its gradient with the masked rows left out, and how
    many of the B were masked (an int32 scalar)."""
    o = spec.options
    per_row = make_per_row(spec, settings, devices, with_diverged=True)

    def statistic(per):
        value = robust_statistic(per, o.statistic, o.cvar_level)
        return value, value

    rows_of = reverse_rows(per_row, statistic)

    def value_and_grad(log_gains, plants, eps):
        n = len(next(iter(plants.values())))
        rows = jnp.broadcast_to(log_gains, (n,) + log_gains.shape)
        value, grads, masked = rows_of(rows, plants, eps)
        return value, jnp.sum(grads, axis=0), jnp.sum(masked.astype(jnp.int32))

    return value_and_grad


def many_starts(spec: TuneSpec, settings, devices: int | None = None, mode: str = "reverse"):
    """``f(log_gains, plants, eps) -> ((K,) objectives, (K, G) gradients, (K,) masked)`` of K
    starts on the same P plants: ``log_gains`` (K, G); the K*P rollouts are one batch
    (start-major, the plants' noise keys 0 .. P - 1 in every start); ``mode``: ``reverse`` or
    ``forward`` (:data:`MODES`)."""
    o = spec.options
    per_row = make_per_row(spec, settings, devices, with_diverged=True)

    def value_and_grad(log_gains, plants, eps):
        K, G = log_gains.shape
        P = len(next(iter(plants.values())))

        def statistic(per):
            values = jax.vmap(lambda r: robust_statistic(r, o.statistic, o.cvar_level))(
                per.reshape(K, P)
            )
            return jnp.sum(values), values

        rows = jnp.repeat(log_gains, P, axis=0)
        ov = {k: jnp.tile(jnp.asarray(v), K) for k, v in plants.items()}
        index = jnp.tile(jnp.arange(P), K)
        values, grads, masked = MODES[mode](per_row, statistic)(rows, ov, eps, index)
        grads = jnp.sum(grads.reshape(K, P, G), axis=1)
        return values, grads, jnp.sum(masked.reshape(K, P).astype(jnp.int32), axis=1)

    return value_and_grad
