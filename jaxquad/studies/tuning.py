"""Gain auto-tuning with optax, by differentiating through the rollout.

The objective of one plant is a weighted sum of its indices (SPEC 9), set per channel in the
spec, plus a penalty if it diverged::

    J(plant) = sum_ch sum_term w[ch][term] * index[ch][term] + diverged_penalty * diverged

and the robust objective over a batch of plants is their mean, or their CVaR at level a (the
mean of the worst (1 - a) share), so that the worst plants count. Gains are optimised in log
space (they stay positive). During optimisation the law is the smooth surrogate of SPEC 6
with a width eps annealed geometrically from ``eps_start`` to ``eps_end``; every number this
module reports (held-out comparison, random search) comes from the true discontinuous law.

A tuning spec is a sweep spec (law, reference, T, dt, seed, ``[fixed]``, ``[montecarlo]`` for
the training plants) plus::

    [tune]
    channels = ["z", "phi", "theta", "psi"]     # which channels' gains move
    gains = ["lambda", "alpha"]                 # which gains ("c" too, if wanted)
    steps = 60                                  # optimiser iterations (early stop on plateau)
    optimizer = "adam"                          # any optax optimiser by name: adam, sgd, adamw, ...
    learning_rate = 0.1                         # in log-gain units
    clip = 1.0                                  # global-norm gradient clipping
    # or any optax chain, which then replaces clip + optimizer (learning rates inside):
    # chain = [{ transform = "clip_by_global_norm", max_norm = 1.0 },
    #          { transform = "add_decayed_weights", weight_decay = 1e-4 },
    #          { transform = "adam", learning_rate = 0.05, b1 = 0.8 }]
    resample = true                             # new training plants every step (else fixed)
    statistic = "cvar"                          # or "mean"
    cvar_level = 0.8
    eps_start = 0.5                             # smooth-law width, annealed to eps_end
    eps_end = 0.01
    patience = 15                               # early stop after this many steps without
    min_improvement = 1e-3                      #   a relative improvement of this much
    diverged_penalty = 100.0
    random_search_box = 30.0                    # candidates log-uniform in [g/box, g*box]
    gradient = "smooth"                         # or "straight-through": the true law forward,
                                                #   the surrogate's derivatives backward
    init_candidates = 0                         # multi-start: begin from the best of this many
                                                #   random candidates (true law; counted in rollouts)
    backtrack = false                           # true-law acceptance: a step whose true
    backtrack_factor = 0.5                      #   objective is worse than the best so far is
                                                #   undone and the step length shrinks by this
                                                #   factor (grows back by 1/sqrt(factor) on success)
    stability_weight = 0.0                      # > 0: add this weight times the (3.4)
                                                #   deficit of every tuned channel (see
                                                #   stability_deficit) to J; runs then carry
                                                #   the a-posteriori bounds (Settings.stability)

    [objective.z]                               # weights per channel and index
    ITAE = 1.0
    chattering = 1e-4

    [heldout]                                   # plants nobody tunes on
    samples = 256
    seed = 99
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxquad._xla import compiler
from jaxquad.errors import ConfigError
from jaxquad.physics.params import Params, get, with_values
from jaxquad.physics.state import CHANNELS
from jaxquad.sim.batch import (
    cast,
    check_seed,
    padded_rows,
    simulate_batch,
    variant_keys,
)
from jaxquad.sim.closed_loop import rollout
from jaxquad.sim.settings import POSITION_REFERENCES
from jaxquad.studies.sampling import variant_table
from jaxquad.studies.spec import SweepSpec, parse_spec, public_key, read_toml
from jaxquad.studies.sweep import batch_sharding

TERMS = ("ISE", "IAE", "ITSE", "ITAE", "MSE", "effort", "peak_u", "chattering")
GAIN_NAMES = {"lambda": "lam", "alpha": "alpha", "c": "c"}
TUNE_DEFAULTS = dict(
    channels=list(CHANNELS),
    gains=["lambda", "alpha"],
    steps=60,
    optimizer="adam",
    learning_rate=0.1,
    clip=1.0,
    resample=True,
    statistic="cvar",
    cvar_level=0.8,
    eps_start=0.5,
    eps_end=0.01,
    patience=15,
    min_improvement=1e-3,
    diverged_penalty=100.0,
    random_search_box=30.0,
    init_candidates=0,
    stability_weight=0.0,
    gradient="smooth",
    backtrack=False,
    backtrack_factor=0.5,
    chain=None,
)


@dataclass(frozen=True)
class TuneSpec:
    """A parsed tuning spec: the training-plant sweep, the tuner's options, the weights."""

    sweep: SweepSpec
    options: dict
    weights: dict  # channel -> {term: weight}
    heldout_samples: int
    heldout_seed: int

    @property
    def settings(self):
        """The runs' settings: the sweep's, with the (3.4) bounds on when they are penalised."""
        st = self.sweep.settings
        if self.options["stability_weight"] > 0 and not st.stability:
            st = dataclasses.replace(st, stability=True)
        return st

    @property
    def keys(self) -> list[str]:
        """Canonical dotted keys of the tuned gains, e.g. ``gains.z.lam``."""
        return [
            f"gains.{ch}.{GAIN_NAMES[g]}"
            for ch in self.options["channels"]
            for g in self.options["gains"]
        ]


