"""The tuning objective, its true-law evaluation and random search.

The objective of one plant is a weighted sum of its indices (SPEC 9), set per channel in the
spec, plus a penalty if it diverged::

    J(plant) = sum_ch sum_term w[ch][term] * index[ch][term] + diverged_penalty * diverged

(plus ``stability_weight`` times the (3.4) deficit of the tuned channels, when set), and the
robust objective over a batch of plants is their mean, or their CVaR at level a (the mean of
the worst (1 - a) share), so that the worst plants count.

:func:`make_objective` is the differentiable objective of log-gains (the tuner's gradient);
:func:`evaluate`, :func:`stability_share` and :func:`random_search` score gain sets with the
true law through :func:`~jaxquad.sim.batch.simulate_batch`.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad import portable
from jaxquad.physics.param_keys import get, with_values
from jaxquad.physics.params import Params
from jaxquad.sim.batch import cast, padded_rows, simulate_batch, variant_keys
from jaxquad.sim.closed_loop import rollout
from jaxquad.spec.sampling import variant_table
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Statistic
from jaxquad.stability import condition as formulas
from jaxquad.sweep.devices import batch_sharding


# ----------------------------------------------------------------------------- objective
def plant_objective(result, weights: dict, diverged_penalty: float, horizon: float = 0.0):
    """J of one plant (or of a batch, elementwise) from a rollout :class:`Result`;
    ``horizon`` [s]: what a rise or settling time never reached counts."""
    return weighted_indices(result, weights, horizon) + jnp.where(
        result.diverged, diverged_penalty, 0.0
    )


def weighted_indices(result, weights: dict, horizon: float = 0.0):
    """sum_ch sum_term w[ch][term] * index[ch][term] of a rollout :class:`Result`
    (elementwise over a batch); x and y are the position channels. A step-response term
    (step references) that the flight never reached (NaN rise or settling time) counts as
    ``horizon`` [s], the run's T: not settled within the run. Rise and settling times are
    first and last crossing times: piecewise constant in the gains, so they steer the
    derivative-free searches and the true-law scores, not the gradient. The ``pos``
    channel (``hold``) holds the gust-rejection indices; a NaN one (not recovered, or no
    plant step after the gust's start) counts as ``horizon`` too; the recovery time, a
    last crossing time, is piecewise constant in the gains like the settling time."""
    from jaxquad.references import gust_rejection as gust
    from jaxquad.references.step_response import STEP_INDICES

    total = 0.0
    for ch, terms in weights.items():
        for term, w in terms.items():
            if ch == gust.CHANNEL:
                v = jnp.nan_to_num(getattr(result.gust_rejection, term), nan=horizon)
            elif term in STEP_INDICES:
                v = jnp.nan_to_num(getattr(getattr(result.step_response, ch), term), nan=horizon)
            elif ch in ("x", "y"):
                v = getattr(result.position_metrics[("x", "y").index(ch)], term)
            else:
                v = getattr(getattr(result.metrics, ch), term)
            total = total + w * v
    return total


def stability_deficit(acc, gains, q: float):
    """How far condition (3.4) is from holding on one run, for one channel (0 where it holds).

    In log units, differentiable: ``relu(log C - log(K_m alpha))`` (the alpha condition) plus,
    where that one holds, ``relu(log lambda_min - log lambda)``, plus ``relu(q - 1)`` when a
    finite u_max makes q exceed 1. ``acc`` is the channel's
    :class:`~jaxquad.stability.a_posteriori.StabilityAccumulator` (a-posteriori bounds of the
    run) and ``gains`` its :class:`~jaxquad.physics.params.ChannelGains` (leaves scalar or
    (N,)); the formulas are :mod:`jaxquad.stability.condition`'s, as for
    :func:`jaxquad.stability.a_posteriori.condition`. Here a u_max that is not finite or not
    positive means no saturation bound, K_m is kept >= the dtype's tiny and q <= 0.999, so that
    values and gradients stay finite. Returns the deficit, shaped as the leaves.

    The run's bounds are held constant in the gradient (``stop_gradient``): the penalty pushes
    lambda and alpha against the bounds measured on the current gains' runs, and re-measures
    them at every iteration. Their own derivative is that of a maximum over a (chattering)
    closed loop; measured 1e63 through 0.3 s of the paper law, it would drown everything.
    """
    acc = jax.tree.map(jax.lax.stop_gradient, acc)
    # a run that failed at t = 0 never updated its bounds (min k = inf): no deficit (the
    # diverged penalty covers it); sanitised first so no NaN reaches values or gradients
    valid = jnp.isfinite(acc.min_k) & (acc.max_k > 0) & jnp.isfinite(acc.max_h_over_k)
    acc = type(acc)(*(jnp.where(valid, v, 1.0) for v in acc))
    tiny = jnp.finfo(jnp.result_type(acc.max_dh)).tiny
    finite = jnp.isfinite(gains.u_max) & (gains.u_max > 0)
    u_max = jnp.where(finite, gains.u_max, 1.0)
    U_M, q_used = formulas.input_bound(acc.max_h_over_k, u_max, u_max, finite, q, jnp)
    C = formulas.perturbation_bound(acc.max_dh, acc.max_dk, U_M, jnp)
    K_m = jnp.maximum(acc.min_k, tiny)
    drive = K_m * gains.alpha
    alpha_deficit = jax.nn.relu(jnp.log(jnp.maximum(C, tiny)) - jnp.log(drive))
    gap = drive - C
    q_safe = jnp.minimum(q_used, 0.999)
    lam_min = formulas.lambda_min(drive, C, gap, acc.max_k, K_m, q_safe, jnp)
    lam_deficit = jnp.where(gap > 0, jax.nn.relu(jnp.log(lam_min) - jnp.log(gains.lam)), 0.0)
    return jnp.where(valid, alpha_deficit + lam_deficit + jax.nn.relu(q_used - 1.0), 0.0)


def penalised_objective(result, params: Params, spec: TuneSpec):
    """J of one plant (elementwise over a batch): :func:`plant_objective` plus, when
    ``stability_weight`` > 0, that weight times the (3.4) deficit summed over the tuned
    channels. A plant that diverged keeps its value with a zero gradient: its indices up to
    the failure and its penalty say how bad it was, not which way the gains should move
    (:mod:`jaxquad.tuning.masked` masks what is left non-finite)."""
    opts = spec.options
    j = plant_objective(result, spec.weights, opts.diverged_penalty, spec.settings.T)
    if opts.stability_weight > 0:
        if result.stability is None:
            raise ValueError(
                "stability_weight > 0 needs runs with Settings.stability = True "
                "(use TuneSpec.settings)"
            )
        q = spec.settings.stability_q
        j = j + opts.stability_weight * sum(
            stability_deficit(getattr(result.stability, ch), getattr(params.gains, ch), q)
            for ch in spec.inner_channels
        )
    return jnp.where(result.diverged, jax.lax.stop_gradient(j), j)


def objective_key(spec: TuneSpec, settings, devices: int | None, statistic: bool = False) -> str:
    """Everything of ``spec`` that :func:`make_per_plant` (``statistic``: and
    :func:`make_objective`) reads, with the settings and devices, as one string: two specs
    with equal keys have the same objective, so its compiled program can be reused. A new
    spec field read by the objective must be added here."""
    opts = spec.options
    parts = [
        spec.sweep.base,
        spec.sweep.seed,
        spec.keys,
        spec.weights,
        opts.diverged_penalty,
        opts.stability_weight,
        opts.channels,
        settings,
        spec.settings,  # penalised_objective reads its T and stability_q
        devices,
    ]
    if statistic:
        parts += [opts.statistic, opts.cvar_level]
    return repr(parts)


def robust_statistic(values, statistic: Statistic | str, level: float):
    """Mean, or CVaR at ``level`` (mean of the worst ceil((1 - level) n) values) of the (n,)
    ``values``; a scalar."""
    if statistic == Statistic.MEAN:
        return jnp.mean(values)
    n = values.shape[0]
    k = max(1, int(math.ceil((1.0 - level) * n)))
    return jnp.mean(jnp.sort(values)[n - k :])


def make_objective(spec: TuneSpec, settings, devices: int | None = None):
    """``f(log_gains, plant_overrides, eps) -> robust objective`` (pure, differentiable).

    The function's arguments:
        log_gains: (G,) natural logs of the tuned gains in the order of ``spec.keys``.
        plant_overrides: dict of dotted plant keys -> (B,) arrays.
        eps: smooth-law width (used only when ``settings.smooth``).

    Args:
        spec, settings: the tuning spec and the settings of the rollouts.
        devices: local devices the B plants are split over (None: all; 1: no sharding; never
            more than B). B need not divide evenly: the last plant is repeated as padding,
            and the padding is dropped before the statistic.
    """
    opts = spec.options
    per_plant = make_per_plant(spec, settings, devices)

    def objective(log_gains, plant_overrides, eps):
        per = per_plant(log_gains, plant_overrides, eps)
        return robust_statistic(per, opts.statistic, opts.cvar_level)

    return objective


def make_per_plant(spec: TuneSpec, settings, devices: int | None = None):
    """``f(log_gains, plant_overrides, eps, index=None) -> (B,)`` per-plant J, before the
    statistic of :func:`make_objective` (same arguments; pure, differentiable). ``index``:
    the plants' variant indices (their noise and wind keys), a (B,) integer array; None:
    0 .. B - 1, the training batch's rows."""
    per_row = make_per_row(spec, settings, devices)

    def objective(log_gains, plant_overrides, eps, index=None):
        n = len(next(iter(plant_overrides.values())))
        log_gains = jnp.asarray(log_gains)
        # The gains go in batched, one copy per plant: shared (unbatched) under vmap, every
        # use of a gain in the step is a broadcast whose transpose sums the cotangent over
        # the plants: ~28 reductions per step in the backward pass (one per gain and use).
        # Batched, each plant's gain cotangent accumulates elementwise along the scan and the
        # broadcast sums them once (benchmarks/README.md, item 15).
        rows = jnp.broadcast_to(log_gains, (n,) + log_gains.shape)
        return per_row(rows, plant_overrides, eps, index)

    return objective


def make_per_row(spec: TuneSpec, settings, devices: int | None = None, with_diverged: bool = False):
    """``f(row_log_gains, plant_overrides, eps, index=None) -> (B,)``: the J of every row, each
    with its own gains: ``row_log_gains`` (B, G) (``spec.keys`` order), the plants'
    ``plant_overrides`` (dotted key -> (B,)), ``index`` their variant indices (None: 0 ..
    B - 1). Pure and differentiable; the B rows are split over ``devices`` local devices
    (None: all; never more than B), the last row repeated as padding and dropped.
    ``with_diverged``: return ``(J, diverged)``, both (B,) (the masked gradient's rows,
    :mod:`jaxquad.tuning.masked`)."""
    most = batch_sharding(devices)[1]  # validates ``devices``
    one_device = _one_device_objectives(spec, settings, with_diverged)
    per_row = functools.cache(functools.partial(_split_over_devices, one_device))

    def objective(row_log_gains, plant_overrides, eps, index=None):
        n = len(next(iter(plant_overrides.values())))
        ndev = min(most, n)  # e.g. one plant per call under vmap: no padding
        rows = padded_rows(n, -(-n // ndev) * ndev)  # padded to the devices
        ov, gains = plant_overrides, jnp.asarray(row_log_gains)
        if len(rows) != n:
            ov = {k: jnp.asarray(v)[rows] for k, v in plant_overrides.items()}
            gains = gains[rows]
        index = rows if index is None else jnp.asarray(index)[rows]
        out = per_row(ndev)(ov, variant_keys(spec.sweep.seed, index), gains, eps)
        return jax.tree.map(lambda v: v[:n], out)

    return objective


def _one_device_objectives(spec: TuneSpec, settings, with_diverged: bool = False):
    """``f(ov, variant_keys, row_log_gains, eps) -> (B,)`` per-row J of the B plants of ``ov``
    (dotted key -> (B,)), each with its (G,) row of the (B, G) log-gains, vmapped on one
    device; ``with_diverged``: ``(J, diverged)``."""
    base = cast(spec.sweep.base, settings)
    keys = spec.keys

    def one(ov, key, log_gains, eps):
        values = {k: jnp.exp(log_gains[i]) for i, k in enumerate(keys)}
        values.update(ov)
        values["eps"] = eps
        params = with_values(base, values)
        result = rollout(params, settings, key)
        j = penalised_objective(result, params, spec)
        return (j, result.diverged) if with_diverged else j

    return jax.vmap(one, in_axes=(0, 0, 0, None))


def _split_over_devices(one_device, ndev: int):
    """``one_device`` with its rows split over ``ndev`` local devices (itself for 1)."""
    sharding = batch_sharding(ndev)[0]
    if sharding is None:
        return one_device
    # One block of plants per device, written out with shard_map: left to jit's sharding
    # propagation, the backward pass through the scan runs replicated (benchmarks/README.md,
    # item 8). check_vma=False: the rollout's initial carry is a constant (device-invariant),
    # its later values vary per device.
    from jax.sharding import PartitionSpec as P

    axis = P(sharding.mesh.axis_names[0])
    # (jit: called outside a jit, e.g. under vmap in a notebook, shard_map would otherwise
    # run op by op, compiling every primitive of the rollout separately)
    return jax.jit(
        jax.shard_map(
            one_device,
            mesh=sharding.mesh,
            in_specs=(axis, axis, axis, P()),
            out_specs=axis,
            check_vma=False,
        )
    )


# ----------------------------------------------------------------------------- plants, gains
def draw_plants(spec: TuneSpec, samples: int, seed: int) -> dict:
    """Training or held-out plants: the spec's Monte Carlo fields with another size/seed.
    Returns dotted key -> (samples,) float64 numpy arrays."""
    s = dataclasses.replace(spec.sweep, samples=samples, seed=seed, grid={}, sensitivity=False)
    table = variant_table(s)
    return {d.key: table[d.key].to_numpy(float) for d in s.mc}


def initial_log_gains(spec: TuneSpec) -> np.ndarray:
    """(G,) natural logs of the spec's gains (``spec.keys`` order), where tuning starts."""
    return portable.log(np.array([float(get(spec.sweep.base, k)) for k in spec.keys]))


# ----------------------------------------------------------------------------- evaluation
def _pairs(spec: TuneSpec, gain_sets: np.ndarray, plants: dict) -> tuple[dict, np.ndarray]:
    """Every (gain set, plant) pair as one variant: overrides and the plants' noise indices
    (gain set major, so rows s*n .. s*n + n - 1 belong to gain set s)."""
    n = len(next(iter(plants.values())))
    S = gain_sets.shape[0]
    ov = {k: np.repeat(gain_sets[:, i], n) for i, k in enumerate(spec.keys)}
    ov.update({k: np.tile(v, S) for k, v in plants.items()})
    return ov, np.tile(np.arange(n), S)


def evaluate(
    spec: TuneSpec,
    gain_sets: np.ndarray,
    plants: dict,
    chunk: int | None = None,
    devices: int | None = None,
) -> np.ndarray:
    """Robust objective of each gain set (rows of (S, G) gains) with the TRUE law.

    Every (gain set, plant) pair is one rollout; :func:`simulate_batch` runs them in chunks
    (``chunk``: its default when None), sharded over ``devices`` local devices (None: all).
    Returns (S,) objective values.
    """
    per = evaluate_per_plant(spec, gain_sets, plants, chunk, devices)
    opts = spec.options
    return np.array(
        [float(robust_statistic(jnp.asarray(row), opts.statistic, opts.cvar_level)) for row in per]
    )


def evaluate_per_plant(
    spec: TuneSpec,
    gain_sets: np.ndarray,
    plants: dict,
    chunk: int | None = None,
    devices: int | None = None,
) -> np.ndarray:
    """J of every (gain set, plant) pair with the TRUE law (as :func:`evaluate`, before the
    statistic): an (S, n) array, row s for gain set s."""
    ov, index = _pairs(spec, gain_sets, plants)
    res = simulate_batch(
        ov,
        spec.sweep.base,
        spec.settings,
        seed=spec.sweep.seed,
        variant_index=index,
        chunk=chunk,
        sharding=batch_sharding(devices)[0],
    )
    per = np.asarray(penalised_objective(res, with_values(spec.sweep.base, ov), spec))
    return per.reshape(gain_sets.shape[0], -1)


def stability_share(
    spec: TuneSpec, gain_sets: np.ndarray, plants: dict, devices: int | None = None
) -> np.ndarray:
    """Share of the plants on which (3.4) holds a posteriori in every tuned channel, per gain
    set (rows of (S, G) gains), true law, sharded over ``devices`` (None: all). Returns (S,)."""
    settings = dataclasses.replace(spec.settings, stability=True)
    ov, index = _pairs(spec, gain_sets, plants)
    res = simulate_batch(
        ov,
        spec.sweep.base,
        settings,
        seed=spec.sweep.seed,
        variant_index=index,
        sharding=batch_sharding(devices)[0],
    )
    cols = res.stability_columns(with_values(spec.sweep.base, ov).gains, settings.stability_q)
    holds = np.all([cols[f"{ch}.cond_holds"] for ch in spec.inner_channels], axis=0)
    return np.mean((holds & ~np.asarray(res.diverged)).reshape(gain_sets.shape[0], -1), axis=1)


def random_search(
    spec: TuneSpec, candidates: int, plants: dict, seed: int, devices: int | None = None
) -> tuple[np.ndarray, float]:
    """Best of ``candidates`` gain sets drawn log-uniformly in [g0/box, g0*box] (true law;
    sharded over ``devices``, None: all). Returns the (G,) gains and their objective."""
    rng = np.random.default_rng(seed)
    g0 = portable.exp(initial_log_gains(spec))
    box = math.log(spec.options.random_search_box)
    sets = g0 * portable.exp(rng.uniform(-box, box, (candidates, len(g0))))
    values = evaluate(spec, sets, plants, devices=devices)
    best = int(np.nanargmin(np.where(np.isfinite(values), values, np.inf)))
    return sets[best], float(values[best])
