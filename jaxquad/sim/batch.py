"""Entry points around the one-vehicle :func:`~jaxquad.sim.closed_loop.rollout`: validation,
precision and casting, PRNG keys, jit, and the batch runner (vmap, chunks of one compiled
shape, padding, sharding, the guarded re-run of variants that went non-finite).

:func:`simulate` runs one vehicle; :func:`simulate_batch` runs N variants given as ``(N,)``
arrays of any leaves.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad import interrupt
from jaxquad._xla import compiler
from jaxquad._xla.precision import float64, to_host
from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params, validate
from jaxquad.sim.closed_loop import finish, rollout, run_samples, start_carry
from jaxquad.sim.failure import Reason
from jaxquad.sim.features import check_horizon, with_features
from jaxquad.sim.loop import make_loop
from jaxquad.sim.result import Result
from jaxquad.sim.settings import Settings


def cast(tree, settings: Settings):
    """Cast every leaf to the run's float dtype."""
    dtype = jnp.float64 if settings.x64 else jnp.float32
    return jax.tree.map(lambda v: jnp.asarray(v, dtype), tree)


def check_seed(seed, name: str = "seed") -> None:
    """Refuse a seed (or a variant index, ``name``) JAX would truncate: keys keep 32 bits
    (2**32 repeats seed 0's noise)."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or not 0 <= seed < 2**32:
        raise ConfigError(name, f"value {seed!r} is out of range; allowed: integer 0..{2**32 - 1}")


def variant_keys(seed: int, index) -> jax.Array:
    """Per-variant PRNG keys: ``fold_in(PRNGKey(seed), variant index)``; index shape (N,)."""
    return fold_in_each(jax.random.PRNGKey(seed), index)


def fold_in_each(base_key, index) -> jax.Array:
    """``fold_in(base_key, i)`` for every i of ``index`` (N,): the keys of :func:`variant_keys`
    from an already made base key (traceable; used inside the compiled batch)."""
    return jax.vmap(lambda i: jax.random.fold_in(base_key, i))(jnp.asarray(index, jnp.uint32))


_rollout_jit = compiler.jit(rollout, static_argnums=1)


def _base_params(params: Params | None, vehicle: str | None) -> Params:
    """The tree a run starts from: ``params``, the preset ``vehicle``'s, or ``Params()``."""
    if vehicle is None:
        return Params() if params is None else params
    from jaxquad.physics.presets import vehicle_params

    if params is not None:
        raise ConfigError(
            "vehicle",
            "give params or vehicle, not both; a changed preset is "
            "with_values(vehicle_params(NAME), {...}) as params",
        )
    return vehicle_params(vehicle)


def simulate(
    params: Params | None = None,
    settings: Settings | None = None,
    seed: int = 0,
    vehicle: str | None = None,
    variant: int = 0,
) -> Result:
    """Validate, compile (once per settings) and run one vehicle.

    Args:
        params: parameter tree; defaults to the paper's vehicle and Table I gains (or to
            the preset ``vehicle``).
        settings: static settings; defaults to :class:`Settings()`.
        seed: measurement-noise seed (the run is variant ``variant`` of that seed).
        variant: the variant index whose random parts (noise, turbulence) this run draws:
            ``fold_in(PRNGKey(seed), variant)``, as variant ``variant`` of a sweep with that
            seed (so one sweep row replays alone).
        vehicle: a preset's name (:data:`jaxquad.physics.presets.VEHICLES`) whose
            parameters fly, instead of ``params``; to change a preset, pass
            ``with_values(vehicle_params(NAME), {...})`` as ``params``.

    Returns:
        :class:`Result` with scalar leaves.

    Raises:
        ConfigError: a leaf is out of range, an unknown ``vehicle``, or both ``params`` and
            ``vehicle`` (before anything is compiled).
    """
    params = _base_params(params, vehicle)
    settings = Settings() if settings is None else settings
    check_seed(seed)
    check_seed(variant, "variant")
    validate(params, np.float64 if settings.x64 else np.float32)
    check_trajectory_memory(1, settings)
    check_horizon(params, settings)
    settings = with_features(params, settings)
    with float64(settings.x64):
        params, key = cast(params, settings), variant_keys(seed, [variant])[0]
        result = _rollout_one(params, settings, key)
        if _went_nonfinite(result).any():
            result = _rollout_one(params, _guarded(settings), key)
        return to_host(result) if settings.x64 else result


