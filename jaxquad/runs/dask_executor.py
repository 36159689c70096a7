"""A sweep's chunks as tasks on a Dask cluster (``executor="dask"``; imported only then).

Each part of the plan that needs computing is one task: the worker simulates the chunk's
rows (:func:`compute_chunk`: :func:`jaxquad.sweep.chunks.run_chunk` on one device) and
returns the part's table with its own address; the client writes each part through the
sweep's store as results arrive (:func:`write_parts`), under the one lock it holds, and
records which worker returned it. The summary's device count is the number of distinct
workers that returned parts: a worker that left or restarted mid-run (a new address) still
counts, which the cluster's size at the end would miss. So only the client needs OUT (no
shared file system), the records and verification are the in-process runner's, and a worker
killed mid-chunk leaves no file behind: the scheduler runs its task again on another worker
(up to ``distributed.scheduler.allowed-failures`` worker deaths per task, default 3).

The chunk plan, the rows and the seeds are the client's, so the table is the one-process
run's, whichever worker computes which part and however often.
"""

from __future__ import annotations

import contextlib
import os
import sys
import uuid

import pandas as pd
from distributed import Client, LocalCluster, as_completed

from jaxquad import interrupt
from jaxquad.spec.sweep import SweepSpec


def compute_chunk(spec: SweepSpec, rows: pd.DataFrame, chunk: int) -> pd.DataFrame:
    """The task: one chunk of variant rows (padded to ``chunk`` variants) simulated on this
    worker's first device; returns the part's result rows (one per row of ``rows``)."""
    from jaxquad.sweep.chunks import run_chunk
    from jaxquad.sweep.devices import batch_sharding

    sharding, _ = batch_sharding(1)
    return run_chunk(spec, rows, chunk, sharding)


def _part_task(spec: SweepSpec, rows: pd.DataFrame, chunk: int) -> tuple[pd.DataFrame, str]:
    """The task submitted per part: :func:`compute_chunk`'s table and the address of the
    worker that computed it (a worker restarted under a nanny comes back at a new one)."""
    from distributed import get_worker

    return compute_chunk(spec, rows, chunk), get_worker().address


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None):
    """A Client for one run or study: connected to the scheduler at ``scheduler``, or to a
    local cluster of ``workers`` processes (default one per core; one thread each: a chunk's
    compiled call keeps its core busy), started now and closed on exit. Prints the dashboard
    address on stderr."""
    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            client = stack.enter_context(Client(scheduler))
            where = f"the scheduler at {scheduler}"
        else:
            n = workers or os.cpu_count() or 1
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",  # a free port: another cluster may hold 8787
                    env=_worker_env(),
                )
            )
            client = stack.enter_context(Client(cluster))
            where = f"a local cluster of {n} worker processes"
        print(f"jaxquad: Dask: {where}; {dashboard(client)}", file=sys.stderr, flush=True)
        yield client


def _worker_env() -> dict:
    """This process's persistent compilation cache (:mod:`jaxquad._xla.cache`), for a local
    cluster's workers: each compiles the sweep's shape once, and a later run loads it. (The
    XLA flags, the cache's ISA cap among them, the workers inherit with the environment.)"""
    import jax

    path = jax.config.jax_compilation_cache_dir
    if not path:
        return {}
    return {"JAX_COMPILATION_CACHE_DIR": path, "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0"}


def dashboard(client: Client) -> str:
    """Where the cluster's dashboard is, in words (its pages need bokeh on the scheduler)."""
    import importlib.util

    if "dashboard" not in client.scheduler_info().get("services", {}):
        return "no dashboard"
    note = "" if importlib.util.find_spec("bokeh") else " (its pages need bokeh: pip install bokeh)"
    return f"dashboard at {client.dashboard_link}{note}"


def write_parts(
    run,
    todo: list[int],
    client: Client,
    bar,
    stop_after: int | None,
    computed_by: dict[int, str] | None = None,
) -> bool:
    """Compute the parts ``todo`` of ``run`` (:class:`jaxquad.runs.sweep._Run`) as tasks and
    write each through ``run.store`` as it arrives, advancing ``bar`` by one part each; for
    each part written, ``computed_by[part] = address`` of the worker whose result it is.

    Returns:
        True when every part is written; False when ``stop_after`` parts were written first
        (the tasks still running are cancelled).

    Raises:
        the task's error (or ``KilledWorker`` when its workers died too often), with a note:
        the parts already written are kept and a resume continues from them.
    """
    token = uuid.uuid4().hex[:8]  # a study's sweeps may share a client: keys never collide
    futures = {
        client.submit(
            _part_task,
            run.spec,
            run.table.iloc[run.plan[i]],
            run.chunk,
            key=f"jaxquad-{run.spec.name}-part-{i:05d}-{token}",
            pure=False,
        ): i
        for i in todo
    }
    written = 0
    try:
        for future in as_completed(futures):
            interrupt.check()
            i = futures[future]
            try:
                part, worker = future.result()
            except Exception as exc:
                exc.add_note(
                    f"jaxquad: part {i} failed on the Dask cluster; the {written} parts "
                    f"written meanwhile are kept in {run.store.parts}, and a resume runs "
                    f"only the others ({run.store.naming.resume})"
                )
                raise
            run.store.write_part(i, part)
            if computed_by is not None:
                computed_by[i] = worker
            future.release()
            written += 1
            bar.advance(1)
            if stop_after is not None and written >= stop_after and written < len(todo):
                return False
        return True
    finally:
        client.cancel([f for f in futures if not f.done()])


__all__ = ["compute_chunk", "open_client", "write_parts", "dashboard"]
