"""Run a sweep: fixed-size chunks, atomic parquet parts, manifest, resume, devices, hosts.

The output folder ``OUT`` (manifest, parts with their records, results.parquet, report) and
the rules by which jaxquad touches it are :mod:`jaxquad.store.parts`'s; the chunks, devices
and memory checks are the engine's (:mod:`jaxquad.sweep`); the report is
:mod:`jaxquad.reports.sweep`'s.

A killed run loses at most the chunk in flight: ``resume=True`` skips every chunk whose part
verifies. Hosts: under ``jax.distributed`` each process takes chunks ``i`` with
``i % process_count == process_index`` and writes its own parts; process 0 merges. On a Dask
cluster (``executor="dask"``, :mod:`jaxquad.runs.executor`) each chunk is a task and this
process writes every part as it arrives; the parts, and so the resume, are the same.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from jaxquad import interrupt
from jaxquad.errors import ConfigError
from jaxquad.runs.executor import LOCAL, Executor, executor_options, session
from jaxquad.runs.folders import default_folder
from jaxquad.spec.sampling import check_variant_table, variant_table
from jaxquad.spec.sweep import SweepSpec
from jaxquad.store.manifest import PYTHON, Naming
from jaxquad.store.parts import RESULTS, Store, part_name
from jaxquad.store.provenance import provenance
from jaxquad.sweep.chunks import chunk_plan, run_chunk
from jaxquad.sweep.devices import barrier, batch_sharding
from jaxquad.sweep.memory import check_fits, peak_rss_mb
from jaxquad.sweep.progress import Progress


def default_out(spec: SweepSpec) -> str:
    """``runs/sweeps/<spec name>`` (:mod:`jaxquad.runs.folders`: never a committed folder)."""
    return default_folder("sweeps", spec.name)


def run_sweep(
    spec: SweepSpec,
    out: str | None = None,
    resume: bool = False,
    force: bool = False,
    devices: int | None = 1,
    progress: bool = True,
    report: bool = True,
    stop_after: int | None = None,
    allow_large: bool = False,
    csv: bool = False,
    naming: Naming = PYTHON,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    redraw: bool = False,
) -> pd.DataFrame | None:
    """Run (or resume) a sweep and return its results table.

    Args:
        spec: a validated spec (:func:`jaxquad.spec.sweep.load_spec`).
        out: output folder (default ``runs/sweeps/<name>``); see :mod:`jaxquad.store.parts`
            for what jaxquad writes there and what it will never touch.
        resume: continue from the verified parts (a part that fails is run again); of a
            finished folder, rewrite nothing unless ``redraw``. force: start over in an OUT
            holding another run (only files jaxquad wrote are removed).
        devices: local devices to shard each chunk over (None: all; a Dask worker uses
            one). The chunks do not depend on it: a resume may use another count.
        progress: draw the progress line on stderr. report: write summary.md and figures.
        stop_after: stop after this many chunks (tests of resume); returns None then.
        allow_large: run a study whose tables would take more than half of this machine's
            memory (:func:`check_fits`; refused otherwise, before anything runs).
        csv: also write the table as ``OUT/results.csv`` (for tools without parquet).
        naming: how errors name the folder and flags (the CLI passes its flags).
        executor: ``"local"`` (in this process) or ``"dask"`` (each chunk a task on a Dask
            cluster, this process writing the parts; :mod:`jaxquad.runs.dask_executor`).
        workers: under ``"dask"``, start a local cluster of this many worker processes (the
            default when neither scheduler nor client is given: one per core).
        scheduler: under ``"dask"``, the address of a running scheduler (``HOST:8786``).
        client: under ``"dask"``, an open ``dask.distributed.Client`` (left open).
        redraw: with ``resume`` of a finished folder, merge and draw the report again.

    Returns:
        The merged table (one row per variant; varied values under their dotted names,
        indices as ``z.ISE``, ..., ``peak_rpm``, ``diverged``, ``t_diverged``, ``variant``,
        ``seed``), or None on the processes other than 0 under ``jax.distributed``.

    Raises:
        ConfigError: bad input, or an OUT that cannot be used safely (before any simulation).
    """
    options = executor_options(executor, workers, scheduler, client, naming)
    check_fits(spec, allow_large)
    spec.check_inert()
    run, ndev = _plan(spec, out or default_out(spec), devices, naming)
    outputs = (_report_files(spec) if report else []) + (["results.csv"] if csv else [])
    return _execute(
        run, ndev, options, outputs, resume, force, progress, stop_after, report, csv, redraw
    )


def _execute(
    run: _Run,
    ndev: int,
    options: Executor,
    outputs: list[str],
    resume: bool,
    force: bool,
    progress: bool,
    stop_after: int | None,
    report: bool,
    csv: bool,
    redraw: bool = False,
) -> pd.DataFrame | None:
    """:func:`run_sweep` once its inputs are checked: OUT prepared under the lock, this
    process's share written (here, or on the Dask cluster opened meanwhile), the parts merged
    and the report drawn on process 0; the lock released however it ends."""
    import jax

    rank, size = jax.process_index(), jax.process_count()
    if options.dask and size > 1:
        raise ConfigError("executor", "dask runs in one client process, not under jax.distributed")
    try:
        finished = False
        if rank == 0:  # the coordinator's lock covers every process's share
            finished = run.store.prepare(resume, force, outputs) and RESULTS in run.store.files
        if finished and size == 1 and not redraw and _complete(run):
            return _committed_table(run)
        barrier("jaxquad-prepared")
        computed_by: dict[int, str] = {}  # part -> the Dask worker that returned it
        with session(options) as options:  # the cluster starts once OUT is checked
            share = _run_share(run, rank, size, resume, progress, stop_after, options, computed_by)
        if options.dask:  # one device each; the cluster's size at the end misses restarts
            ndev = len(set(computed_by.values()))
        if share is None:
            return None
        rss_chunks = peak_rss_mb()
        barrier("jaxquad-parts-written")
        if rank != 0:
            return None
        return _merge_and_report(run, share, ndev, size, rss_chunks, report, csv, options.dask)
    finally:
        run.store.lock.release()


def _merge_and_report(
    run: _Run,
    share: tuple[float, int],
    ndev: int,
    processes: int,
    rss_chunks: float,
    report: bool,
    csv: bool,
    dask: bool = False,
) -> pd.DataFrame:
    """Process 0, after every share is written: the parts of other processes (or changed
    meanwhile) written, the merge into ``results.parquet`` (and ``results.csv``), the report
    drawn in a staging folder (each file recorded before it appears), the manifest finished;
    returns the merged table. ``ndev``: devices per process (``dask``: the Dask workers that
    returned parts), ``processes``: how many."""
    elapsed, simulated = share
    for i in range(len(run.plan)):  # parts of other processes, or changed meanwhile
        if _needs_run(run.store, i, resume=True):
            run.write_part(i)
            simulated += len(run.plan[i])
    # what other processes simulated is not known here: only a lone process says "nothing"
    ran = simulated > 0 or processes > 1
    results, _ = run.store.merge(provenance(run.spec))
    if csv:
        run.store.commit("results.csv", lambda tmp: results.to_csv(tmp, index=False))
    if report:
        with run.store.staged() as stage:
            _write_report(run, results, stage, elapsed, ndev * processes, rss_chunks, ran, dask)
    run.store.finish()
    # what this invocation flew, for messages that must not count reused parts as work
    results.attrs["simulated_variants"] = simulated if processes == 1 else None
    if not ran:
        print(
            "jaxquad: nothing simulated: every part of this run was already written and "
            "verifies; the table was merged again and the report redrawn",
            file=sys.stderr,
        )
    return results


def _complete(run: _Run) -> bool:
    """Every part of a finished folder verifies against its record (nothing to fly)."""
    return not any(_needs_run(run.store, i, resume=True) for i in range(len(run.plan)))


def _committed_table(run: _Run) -> pd.DataFrame:
    """A resume of a finished folder whose files all verify: its table as written, and
    nothing in the folder rewritten (``--redraw`` draws the report again)."""
    table = pd.read_parquet(run.store.path(RESULTS))
    table.attrs["simulated_variants"] = 0
    table.attrs["rewritten"] = False
    print(
        "jaxquad: nothing simulated and nothing rewritten: the folder is complete and every "
        "file verifies (--redraw merges the table and draws the report again)",
        file=sys.stderr,
    )
    return table


def _report_files(spec: SweepSpec) -> list[str]:
    """The report's file names in OUT (:func:`jaxquad.reports.sweep.report_files`)."""
    from jaxquad.reports.sweep import report_files

    return report_files(spec)