def _rollout_one(params: Params, settings: Settings, key) -> Result:
    """:data:`_rollout_jit`, in segments past :data:`ONE_CALL_STEPS` (see :func:`_rollouts`)."""
    length = segment_length(settings, 1, jax.default_backend())
    interrupt.check()
    if length >= settings.n_ctrl:
        return _rollout_jit(params, settings, key)
    carry = _start_one(params, settings, key)
    for k0 in range(0, settings.n_ctrl, length):
        carry = _segment_one(
            params, settings, key, np.int32(k0), min(length, settings.n_ctrl - k0), carry
        )
        jax.block_until_ready(carry)
        interrupt.check()
    return _finish_one(params, settings, carry)


@functools.partial(compiler.jit, static_argnums=1)
def _start_one(params: Params, settings: Settings, key):
    return start_carry(params, make_loop(settings), key)


@functools.partial(compiler.jit, static_argnums=(1, 4))
def _segment_one(params: Params, settings: Settings, key, k0, length: int, carry):
    ks = k0 + jnp.arange(length, dtype=jnp.int32)
    return run_samples(carry, ks, params, make_loop(settings), key)


@functools.partial(compiler.jit, static_argnums=1)
def _finish_one(params: Params, settings: Settings, carry) -> Result:
    return finish(carry, params, make_loop(settings))


def _put_rows(rows: np.ndarray, a, b):
    """``a`` with its rows ``rows`` replaced by the first ``len(rows)`` rows of ``b``."""
    return a.at[rows].set(b[: len(rows)])


def _guarded(settings: Settings) -> Settings:
    import dataclasses

    return dataclasses.replace(settings, guard_nonfinite=True)


def _went_nonfinite(result: Result) -> np.ndarray:
    """Variants to re-run with the guarded step: failed as non-finite, or holding a
    non-finite index or final value (an index sum that overflowed); bool, shape of a leaf."""
    bad = np.asarray(result.reason) == int(Reason.NON_FINITE)
    for leaf in jax.tree.leaves(
        (result.metrics, result.peak_rpm, result.final_error, result.position_metrics)
    ):
        bad = bad | ~np.isfinite(np.asarray(leaf))
    return bad


def _rerun_guarded(
    result: Result, base: Params, overrides: dict, settings: Settings, seed_key, index: np.ndarray
) -> Result:
    """``result`` with the variants that went non-finite re-run under ``guard_nonfinite``
    (in batches of ``ALIGN_PER_DEVICE`` rows: one more compiled shape, and only when needed)."""
    rows = np.flatnonzero(_went_nonfinite(result))
    if not len(rows):
        return result
    guarded = _guarded(settings)
    length = segment_length(guarded, ALIGN_PER_DEVICE, jax.default_backend())
    for start in range(0, len(rows), ALIGN_PER_DEVICE):
        take = rows[padded_rows(len(rows), ALIGN_PER_DEVICE, start)]
        ov = {key: v[take] for key, v in overrides.items()}
        fixed = _rollouts(base, ov, guarded, seed_key, index[take], length)
        done = take[: min(ALIGN_PER_DEVICE, len(rows) - start)]
        result = jax.tree.map(functools.partial(_put_rows, done), result, fixed)
    return result


@functools.partial(compiler.jit, static_argnums=2)
def _batched(base: Params, overrides: dict, settings: Settings, seed_key, index) -> Result:
    # the variants' noise keys are made here, inside the compiled call: made eagerly they
    # cost ~0.3 s of dispatch before the first call (and are dead code without noise)
    keys = fold_in_each(seed_key, index)
    return jax.vmap(lambda ov, key: rollout(with_values(base, ov), settings, key))(overrides, keys)