def load_tune_spec(path: str) -> TuneSpec:
    """Read and validate a tuning spec; errors name the offending key."""
    return parse_tune_spec(read_toml(path), path)


def parse_tune_spec(raw: dict, path: str = "tune.toml") -> TuneSpec:
    raw = dict(raw)
    tune = dict(raw.pop("tune", {}))
    objective = raw.pop("objective", {})
    heldout = raw.pop("heldout", {})
    name = os.path.basename(path)
    unknown = set(tune) - set(TUNE_DEFAULTS)
    if unknown:
        raise ConfigError(
            f"{name}: [tune] {sorted(unknown)[0]}",
            f"unknown key; allowed: {', '.join(TUNE_DEFAULTS)}",
        )
    options = {**TUNE_DEFAULTS, **tune}
    for ch in options["channels"]:
        if ch not in CHANNELS:
            raise ConfigError(
                f"{name}: [tune] channels",
                f"unknown channel {ch!r}; allowed: {', '.join(CHANNELS)}",
            )
    for g in options["gains"]:
        if g not in GAIN_NAMES:
            raise ConfigError(
                f"{name}: [tune] gains", f"unknown gain {g!r}; allowed: {', '.join(GAIN_NAMES)}"
            )
    if options["gradient"] not in ("smooth", "straight-through"):
        raise ConfigError(
            f"{name}: [tune] gradient",
            f"unknown value {options['gradient']!r}; allowed: smooth, straight-through",
        )
    if options["statistic"] not in ("mean", "cvar"):
        raise ConfigError(
            f"{name}: [tune] statistic",
            f"unknown value {options['statistic']!r}; allowed: mean, cvar",
        )
    if not isinstance(options["init_candidates"], int) or options["init_candidates"] < 0:
        raise ConfigError(
            f"{name}: [tune] init_candidates",
            f"value {options['init_candidates']!r} out of range; allowed: integer >= 0",
        )
    if not 0 <= options["cvar_level"] < 1:
        raise ConfigError(
            f"{name}: [tune] cvar_level",
            f"value {options['cvar_level']} out of range; allowed: [0, 1)",
        )
    if options["chain"] is not None:
        build_optimiser(options, name)  # errors name the transform and its arguments
    if not hasattr(optax, options["optimizer"]):
        raise ConfigError(
            f"{name}: [tune] optimizer", f"unknown optax optimiser {options['optimizer']!r}"
        )
    for k in ("steps", "patience"):
        if not isinstance(options[k], int) or options[k] < 1:
            raise ConfigError(
                f"{name}: [tune] {k}", f"value {options[k]!r} out of range; allowed: integer >= 1"
            )
    if not (
        isinstance(options["backtrack_factor"], (int, float))
        and 0 < options["backtrack_factor"] < 1
    ):
        raise ConfigError(
            f"{name}: [tune] backtrack_factor",
            f"value {options['backtrack_factor']!r} out of range; allowed: (0, 1)",
        )
    if not (
        isinstance(options["stability_weight"], (int, float)) and options["stability_weight"] >= 0
    ):
        raise ConfigError(
            f"{name}: [tune] stability_weight",
            f"value {options['stability_weight']!r} out of range; allowed: >= 0",
        )
    for k in ("learning_rate", "clip", "eps_start", "eps_end", "random_search_box"):
        if not (isinstance(options[k], (int, float)) and options[k] > 0):
            raise ConfigError(
                f"{name}: [tune] {k}", f"value {options[k]!r} out of range; allowed: > 0"
            )
    weights = {}
    allowed = list(CHANNELS) + (["x", "y"] if raw.get("reference") in POSITION_REFERENCES else [])
    for ch, terms in objective.items():
        if ch not in allowed or not isinstance(terms, dict):
            raise ConfigError(
                f"{name}: [objective.{ch}]", f"unknown channel; allowed: {', '.join(allowed)}"
            )
        for term, w in terms.items():
            if term not in TERMS:
                raise ConfigError(
                    f"{name}: [objective.{ch}] {term}",
                    f"unknown index; allowed: {', '.join(TERMS)}",
                )
            if not isinstance(w, (int, float)) or w < 0:
                raise ConfigError(
                    f"{name}: [objective.{ch}] {term}", f"weight {w!r} out of range; allowed: >= 0"
                )
        weights[ch] = {t: float(w) for t, w in terms.items()}
    if not weights:
        raise ConfigError(
            f"{name}: [objective]", "empty: give at least one weight, e.g. [objective.z] ITAE = 1"
        )
    for k in set(heldout) - {"samples", "seed"}:
        raise ConfigError(f"{name}: [heldout] {k}", "unknown key; allowed: samples, seed")
    sweep = parse_spec(raw, path)
    if not sweep.mc:
        raise ConfigError(
            f"{name}: [montecarlo]", "a tuning spec needs training plants ([montecarlo.fields])"
        )
    heldout_seed = heldout.get("seed", (sweep.seed + 1) % 2**32)
    try:
        check_seed(heldout_seed)
    except ConfigError as exc:
        raise ConfigError(f"{name}: [heldout] seed", str(exc).split(": ", 1)[1]) from None
    return TuneSpec(
        sweep=sweep,
        options=options,
        weights=weights,
        heldout_samples=int(heldout.get("samples", 256)),
        heldout_seed=heldout_seed,
    )