def _write_report(
    run: _Run,
    results: pd.DataFrame,
    folder: str,
    elapsed: float,
    devices: int,
    rss_chunks_mb: float,
    simulated: bool,
    dask: bool = False,
) -> None:
    """summary.md and the figures of the merged table, into ``folder`` (``simulated``: whether
    this invocation ran any chunk; ``dask``: ``devices`` counts the workers that returned
    parts)."""
    from jaxquad.reports.sweep import write_report

    write_report(
        run.spec,
        results,
        folder,
        elapsed=elapsed,
        chunk=run.chunk,
        devices=devices,
        rss_chunks_mb=rss_chunks_mb,
        simulated=simulated,
        dask=dask,
    )


@dataclass(frozen=True)
class _Run:
    """One sweep's work: the variant table, its chunk plan (row positions per part), the
    chunk size every compiled call is padded to, the batch sharding, and the output store."""

    spec: SweepSpec
    table: pd.DataFrame
    plan: list[np.ndarray]
    chunk: int
    sharding: Any
    store: Store

    def write_part(self, i: int) -> None:
        """Simulate part ``i`` of the plan and write it (atomically, with its record)."""
        rows = self.table.iloc[self.plan[i]]
        self.store.write_part(i, run_chunk(self.spec, rows, self.chunk, self.sharding))