#: Wall time [s] one compiled segment of a long rollout aims at: SIGINT and SIGTERM are
#: acted on between segments, so a run stops within about this long.
SEGMENT_S = 1.0
#: Cost model of one plant step of a batch on one device: (fixed, per row) seconds. CPU:
#: measured (reports/benchmarks.md: ~11 us a step for 1 to 50 rows a device, ~2.4e7
#: variant-steps/s a core for thousands). Accelerators: an estimate, not a measurement.
STEP_COST_S = {"cpu": (1.1e-5, 1 / 2.4e7), "accelerator": (2e-5, 1 / 2e9)}
#: Plant steps up to which a rollout is always one compiled call (60 s at dt = 1 ms): a
#: segment costs a round trip to the host and, where it does not divide the horizon, a
#: compile of its own; the common horizons never pay either.
ONE_CALL_STEPS = 60_000


def segment_length(settings: Settings, rows_per_device: int, platform: str = "cpu") -> int:
    """Control samples per compiled segment of a rollout of ``rows_per_device`` rows per
    device: ``settings.n_ctrl`` (one call) up to :data:`ONE_CALL_STEPS` plant steps, or with a
    recorded trajectory or gradient checkpoints; beyond, the samples that take about
    :data:`SEGMENT_S` by :data:`STEP_COST_S`, shortened (to no less than half) to a divisor of
    ``n_ctrl`` when there is one, so that every segment has one compiled shape."""
    n = settings.n_ctrl
    if settings.n_steps <= ONE_CALL_STEPS or settings.record_every or settings.checkpoint_every:
        return n
    fixed, per_row = STEP_COST_S["cpu" if platform == "cpu" else "accelerator"]
    step_s = (fixed + per_row * max(rows_per_device, 1)) * settings.substeps
    target = max(1, int(SEGMENT_S / step_s))
    if target >= n:
        return n
    for length in range(target, max(target // 2, 1) - 1, -1):
        if n % length == 0:
            return length
    return target


@functools.partial(compiler.jit, static_argnums=2)
def _batched_start(base: Params, overrides: dict, settings: Settings, seed_key, index):
    keys = fold_in_each(seed_key, index)
    loop = make_loop(settings)
    return jax.vmap(lambda ov, key: start_carry(with_values(base, ov), loop, key))(overrides, keys)


@functools.partial(compiler.jit, static_argnums=(2, 6))
def _batched_segment(
    base: Params, overrides: dict, settings: Settings, seed_key, index, k0, length: int, carry
):
    keys = fold_in_each(seed_key, index)
    loop = make_loop(settings)
    ks = k0 + jnp.arange(length, dtype=jnp.int32)
    return jax.vmap(lambda ov, key, c: run_samples(c, ks, with_values(base, ov), loop, key))(
        overrides, keys, carry
    )


@functools.partial(compiler.jit, static_argnums=2)
def _batched_finish(base: Params, overrides: dict, settings: Settings, carry) -> Result:
    loop = make_loop(settings)
    return jax.vmap(lambda ov, c: finish(c, with_values(base, ov), loop))(overrides, carry)


def _rollouts(
    base: Params, overrides: dict, settings: Settings, seed_key, index, length: int
) -> Result:
    """:func:`_batched`, in segments of ``length`` control samples when that is shorter than
    the horizon: the carry goes from one compiled call to the next, the same numbers as one
    scan, and :func:`jaxquad.interrupt.check` runs between segments."""
    interrupt.check()
    n = settings.n_ctrl
    if length >= n:
        return _batched(base, overrides, settings, seed_key, index)
    carry = _batched_start(base, overrides, settings, seed_key, index)
    for k0 in range(0, n, length):
        carry = _batched_segment(
            base, overrides, settings, seed_key, index, np.int32(k0), min(length, n - k0), carry
        )
        # wait for it: dispatch is asynchronous, and a signal is acted on only between
        # segments that have run
        jax.block_until_ready(carry)
        interrupt.check()
    return _batched_finish(base, overrides, settings, carry)


@functools.partial(jax.jit, static_argnums=1)
def _head(tree, rows: int):
    """The first ``rows`` rows of every leaf: one compiled call (~60 eager slices of the
    result cost ~0.2 s of dispatch on a first call)."""
    return jax.tree.map(lambda a: a[:rows], tree)


@jax.jit
def _join(parts):
    """Leaf-wise concatenation of the chunks' results (one compiled call)."""
    return jax.tree.map(lambda *a: jnp.concatenate(a), *parts)


def chunk_size(n: int, ndev: int, chunk: int) -> int:
    """Rows per call of the compiled rollout when N = ``n`` variants run over ``ndev`` devices
    in chunks of at most ``chunk``: near-equal chunks, each rounded up to a multiple of
    ``ALIGN_PER_DEVICE`` rows per device (XLA's vector loops run much slower on odd
    per-device lengths: benchmarks/README.md, item 4)."""
    pieces = -(-n // chunk)
    unit = ndev * ALIGN_PER_DEVICE
    return -(-n // (pieces * unit)) * unit


def padded_rows(n: int, size: int, start: int = 0) -> np.ndarray:
    """Row positions start .. start + size - 1 of an n-row batch, those past the end repeating
    row n - 1: how every fixed-shape call here pads its last, shorter batch."""
    return np.minimum(np.arange(start, start + size), n - 1)


#: Variants per CPU device in one call of the compiled rollout: past a few thousand the ~100
#: arrays of a step no longer fit the cache (benchmarks/README.md, item 4), so
#: :func:`simulate_batch` runs larger batches in chunks.
CHUNK_PER_DEVICE = 8192
#: The same on an accelerator, which needs a wide batch to fill it and has no such cache
#: edge; a few KB of carry and temporaries per variant, so a chunk takes a few GB.
CHUNK_PER_ACCELERATOR = 1 << 20
#: Rows per device a chunk is rounded up to (see :func:`simulate_batch`).
ALIGN_PER_DEVICE = 16


def simulate_batch(
    overrides: dict,
    params: Params | None = None,
    settings: Settings | None = None,
    seed: int = 0,
    first_index: int = 0,
    variant_index=None,
    sharding=None,
    chunk: int | None = None,
    vehicle: str | None = None,
) -> Result:
    """Run N variants at once: ``overrides`` maps dotted keys to ``(N,)`` arrays.

    Example: ``simulate_batch({"plant.m": np.linspace(0.4, 0.6, 8)})``. Leaves not named
    keep their value from ``params``. Variant i gets the noise key of global index
    ``first_index + i``, or ``variant_index[i]`` when given (so chunked and unchunked runs
    agree).

    Args:
        sharding: optional ``jax.sharding.Sharding`` for the batch axis (see
            :mod:`jaxquad.sweep.devices`); the computation follows the data.
        chunk: variants per call of the compiled rollout (default ``CHUNK_PER_DEVICE``, on
            an accelerator ``CHUNK_PER_ACCELERATOR``, times the number of devices the
            sharding spans); larger batches run in near-equal
            chunks with one compiled shape, padded to ``ALIGN_PER_DEVICE`` rows per device.

        vehicle: a preset's name whose parameters the overrides apply to, instead of
            ``params`` (as :func:`simulate`).

    Returns:
        A :class:`Result` whose leaves have shape (N,), its ``varied`` the overrides
        (``to_frame()`` starts with their columns).
    """
    params = _base_params(params, vehicle)
    settings = Settings() if settings is None else settings
    check_seed(seed)
    full, n = _checked_overrides(overrides, params, np.float64 if settings.x64 else np.float32)
    check_horizon(full, settings)
    settings = with_features(full, settings)
    # on the host: padding and chunking are numpy indexing (device gathers of each leaf
    # cost ~0.3 s of dispatch and compilation on a first call)
    host_dtype = np.float64 if settings.x64 else np.float32
    overrides = {k: np.asarray(v, host_dtype) for k, v in overrides.items()}
    index = first_index + np.arange(n) if variant_index is None else variant_index
    if n == 0 or len(index) != n:
        raise ValueError(
            f"simulate_batch needs N >= 1 variants and one variant_index per variant; "
            f"got N = {n}, {len(index)} indices"
        )
    index = np.asarray(index).astype(np.uint32)
    check_trajectory_memory(n, settings)
    with float64(settings.x64):
        base, seed_key = cast(params, settings), jax.random.PRNGKey(seed)
        result = _run_chunks(base, overrides, settings, seed_key, index, sharding, chunk)
        result = _rerun_guarded(result, base, overrides, settings, seed_key, index)
        result = to_host(result) if settings.x64 else result
    # the varied values ride along for Result.to_frame (host arrays, after every tree op)
    return result._replace(varied=overrides)


#: Most bytes the recorded trajectories of one call may take (Settings.record_every).
MAX_TRAJECTORY_BYTES = 4 * 2**30


def check_trajectory_memory(n: int, settings: Settings) -> None:
    """Refuse recorded trajectories that would not fit: N variants x n_ctrl / record_every
    samples x ~60 values, before anything is compiled."""
    if not settings.record_every:
        return
    samples = settings.n_ctrl // settings.record_every
    need = n * samples * 60 * (8 if settings.x64 else 4)
    if need > MAX_TRAJECTORY_BYTES:
        raise ConfigError(
            "settings.record_every",
            f"value {settings.record_every} keeps {samples:_} samples x {n:_} variants, "
            f"~{need / 2**30:.1f} GiB; allowed: at most {MAX_TRAJECTORY_BYTES / 2**30:.0f} GiB "
            "(record less often, or fewer variants)",
        )


def _checked_overrides(overrides: dict, params: Params, dtype) -> tuple[Params, int]:
    """Refuse overrides that are not 1-D arrays of one length or hold an out-of-range value.

    Returns:
        (the parameters with every override applied, for validation and feature detection;
        the number of variants N).
    """
    if not overrides:
        raise ValueError("simulate_batch needs at least one varied key")
    sizes = {k: np.shape(v) for k, v in overrides.items()}
    n = {s[0] if len(s) == 1 else None for s in sizes.values()}
    if len(n) != 1 or None in n:
        raise ValueError(f"overrides must be 1-D arrays of one common length; got shapes {sizes}")
    full = with_values(params, {k: np.asarray(v, float) for k, v in overrides.items()})
    validate(full, dtype)
    return full, n.pop()


def _default_chunk(sharding) -> int:
    """Variants per compiled call: per device, times the devices the sharding spans."""
    ndev = len(sharding.device_set) if sharding is not None else 1
    platform = _platform(sharding)
    return (CHUNK_PER_DEVICE if platform == "cpu" else CHUNK_PER_ACCELERATOR) * ndev


def _platform(sharding) -> str:
    """The platform (``cpu``, ``gpu``, ...) the batch runs on."""
    return (
        next(iter(sharding.device_set)).platform if sharding is not None else jax.default_backend()
    )


def _run_chunks(base, overrides: dict, settings, seed_key, index, sharding, chunk) -> Result:
    """All variants in near-equal chunks of one compiled shape; the last variant is repeated
    as padding of the last chunk and dropped from the result."""
    n = len(index)
    ndev = len(sharding.device_set) if sharding is not None else 1
    size = chunk_size(n, ndev, _default_chunk(sharding) if chunk is None else chunk)
    length = segment_length(settings, size // ndev, _platform(sharding))
    parts = []
    for start in range(0, n, size):
        stop = min(start + size, n)
        rows = padded_rows(n, size, start)
        ov, ix = {k: v[rows] for k, v in overrides.items()}, index[rows]
        ov, ix = jax.device_put((ov, ix), sharding) if sharding is not None else (ov, ix)
        res = _rollouts(base, ov, settings, seed_key, ix, length)
        parts.append(res if stop - start == size else _head(res, stop - start))
    return parts[0] if len(parts) == 1 else _join(parts)