def build_optimiser(options: dict, name: str = "tune.toml") -> optax.GradientTransformation:
    """``[tune] chain`` as an optax chain, or clip_by_global_norm(clip) + optimizer(lr)."""
    if options["chain"] is None:
        return optax.chain(
            optax.clip_by_global_norm(options["clip"]),
            getattr(optax, options["optimizer"])(options["learning_rate"]),
        )
    if not isinstance(options["chain"], list) or not options["chain"]:
        raise ConfigError(
            f"{name}: [tune] chain",
            'must be a non-empty list of tables { transform = "<optax name>", <arguments> }',
        )
    parts = []
    for i, item in enumerate(options["chain"]):
        where = f"{name}: [tune] chain[{i}]"
        if not isinstance(item, dict) or "transform" not in item:
            raise ConfigError(where, 'needs transform = "<optax name>" (e.g. "adam")')
        kwargs = {k: v for k, v in item.items() if k != "transform"}
        fn = getattr(optax, str(item["transform"]), None)
        if not callable(fn):
            raise ConfigError(
                f"{where} transform", f"unknown optax transform {item['transform']!r}"
            )
        try:
            parts.append(fn(**kwargs))
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"{where} {item['transform']}", f"bad arguments {kwargs}: {exc}"
            ) from None
    return optax.chain(*parts)


# ----------------------------------------------------------------------------- objective
def plant_objective(result, weights: dict, diverged_penalty: float):
    """J of one plant (or of a batch, elementwise) from a rollout :class:`Result`."""
    total = 0.0
    for ch, terms in weights.items():
        m = (
            result.position_metrics[("x", "y").index(ch)]
            if ch in ("x", "y")
            else getattr(result.metrics, ch)
        )
        for term, w in terms.items():
            total = total + w * getattr(m, term)
    return total + jnp.where(result.diverged, diverged_penalty, 0.0)


