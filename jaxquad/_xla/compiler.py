"""``jax.jit`` with the XLA options the rollout wants on the CPU.

The scan carries ~60 arrays (one per scalar leaf). XLA updates a carried array in place
only if copy insertion can prove that nothing reads the old value after the new one is
written; its default analysis could not for 28 of them (the state, the rotor speeds and the
chattering accumulators are read by several fusions of the step), so every step began by
copying them: 8 % of the step's kernel time in the profile, 28 of its ~300 kernels. With
region analysis (``xla_cpu_copy_insertion_use_region_analysis``) no carried array is copied
and the standard workload runs ~10 % faster (3.0-3.3e7 -> 3.5-3.6e7 variant-steps/s,
three interleaved runs each, N = 1e4, 2 cores; benchmarks/README.md). The option changes
only where XLA inserts copies, never the arithmetic: the suite, which checks the rollout
against independent numpy/numba/scipy integrators, runs with it.

The options go to compilations for the CPU only; on an accelerator the plain ``jax.jit`` is
used (the CPU option is not known to help or to be accepted there).
"""

from __future__ import annotations

import functools

import jax

#: XLA options passed to every CPU compilation of :func:`jit`.
CPU_COMPILER_OPTIONS = {"xla_cpu_copy_insertion_use_region_analysis": True}


def jit(fun, **jit_kwargs):
    """``jax.jit(fun, **jit_kwargs)``, compiled with :data:`CPU_COMPILER_OPTIONS` when the
    default backend is the CPU and the call is a top-level one. Called like the jitted
    function; has its ``lower``.

    jax accepts ``compiler_options`` on top-level jits only: called with traced arguments
    (inside another jit, a scan, grad or vjp) this falls back to the plain ``jax.jit``, whose
    computation then becomes part of the caller's compilation anyway.
    """
    on_cpu = jax.jit(fun, compiler_options=CPU_COMPILER_OPTIONS, **jit_kwargs)
    elsewhere = jax.jit(fun, **jit_kwargs)

    def pick(args, kwargs):
        traced = any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves((args, kwargs)))
        return on_cpu if jax.default_backend() == "cpu" and not traced else elsewhere

    @functools.wraps(fun)
    def call(*args, **kwargs):
        return pick(args, kwargs)(*args, **kwargs)

    call.lower = lambda *args, **kwargs: pick(args, kwargs).lower(*args, **kwargs)
    return call
