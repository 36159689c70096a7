"""The wind study's configurations flown on every core: worker processes, each given whole
groups of configurations that compile to the same programs.

The study's cost is compilation (about 10 s a program on one core, against a few seconds of
flight for 2,400 plants), and jit caches a compiled rollout per process and per static
:class:`~jaxquad.sim.settings.Settings`: configurations whose resolved settings are equal (the
tuned gains and the preset's, the Crazyflie and the paper's vehicle with aerodynamics, which
differ only in traced parameter values) compile once when one process flies them one after
the other. :func:`groups` forms those groups; :func:`fly` runs them in a pool of processes
(spawned: a fresh jax each), largest first, so that one core compiles while another flies.
The persistent compilation cache, where the parent turned it on, is turned on in each
worker too (:func:`jaxquad._xla.cache.enable_compilation_cache`).

Every configuration is still an ordinary sweep into its own folder (:func:`run_sweep`, its own
lock), so what is on disk, and ``--resume``, are those of one process flying them in turn.
An interruption of the parent terminates the workers (their parts are atomic).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

import pandas as pd


def program_key(config, spec_path: str):
    """The static settings one configuration's rollout compiles with (its spec's settings
    with the optional parts its fixed parameters use turned on,
    :func:`jaxquad.sim.features.with_features`): configurations with equal keys share
    compiled programs."""
    from jaxquad.sim.features import with_features
    from jaxquad.spec.sweep import parse_spec

    spec = parse_spec(config.raw, spec_path)
    return with_features(spec.base, spec.settings)


def groups(configs: list, spec_path: str) -> list[list[int]]:
    """The positions of ``configs`` grouped by :func:`program_key`, largest group first
    (ties in the configurations' order)."""
    by_key: dict = {}
    for i, config in enumerate(configs):
        by_key.setdefault(program_key(config, spec_path), []).append(i)
    return sorted(by_key.values(), key=len, reverse=True)


def processes(n_groups: int) -> int:
    """Worker processes: one per core, at most one per group; 1 means fly in this process."""
    return max(1, min(os.cpu_count() or 1, n_groups))


def _start_worker(cache_dir: str | None) -> None:
    if cache_dir:
        from jaxquad._xla.cache import enable_compilation_cache

        enable_compilation_cache(cache_dir)


def _fly_group(run: Callable, configs: list, args: tuple) -> list[pd.DataFrame]:
    return [run(config, *args) for config in configs]


def _cache_dir() -> str | None:
    import jax

    return jax.config.jax_compilation_cache_dir or None


def fly(run: Callable, configs: list, spec_path: str, args: tuple, progress=print) -> list:
    """``run(config, *args)`` for every configuration, grouped (:func:`groups`) over
    :func:`processes` worker processes (in this process when that is 1); returns the
    results in the configurations' order. ``run`` and ``args`` must pickle."""
    parts = groups(configs, spec_path)
    n = processes(len(parts))
    if n == 1:
        return [run(config, *args) for config in configs]
    results: list = [None] * len(configs)
    pool = ProcessPoolExecutor(
        n,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_worker,
        initargs=(_cache_dir(),),
    )
    try:
        pending = {
            pool.submit(_fly_group, run, [configs[i] for i in part], args): part for part in parts
        }
        progress(
            f"wind study: {len(configs)} configurations in {len(parts)} groups of one "
            f"compiled program each, over {n} processes"
        )
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                part = pending.pop(future)
                for i, table in zip(part, future.result()):
                    results[i] = table
                progress("wind study: " + ", ".join(configs[i].name for i in part))
    finally:
        _stop(pool)
    return results


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end the workers (after an error or an interruption
    they may be mid-flight; a finished pool has nothing left to end)."""
    workers = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in workers:
        if process.is_alive():
            process.terminate()
    for process in workers:
        process.join(timeout=5)