def stability_deficit(acc, gains, q: float):
    """How far condition (3.4) is from holding on one run, for one channel (0 where it holds).

    In log units, differentiable: ``relu(log C - log(K_m alpha))`` (the alpha condition) plus,
    where that one holds, ``relu(log lambda_min - log lambda)``, plus ``relu(q - 1)`` when a
    finite u_max makes q exceed 1. ``acc`` is the channel's
    :class:`~jaxquad.stability.a_posteriori.StabilityAccumulator` (a-posteriori bounds of the run) and
    ``gains`` its :class:`~jaxquad.physics.params.ChannelGains`; same formulas as
    :func:`jaxquad.stability.a_posteriori.condition`.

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
    U_M = jnp.where(finite, u_max, acc.max_h_over_k / q)
    q_used = jnp.where(finite, acc.max_h_over_k / u_max, q)
    C = acc.max_dh + jnp.where(acc.max_dk > 0, U_M * acc.max_dk, 0.0)
    K_m = jnp.maximum(acc.min_k, tiny)
    drive = K_m * gains.alpha
    alpha_deficit = jax.nn.relu(jnp.log(jnp.maximum(C, tiny)) - jnp.log(drive))
    gap = drive - C
    q_safe = jnp.minimum(q_used, 0.999)
    lam_min = (
        jnp.sqrt(2.0 / jnp.where(gap > 0, gap, 1.0))
        * (drive + C)
        * acc.max_k
        * (1 + q_safe)
        / (K_m**2 * (1 - q_safe))
    )
    lam_deficit = jnp.where(gap > 0, jax.nn.relu(jnp.log(lam_min) - jnp.log(gains.lam)), 0.0)
    return jnp.where(valid, alpha_deficit + lam_deficit + jax.nn.relu(q_used - 1.0), 0.0)


def penalised_objective(result, params: Params, spec: TuneSpec):
    """J of one plant (elementwise over a batch): :func:`plant_objective` plus, when
    ``stability_weight`` > 0, that weight times the (3.4) deficit summed over the tuned
    channels."""
    opts = spec.options
    j = plant_objective(result, spec.weights, opts["diverged_penalty"])
    if opts["stability_weight"] > 0:
        if result.stability is None:
            raise ValueError(
                "stability_weight > 0 needs runs with Settings.stability = True "
                "(use TuneSpec.settings)"
            )
        q = spec.settings.stability_q
        j = j + opts["stability_weight"] * sum(
            stability_deficit(getattr(result.stability, ch), getattr(params.gains, ch), q)
            for ch in opts["channels"]
        )
    return j


def robust_statistic(values, statistic: str, level: float):
    """Mean, or CVaR at ``level`` (mean of the worst ceil((1 - level) n) values)."""
    if statistic == "mean":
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
    base = cast(spec.sweep.base, settings)
    keys = spec.keys
    opts = spec.options
    most = batch_sharding(devices)[1]  # validates ``devices``

    def one(ov, key, log_gains, eps):
        values = {k: jnp.exp(log_gains[i]) for i, k in enumerate(keys)}
        values.update(ov)
        values["eps"] = eps
        params = with_values(base, values)
        return penalised_objective(rollout(params, settings, key), params, spec)

    def one_device(ov, variant_keys, log_gains, eps):
        """(B,) objectives of the B plants of ``ov`` for one gain vector, on one device."""
        # The gains go in batched, one copy per plant: shared (unbatched) under vmap, every
        # use of a gain in the step is a broadcast whose transpose sums the cotangent over
        # the plants: ~28 reductions per step in the backward pass (one per gain and use).
        # Batched, each plant's gain cotangent accumulates elementwise along the scan and the
        # broadcast below sums them once (benchmarks/README.md, item 15).
        log_gains = jnp.asarray(log_gains)
        per_plant_gains = jnp.broadcast_to(log_gains, (len(variant_keys),) + log_gains.shape)
        return jax.vmap(one, in_axes=(0, 0, 0, None))(ov, variant_keys, per_plant_gains, eps)

    @functools.cache
    def per_plant(ndev: int):
        """The (B,) per-plant objectives, split over ``ndev`` devices."""
        sharding = batch_sharding(ndev)[0]
        if sharding is None:
            return one_device
        # One block of plants per device, written out with shard_map: left to jit's sharding
        # propagation, the backward pass through the scan runs replicated (benchmarks/README.md,
        # item 8). The gains are replicated, so their cotangents
        # are summed over the devices. check_vma=False: the rollout's initial carry is a
        # constant (device-invariant), its later values vary per device.
        from jax.sharding import PartitionSpec as P

        axis = P(sharding.mesh.axis_names[0])
        # (jit: called outside a jit, e.g. under vmap in a notebook, shard_map would otherwise
        # run op by op, compiling every primitive of the rollout separately)
        return jax.jit(
            jax.shard_map(
                one_device,
                mesh=sharding.mesh,
                in_specs=(axis, axis, P(), P()),
                out_specs=axis,
                check_vma=False,
            )
        )

    def objective(log_gains, plant_overrides, eps):
        n = len(next(iter(plant_overrides.values())))
        ndev = min(most, n)  # e.g. one plant per call under vmap: no padding
        rows = padded_rows(n, -(-n // ndev) * ndev)  # padded to the devices
        ov = (
            plant_overrides
            if len(rows) == n
            else {k: jnp.asarray(v)[rows] for k, v in plant_overrides.items()}
        )
        per = per_plant(ndev)(ov, variant_keys(spec.sweep.seed, rows), log_gains, eps)[:n]
        return robust_statistic(per, opts["statistic"], opts["cvar_level"])

    return objective


def draw_plants(spec: TuneSpec, samples: int, seed: int) -> dict:
    """Training or held-out plants: the spec's Monte Carlo fields with another size/seed."""
    s = dataclasses.replace(spec.sweep, samples=samples, seed=seed, grid={}, sensitivity=False)
    table = variant_table(s)
    return {d.key: table[d.key].to_numpy(float) for d in s.mc}


