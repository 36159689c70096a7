"""Strict numerics for every test: float64 on, strict dtype and rank promotion, four forced CPU devices (for sharding tests),
and a persistent compilation cache so repeated runs of the suite compile less."""

import os

# Must be set before jax is imported anywhere.
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=4")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
# strict numerics, as diffrax's suite runs: no implicit dtype promotion between arrays, no
# implicit rank broadcasting (a silent float64 upcast or a (N,) + (N, 1) is a bug here)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update(
    "jax_compilation_cache_dir", os.path.join(os.path.dirname(__file__), "..", ".jax_cache")
)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
