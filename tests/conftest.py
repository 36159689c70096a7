"""Strict numerics for every test: float64 on, strict dtype and rank promotion, and four
forced CPU devices (for sharding tests).

No persistent compilation cache: on jax 0.10.1's CPU backend every cached executable is
rejected on reload (benchmarks/README.md, item 21), so it only costs the writes. The
in-memory caches are cleared after a test when the process has grown past
``_CLEAR_ABOVE_MB``: kept, every compiled program of the suite adds up to several GB, and
clearing after every test would recompile what later tests share (benchmarks/README.md,
item 22).
"""

import ctypes
import gc
import os

# Must be set before jax is imported anywhere.
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=4")
# The CLI run in-process must not turn on the persistent cache (nor its ISA cap) for the
# whole test process; tests/test_compile_cache.py runs it in its own processes.
os.environ["JAXQUAD_NO_CACHE"] = "1"

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
# strict numerics, as diffrax's suite runs: no implicit dtype promotion between arrays, no
# implicit rank broadcasting (a silent float64 upcast or a (N,) + (N, 1) is a bug here)
jax.config.update("jax_numpy_dtype_promotion", "strict")
jax.config.update("jax_numpy_rank_promotion", "raise")


_CLEAR_ABOVE_MB = 1000


def _resident_mb() -> float:
    """Current resident memory of this process [MB] (Linux /proc; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return 0.0


def _malloc_trim() -> None:
    """Hand the heap's free pages back to the OS (glibc only): XLA frees a cleared program's
    memory into malloc's arenas, which otherwise keep it resident."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


#: Within one test file (whose tests share shapes and compiled programs) the caches are kept
#: up to this much; past it they are cleared anyway.
_CLEAR_WITHIN_FILE_MB = 2500


def pytest_runtest_teardown(item, nextitem):
    """Clear the compiled programs past ``_CLEAR_ABOVE_MB`` when the next test is in another
    file (or none follows), and past ``_CLEAR_WITHIN_FILE_MB`` in any case: the tests of a file
    reuse each other's programs (the tuning tests their objective's), other files seldom."""
    rss = _resident_mb()
    same_file = nextitem is not None and nextitem.path == item.path
    if rss > (_CLEAR_WITHIN_FILE_MB if same_file else _CLEAR_ABOVE_MB):
        jax.clear_caches()
        gc.collect()
        _malloc_trim()