def initial_log_gains(spec: TuneSpec) -> np.ndarray:
    return np.log(np.array([float(get(spec.sweep.base, k)) for k in spec.keys]))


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
    return np.array(
        [
            float(
                robust_statistic(
                    jnp.asarray(row), spec.options["statistic"], spec.options["cvar_level"]
                )
            )
            for row in per.reshape(gain_sets.shape[0], -1)
        ]
    )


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
    holds = np.all([cols[f"{ch}.cond_holds"] for ch in spec.options["channels"]], axis=0)
    return np.mean((holds & ~np.asarray(res.diverged)).reshape(gain_sets.shape[0], -1), axis=1)


def random_search(
    spec: TuneSpec, candidates: int, plants: dict, seed: int, devices: int | None = None
) -> tuple[np.ndarray, float]:
    """Best of ``candidates`` gain sets drawn log-uniformly in [g0/box, g0*box] (true law;
    sharded over ``devices``, None: all)."""
    rng = np.random.default_rng(seed)
    g0 = np.exp(initial_log_gains(spec))
    box = math.log(spec.options["random_search_box"])
    sets = g0 * np.exp(rng.uniform(-box, box, (candidates, len(g0))))
    values = evaluate(spec, sets, plants, devices=devices)
    best = int(np.nanargmin(np.where(np.isfinite(values), values, np.inf)))
    return sets[best], float(values[best])


# ----------------------------------------------------------------------------- the tuner
@dataclass
class TuneResult:
    """Outcome of :func:`tune`: tuned gains, per-iteration history, rollouts used."""

    keys: list
    gains: np.ndarray
    history: list  # dicts: step, objective, grad_norm, eps, gains
    rollouts: int
    wall_s: float


