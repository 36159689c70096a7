"""JAX's persistent compilation cache, for the runs whose wall time is mostly compilation.

A single ``jaxquad simulate`` computes for ~0.1 s and compiles for ~2 s; with the cache on, a
second identical invocation loads the compiled programs from disk instead.

Directory: ``$JAXQUAD_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxquad/xla``, else
``~/.cache/jaxquad/xla``. Opt out with ``JAXQUAD_NO_CACHE=1``. jax writes only its own
``*-cache`` entries there; jaxquad never deletes anything in it (remove the folder to clear it).

Why the ISA cap: on x86 CPUs with AVX-512, jax 0.10.1's CPU backend stamps every executable
with LLVM tuning attributes (``+prefer-no-gather``, ``+prefer-no-scatter``) that its own
loader then mistakes for missing host features, so every cached entry is rejected on reload
(jax-ml/jax#38445; benchmarks/README.md, item 21). Compiling for at most AVX2
(``--xla_cpu_max_isa=AVX2``) leaves those attributes out and the entries load. The cap costs
~11 % of the rollout's throughput on the AVX-512 machine measured (item 23), which is why
the CLI turns the cache on only for short runs (``SHORT_RUN_VARIANT_STEPS``), never for long
sweeps or tuning.
"""

from __future__ import annotations

import os
import platform
import warnings

CACHE_DIR_ENV = "JAXQUAD_CACHE_DIR"
OPT_OUT_ENV = "JAXQUAD_NO_CACHE"
ISA_CAP_FLAG = "--xla_cpu_max_isa=AVX2"

# Below this much work (variants x steps; ~5 s at the 2-core machine's ~4e7 variant-steps/s)
# the ~2 s a cache hit saves outweighs what the ISA cap costs.
SHORT_RUN_VARIANT_STEPS = 2e8


def default_cache_dir() -> str:
    """The cache directory jaxquad uses (see the module docstring for the order)."""
    if os.environ.get(CACHE_DIR_ENV):
        return os.environ[CACHE_DIR_ENV]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "jaxquad", "xla")


def cache_opted_out() -> bool:
    """True when ``JAXQUAD_NO_CACHE`` is set to anything but empty, ``0`` or ``false``."""
    return os.environ.get(OPT_OUT_ENV, "").strip().lower() not in ("", "0", "false", "no")


def _needs_isa_cap() -> bool:
    machine = platform.machine().lower()
    return machine in ("x86_64", "amd64") and "xla_cpu_max_isa" not in os.environ.get(
        "XLA_FLAGS", ""
    )


def enable_compilation_cache(path: str | None = None) -> str | None:
    """Turn on JAX's persistent compilation cache for this process.

    Call it before the first jax computation (the ISA cap is an XLA flag, read once when the
    backend starts). Returns the cache directory, or None when the user opted out
    (``JAXQUAD_NO_CACHE=1``), the directory cannot be created, or the backend has already
    started without the cap (then a warning says why; caching there would only write entries
    that never load).
    """
    if cache_opted_out():
        return None
    import jax
    from jax._src import xla_bridge

    if _needs_isa_cap() and xla_bridge.backends_are_initialized():
        warnings.warn(
            "jaxquad: the compilation cache was not enabled: call enable_compilation_cache() "
            "before the first jax computation (jax-ml/jax#38445 needs an XLA flag set before "
            "the backend starts)",
            stacklevel=2,
        )
        return None
    path = path or default_cache_dir()
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    if not os.access(path, os.W_OK):
        return None
    if _needs_isa_cap():
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {ISA_CAP_FLAG}".strip()
    jax.config.update("jax_compilation_cache_dir", path)
    # the rollout compiles as several programs, most under jax's default 1 s threshold
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    return path


def cache_short_run(variant_steps: float) -> None:
    """Load and store compiled programs in the persistent cache when the run is short
    enough for compilation to dominate its wall time (:mod:`jaxquad._xla.cache`)."""
    if variant_steps <= SHORT_RUN_VARIANT_STEPS:
        enable_compilation_cache()