def _plan(spec: SweepSpec, out: str, devices: int | None, naming: Naming) -> tuple[_Run, int]:
    """The variant table (validated), its chunk plan, the sharding over ``devices`` and the
    store of OUT with the run's manifest identity; returns (the run, the device count)."""
    table = variant_table(spec)
    check_variant_table(spec, table)
    sharding, ndev = batch_sharding(devices)
    chunk = min(spec.chunk, len(table))
    plan = chunk_plan(spec, table, chunk)
    variants = [table["variant"].to_numpy()[idx] for idx in plan]
    identity = {
        "spec": spec.name,
        "spec_sha256": spec.digest(),
        "variants": len(table),
        "chunk": chunk,
        "chunks": len(plan),
        "seed": spec.seed,
        "spec_path": spec.path,
    }
    store = Store(out, identity, variants, naming)
    return _Run(spec, table, plan, chunk, sharding, store), ndev


def _run_share(
    run: _Run,
    rank: int,
    size: int,
    resume: bool,
    progress: bool,
    stop_after: int | None,
    options: Executor = LOCAL,
    computed_by: dict[int, str] | None = None,
) -> tuple[float, int] | None:
    """Write this process's parts (``i % size == rank``) that need it, here or (``options``)
    as tasks on a Dask cluster (``computed_by`` filled with part -> worker address); returns
    the wall time [s] they took and the variants they hold, or None when ``stop_after`` parts
    were written first. An interruption shows the progress line once more: the parts written."""
    plan = run.plan
    mine = [i for i in range(len(plan)) if i % size == rank]
    todo = [i for i in mine if _needs_run(run.store, i, resume)]
    t0 = time.time()
    if options.dask:  # the bar counts parts there: a task's result is one whole part
        bar = Progress(len(plan), done=len(plan) - len(todo), enabled=progress, unit="parts")
    else:
        total = len(run.table)
        bar = Progress(
            total,
            done=total - sum(len(plan[i]) for i in todo) if size == 1 else 0,
            enabled=progress,
        )
    try:
        if options.dask:
            from jaxquad.runs.dask_executor import write_parts

            finished = write_parts(run, todo, options.client, bar, stop_after, computed_by)
        else:
            finished = _write_parts_here(run, todo, bar, stop_after)
    except KeyboardInterrupt:
        bar.show()
        raise
    if not finished:
        return None
    return time.time() - t0, sum(len(plan[i]) for i in todo)


def _write_parts_here(run: _Run, todo: list[int], bar: Progress, stop_after: int | None) -> bool:
    """Compute and write the parts ``todo`` in this process, in order; False when
    ``stop_after`` parts were written first."""
    for n_done, i in enumerate(todo):
        if stop_after is not None and n_done >= stop_after:
            return False
        interrupt.check()
        run.write_part(i)
        bar.advance(len(run.plan[i]))
    return True


def _needs_run(store: Store, i: int, resume: bool) -> bool:
    """Whether part i must be (re)computed: always on a fresh start; on resume, unless it
    verifies (a part that exists and fails is reported)."""
    if not resume:
        return True
    why = store.verify_part(i)
    if why and why != "missing":
        print(
            f"jaxquad: {part_name(i)} fails verification ({why}); running it again", file=sys.stderr
        )
    return why is not None


def sweep(path: str, **kwargs) -> pd.DataFrame:
    """Load the spec at ``path`` and :func:`run_sweep` it (keyword arguments as there)."""
    from jaxquad.spec.sweep import load_spec

    return run_sweep(load_spec(path), **kwargs)


__all__ = ["run_sweep", "sweep", "default_out"]