def tune(spec: TuneSpec, progress=print, devices: int | None = None) -> TuneResult:
    """Run the optimiser (see the module docstring). Deterministic for a fixed spec seed.

    ``devices``: local devices the plants of every rollout batch are split over (None: all).

    Each iteration takes one gradient step on the smooth-law objective and evaluates the
    current gains with the TRUE law on the same plants; the result is the iterate with the
    best true-law objective (the smooth law steers, the true law decides). Both rollouts of
    an iteration count towards ``rollouts`` (the random-search budget).
    """
    opts = spec.options
    smooth = dataclasses.replace(
        spec.settings, smooth=True if opts["gradient"] == "smooth" else "straight-through"
    )
    true = dataclasses.replace(spec.settings, smooth=False)
    dtype = jnp.float64 if smooth.x64 else jnp.float32
    value_and_grad = compiler.jit(jax.value_and_grad(make_objective(spec, smooth, devices)))
    true_objective = compiler.jit(make_objective(spec, true, devices))
    optimiser = build_optimiser(opts)
    t0 = time.time()
    b = spec.sweep.samples
    fixed = draw_plants(spec, b, spec.sweep.seed)
    start = initial_log_gains(spec)
    rollouts = 0
    if opts["init_candidates"]:
        # Global first, local next: the candidates and the initial gains compete on the
        # training plants with the true law; the gradient refines the winner.
        g, v = random_search(
            spec, opts["init_candidates"], fixed, seed=spec.sweep.seed + 5, devices=devices
        )
        v0 = float(evaluate(spec, np.exp(start)[None], fixed, devices=devices)[0])
        rollouts += (opts["init_candidates"] + 1) * b
        if v < v0:
            start = np.log(g)
        if progress:
            progress(
                f"multi-start: best of {opts['init_candidates']} candidates {v:.5g} vs initial "
                f"{v0:.5g}: starting from the {'candidate' if v < v0 else 'initial gains'}"
            )
    theta = jnp.asarray(start, dtype)
    state = optimiser.init(theta)
    history, best, best_theta, stale, skipped = [], math.inf, theta, 0, 0
    # Backtracking: the step that led from the best iterate is remembered (optimiser state and
    # gradient there), so a rejected step is retried shorter without a new gradient.
    scale, best_state, best_grad = 1.0, state, None
    reference = math.inf  # the value at the last significant improvement (for patience)
    backtrack = opts["backtrack"]
    judge = {key: jnp.asarray(v, dtype) for key, v in fixed.items()}
    steps = opts["steps"]
    for k in range(steps):
        frac = k / max(steps - 1, 1)
        eps = opts["eps_start"] * (opts["eps_end"] / opts["eps_start"]) ** frac
        plants = draw_plants(spec, b, spec.sweep.seed + 1000 + k) if opts["resample"] else fixed
        plants = {key: jnp.asarray(v, dtype) for key, v in plants.items()}
        value, grad = value_and_grad(theta, plants, jnp.asarray(eps, dtype))
        # With backtracking the true law judges every iterate on the same (fixed) plants, so
        # that accepting or rejecting a step is not decided by the draw of the plants.
        true_value = float(
            true_objective(theta, judge if backtrack else plants, jnp.asarray(eps, dtype))
        )
        rollouts += 2 * b
        gnorm = float(optax.tree.norm(grad))
        finite = math.isfinite(gnorm) and math.isfinite(float(value))
        entry = {
            "step": k,
            "objective": float(value),
            "true_objective": true_value,
            "grad_norm": gnorm,
            "eps": eps,
            "gains": np.exp(np.asarray(theta)).tolist(),
            "step_scale": scale,
        }
        history.append(entry)
        if progress:
            gains = ", ".join(
                f"{public_key(key)[6:]}={g:.4g}" for key, g in zip(spec.keys, entry["gains"])
            )
            progress(
                f"step {k:3d}  smooth {float(value):.5g}  true {true_value:.5g}  "
                f"|grad| {gnorm:.3g}  eps {eps:.3g}  {gains}"
            )
        improved = math.isfinite(true_value) and true_value < best
        # patience counts steps since the last improvement of min_improvement over the value
        # at the previous such improvement, so many small gains add up
        if math.isfinite(true_value) and true_value < reference * (1 - opts["min_improvement"]):
            stale, reference = 0, true_value
        else:
            stale += 1
        if improved:
            best, best_theta = true_value, theta
            if backtrack and not finite:
                # no usable step from here yet: the next finite gradient anchors the retries
                best_state, best_grad = state, None
        if stale >= opts["patience"]:
            if progress:
                progress(
                    f"early stop: no true-law improvement of {opts['min_improvement']:.0e} "
                    f"in {stale} steps"
                )
            break
        if backtrack and not improved and best_grad is not None:
            # Undo: retry the step from the best iterate, shorter.
            scale *= opts["backtrack_factor"]
            theta, state, grad = best_theta, best_state, best_grad
            if progress:
                progress(
                    f"step {k:3d}: true objective not improved, back to the best iterate, "
                    f"step scale {scale:.3g}"
                )
        elif not finite:  # non-finite guard: skip the step, keep the optimiser state
            skipped += 1
            if progress:
                progress(f"step {k:3d}: non-finite gradient, step skipped ({skipped} so far)")
            continue
        elif backtrack:
            best_state, best_grad = state, grad
            scale = min(1.0, scale / math.sqrt(opts["backtrack_factor"]))
        # optax multiplies its int32 step count into floats, which strict promotion (the
        # test suite's) refuses; everything of jaxquad's own stays strict
        with jax.numpy_dtype_promotion("standard"):
            updates, state = optimiser.update(grad, state, theta)
        theta = optax.apply_updates(theta, jax.tree.map(lambda u, s=scale: s * u, updates))
    return TuneResult(
        keys=spec.keys,
        gains=np.exp(np.asarray(best_theta, float)),
        history=history,
        rollouts=rollouts,
        wall_s=time.time() - t0,
    )


