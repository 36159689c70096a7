"""Compile one program while other work runs beside it.

XLA compiles without holding Python's GIL, and tracing a program is Python. So while the
first gradient program of a tuning compiles (6-13 s on 2 cores), another thread can trace
and compile the true-law programs the same iteration needs next (the training score, the
validation batch), which would otherwise follow it one after another
(benchmarks/gradient_compile.py).
"""

from __future__ import annotations

import threading

from jaxquad._xla.precision import float64


def compile_beside(jitted, args: tuple, beside: list, x64: bool = False) -> None:
    """Trace and lower ``jitted`` (a ``jax.jit`` function, or :func:`jaxquad._xla.compiler.jit`'s)
    for ``args`` here, then compile it while another thread runs each callable of
    ``beside`` (in float64 when ``x64``: jax's precision setting is per thread). The
    compiled program lands in ``jitted``'s own cache, so the next call with arguments like
    ``args`` runs it at once.

    A callable of ``beside`` that raises is left to the call that needs its program, which
    raises the same error there; the compilation's own error is raised here."""

    def run():
        with float64(x64):
            for work in beside:
                try:
                    work()
                except Exception:  # raised again by the call that needs it (docstring)
                    pass

    lowered = jitted.lower(*args)
    thread = threading.Thread(target=run, name="jaxquad-compile-beside", daemon=True)
    thread.start()
    try:
        lowered.compile()
    finally:
        thread.join()