# ----------------------------------------------------------------------------- outputs
def write_gains_toml(keys: list, gains: np.ndarray, path: str, base: Params | None = None) -> None:
    """``[z] lambda = ...`` for every channel (tuned values, the rest from ``base``)."""
    base = Params() if base is None else base
    values = dict(zip(keys, gains))
    lines = [
        "# Gains written by `jaxquad tune`; read by `jaxquad simulate --gains FILE` and",
        "# by sweep specs (gains_file = ...).",
        "",
    ]
    for ch in CHANNELS:
        lines.append(f"[{ch}]")
        for name, leaf in (("lambda", "lam"), ("alpha", "alpha"), ("c", "c"), ("u_max", "u_max")):
            key = f"gains.{ch}.{leaf}"
            v = float(values.get(key, get(base, key)))
            lines.append(f"{name} = {'inf' if math.isinf(v) else repr(v)}")
        lines.append("")
    with open(path, "w") as fh:
        fh.write("\n".join(lines))


def run_tuning(spec: TuneSpec, out: str, progress=print, devices: int | None = None) -> dict:
    """Tune, compare on held-out plants with the true law, write OUT/ (see the CLI); every
    batch of rollouts is split over ``devices`` local devices (None: all)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out, exist_ok=True)
    result = tune(spec, progress=progress, devices=devices)
    write_gains_toml(result.keys, result.gains, os.path.join(out, "gains.toml"), spec.sweep.base)
    # convergence plot
    h = result.history
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].semilogy(
        [e["step"] for e in h], [e["objective"] for e in h], label="smooth law (gradient)"
    )
    ax[0].semilogy([e["step"] for e in h], [e["true_objective"] for e in h], label="true law")
    ax[0].set_xlabel("iteration")
    ax[0].set_ylabel(f"robust objective ({spec.options['statistic']}), training plants")
    ax[0].legend(fontsize=8)
    ax[1].semilogy([e["step"] for e in h], [max(e["grad_norm"], 1e-12) for e in h])
    ax[1].set_xlabel("iteration")
    ax[1].set_ylabel("gradient norm (log-gains)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(f"tuning {spec.sweep.name}: {spec.sweep.settings.law} law", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "convergence.png"), dpi=80)
    plt.close(fig)
    # held-out comparison, true law
    b = spec.sweep.samples
    train = draw_plants(spec, b, spec.sweep.seed)
    heldout = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)
    n_same = max(1, result.rollouts // b)  # candidates for the same rollout budget
    t0 = time.time()
    rs1, _ = random_search(spec, n_same, train, seed=spec.sweep.seed + 7, devices=devices)
    rs10, _ = random_search(spec, 10 * n_same, train, seed=spec.sweep.seed + 8, devices=devices)
    rs_wall = time.time() - t0
    table_i = np.exp(initial_log_gains(spec))
    sets = np.stack([table_i, result.gains, rs1, rs10])
    values = evaluate(spec, sets, heldout, devices=devices)
    labels = [
        "initial (spec/Table I) gains",
        "tuned gains",
        f"random search, {n_same * b} rollouts",
        f"random search, {10 * n_same * b} rollouts",
    ]
    summary = {
        "labels": labels,
        "heldout_objective": values.tolist(),
        "stability_holds": (
            stability_share(spec, sets, heldout, devices).tolist()
            if spec.options["stability_weight"] > 0
            else None
        ),
        "reduction_vs_initial": (1 - values / values[0]).tolist(),
        "rollouts": [0, result.rollouts, n_same * b, 10 * n_same * b],
        "tuner_wall_s": result.wall_s,
        "random_search_wall_s": rs_wall,
        "gains": {
            lab: dict(zip([public_key(k) for k in spec.keys], map(float, g)))
            for lab, g in zip(labels, sets)
        },
    }
    write_summary(spec, result, summary, os.path.join(out, "summary.md"))
    return summary


def write_summary(spec: TuneSpec, result: TuneResult, summary: dict, path: str) -> None:
    s = spec.sweep.settings
    o = spec.options
    lines = [
        f"# Tuning `{spec.sweep.name}`",
        "",
        spec.sweep.description,
        "",
        "Generated by `jaxquad tune`; do not edit by hand.",
        "",
        f"* law `{s.law}`, reference `{s.reference}`, T = {s.T:g} s, dt = {s.dt:g} s, "
        f"{'float64' if s.x64 else 'float32'}",
        f"* tuned: {', '.join(public_key(k) for k in spec.keys)} (log space)",
        "* objective per plant: "
        + " + ".join(
            f"{w:g}*{ch}.{t}" for ch, terms in spec.weights.items() for t, w in terms.items()
        )
        + f" + {o['diverged_penalty']:g}*diverged; over plants: {o['statistic']}"
        + (f" at level {o['cvar_level']:g}" if o["statistic"] == "cvar" else ""),
        f"* training: {spec.sweep.samples} plants per step ({'resampled' if o['resample'] else 'fixed'}), "
        + (
            f"optax chain {[c['transform'] for c in o['chain']]}, gradient "
            if o["chain"]
            else f"optax {o['optimizer']} lr {o['learning_rate']:g}, clip {o['clip']:g}, gradient "
        )
        + f"`{o['gradient']}` of width eps {o['eps_start']:g} -> {o['eps_end']:g}"
        + (
            f", backprop truncated every {s.checkpoint_every} samples"
            if s.truncate_gradient
            else ""
        )
        + (
            f", multi-start from the best of {o['init_candidates']} random gain sets"
            if o["init_candidates"]
            else ""
        )
        + (f", true-law backtracking (factor {o['backtrack_factor']:g})" if o["backtrack"] else "")
        + f"; {len(result.history)} iterations, "
        f"{result.rollouts} rollouts (forward + backward), {result.wall_s:.0f} s",
        f"* held-out: {spec.heldout_samples} plants (seed {spec.heldout_seed}), TRUE law; random "
        f"search: log-uniform in [g/{o['random_search_box']:g}, g*{o['random_search_box']:g}] "
        f"around the initial gains, best on the training plants, {summary['random_search_wall_s']:.0f} s",
    ]
    holds = summary.get("stability_holds")
    if holds is not None:
        lines.append(
            f"* objective includes {o['stability_weight']:g} x the (3.4) deficit of each "
            "tuned channel (a posteriori bounds); last column: share of held-out plants "
            "on which (3.4) holds in every tuned channel"
        )
    lines += [
        "",
        "| gains | held-out robust objective | reduction vs initial | rollouts |"
        + (" (3.4) holds |" if holds is not None else ""),
        "|---|---|---|---|" + ("---|" if holds is not None else ""),
    ]
    for i, (lab, v, r, n) in enumerate(
        zip(
            summary["labels"],
            summary["heldout_objective"],
            summary["reduction_vs_initial"],
            summary["rollouts"],
        )
    ):
        lines.append(
            f"| {lab} | {v:.5g} | {r:.1%} | {n} |"
            + (f" {holds[i]:.0%} |" if holds is not None else "")
        )
    lines += [
        "",
        "## Gains",
        "",
        "| gain | " + " | ".join(summary["labels"]) + " |",
        "|---|" + "---|" * len(summary["labels"]),
    ]
    for k in spec.keys:
        pk = public_key(k)
        lines.append(
            f"| {pk} | "
            + " | ".join(f"{summary['gains'][lab][pk]:.4g}" for lab in summary["labels"])
            + " |"
        )
    lines += ["", "![convergence](convergence.png)", ""]
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
