"""Run a sweep: fixed-size chunks, atomic parquet parts, manifest, resume, devices, hosts.

The output folder ``OUT`` (manifest, parts with their records, results.parquet, report) and
the rules by which jaxquad touches it are :mod:`jaxquad.store.parts`'s.

Every chunk has the same size (the last is padded by repeating its final variant, and the
padding dropped), so one compiled function serves the whole sweep and peak memory depends on
the chunk size, never on the number of variants. A killed run loses at most the chunk in
flight: ``resume=True`` skips every chunk whose part verifies. A variant's measurement-noise key
depends only on the seed and its global index, so results do not depend on chunking.

Devices: the batch axis of each chunk is sharded over ``devices`` local devices on a one-axis
mesh. Hosts: under ``jax.distributed`` each process takes chunks ``i`` with
``i % process_count == process_index`` and writes its own parts; process 0 merges.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from jaxquad import interrupt
from jaxquad.errors import ConfigError
from jaxquad.physics.params import get, with_values
from jaxquad.sim import failure
from jaxquad.sim.batch import padded_rows, simulate_batch
from jaxquad.sim.failure import REASONS
from jaxquad.spec.sampling import check_variant_table, variant_table
from jaxquad.spec.sweep import SweepSpec
from jaxquad.spec.values import public_key
from jaxquad.store.manifest import PYTHON, Naming
from jaxquad.store.parts import Store, part_name
from jaxquad.store.provenance import provenance

#: Short labels of the failure codes for the table's ``reason`` column.
REASON_LABELS = {int(r): r.label for r in failure.Reason}


def default_out(spec: SweepSpec) -> str:
    """``reports/sweeps/<spec name>``."""
    return os.path.join("reports", "sweeps", spec.name)


def batch_sharding(devices: int | None):
    """NamedSharding of the batch axis over the first ``devices`` local devices (None: 1)."""
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    local = jax.local_devices()
    n = len(local) if devices is None else devices
    if n < 1 or n > len(local):
        raise ConfigError(
            "--devices", f"value {n} is out of range; allowed: 1..{len(local)} (local devices)"
        )
    if n == 1:
        return None, 1
    mesh = Mesh(np.array(local[:n]), ("batch",), axis_types=(jax.sharding.AxisType.Auto,))
    return NamedSharding(mesh, PartitionSpec("batch")), n


class Progress:
    """Variants done, variants per second and ETA on stderr (one line, redrawn)."""

    def __init__(self, total: int, done: int = 0, enabled: bool = True):
        self.total, self.done, self.enabled = total, done, enabled
        self.start, self.start_done, self.last = time.time(), done, 0.0
        self.tty = sys.stderr.isatty()

    def advance(self, n: int) -> None:
        """Count ``n`` more variants done; redraw the line on a tty, elsewhere print it at most
        every 5 s and at the end."""
        self.done += n
        now = time.time()
        if not self.enabled or (not self.tty and now - self.last < 5 and self.done < self.total):
            return
        self.show()

    def show(self) -> None:
        """Draw the line now (the variants whose parts are written)."""
        if not self.enabled:
            return
        now = self.last = time.time()
        rate = (self.done - self.start_done) / max(now - self.start, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        bar = "#" * int(30 * self.done / self.total)
        line = (
            f"[{bar:<30}] {self.done}/{self.total} variants  {rate:,.0f} variants/s  "
            f"ETA {eta:,.0f} s"
        )
        print(
            ("\r" if self.tty else "") + line,
            end="" if self.tty else "\n",
            file=sys.stderr,
            flush=True,
        )
        if self.tty and self.done >= self.total:
            print(file=sys.stderr)


def chunk_plan(spec: SweepSpec, table: pd.DataFrame, chunk: int) -> list[np.ndarray]:
    """Row positions of every chunk. Chunks never mix values of a static axis
    (``settings.dt_ctrl``): variants are grouped by them first, in order of appearance."""
    static = spec.varied_static
    groups = (
        [np.arange(len(table))]
        if not static
        else [idx for _, idx in table.groupby(static, sort=False).indices.items()]
    )
    plan = []
    for idx in groups:
        plan += [idx[i : i + chunk] for i in range(0, len(idx), chunk)]
    return plan


#: The leaf a chunk is batched over when only static axes (controller, sample time) vary:
#: held at its base value, so every row flies the base vehicle.
BATCHED_LEAF = "plant.m"


def run_chunk(spec: SweepSpec, rows: pd.DataFrame, chunk: int, sharding=None) -> pd.DataFrame:
    """Simulate one chunk of variant rows (padded to ``chunk``) and return its result rows."""
    n = len(rows)
    pad = padded_rows(n, chunk)
    overrides = {k: rows[k].to_numpy(float)[pad] for k in spec.varied_leaves}
    if not overrides:  # only static axes vary: every row flies the base vehicle, batched
        overrides = {BATCHED_LEAF: np.full(len(pad), float(get(spec.base, BATCHED_LEAF)))}
    settings = spec.settings_for({k: rows[k].iloc[0] for k in spec.varied_static})
    variant = rows["variant"].to_numpy()[pad]
    result = simulate_batch(
        overrides, spec.base, settings, seed=spec.seed, variant_index=variant, sharding=sharding
    )
    cols = result.columns()
    if settings.stability:
        from jaxquad.stability.a_priori import a_priori_range

        full = with_values(spec.base, {k: np.asarray(v) for k, v in overrides.items()})
        cols.update(result.stability_columns(full.gains, settings.stability_q))
        # a-priori bounds need bounds on the references' derivatives: derived for attitude,
        # hover and step (not for the command filter of position references, nor for the
        # literal helix modes, which leave the box at once)
        derived = settings.reference in ("attitude", "hover", "step")
        for ch, cond in (
            a_priori_range(
                full, settings.controller, settings.reference, spec.box, q=settings.stability_q
            )
            if derived
            else {}
        ).items():
            cols[f"{ch}.apriori.cond_holds"] = cond.pop("holds")
            cols.update({f"{ch}.apriori.{k}": v for k, v in cond.items()})
    cols = {k: np.broadcast_to(v, (chunk,))[:n] for k, v in cols.items()}
    cols["reason"] = np.array(
        [failure.label(c, m) for c, m in zip(cols["reason"], cols.pop("nonfinite"))]
    )
    out = rows.rename(columns={k: public_key(k) for k in spec.varied}).reset_index(drop=True)
    out["seed"] = spec.seed
    return pd.concat([out, pd.DataFrame(cols)], axis=1)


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
) -> pd.DataFrame | None:
    """Run (or resume) a sweep and return its results table.

    Args:
        spec: a validated spec (:func:`jaxquad.spec.sweep.load_spec`).
        out: output folder (default ``reports/sweeps/<name>``); see :mod:`jaxquad.store.parts`
            for what jaxquad writes there and what it will never touch.
        resume: continue from the parts already written (verified; a part that fails
            verification is run again). force: start over in an OUT holding another run
            (only files jaxquad wrote are removed).
        devices: local devices to shard each chunk over (None: all). The chunks do not
            depend on it, so a run may be resumed with another device count.
        progress: draw the progress line on stderr. report: write summary.md and figures.
        stop_after: stop after this many chunks (tests of resume); returns None then.
        allow_large: run a study whose tables would take more than half of this machine's
            memory (:func:`check_fits`; refused otherwise, before anything runs).
        csv: also write the table as ``OUT/results.csv`` (for tools without parquet).
        naming: how errors name the folder and flags (the CLI passes its flags).

    Returns:
        The merged table (one row per variant; varied values under their dotted names,
        indices as ``z.ISE``, ..., ``peak_rpm``, ``diverged``, ``t_diverged``, ``variant``,
        ``seed``), or None on the processes other than 0 under ``jax.distributed``.

    Raises:
        ConfigError: bad input, or an OUT that cannot be used safely (before any simulation).
    """
    import jax

    check_fits(spec, allow_large)
    spec.check_inert()
    run, ndev = _plan(spec, out or default_out(spec), devices, naming)
    outputs = (_report_files(spec) if report else []) + (["results.csv"] if csv else [])
    rank, size = jax.process_index(), jax.process_count()
    try:
        if rank == 0:  # the coordinator's lock covers every process's share
            run.store.prepare(resume, force, outputs)
        _barrier("jaxquad-prepared")
        share = _run_share(run, rank, size, resume, progress, stop_after)
        if share is None:
            return None
        elapsed, simulated = share
        rss_chunks = _peak_rss_mb()
        _barrier("jaxquad-parts-written")
        if rank != 0:
            return None
        for i in range(len(run.plan)):  # parts of other processes, or changed meanwhile
            if _needs_run(run.store, i, resume=True):
                run.write_part(i)
        results, _ = run.store.merge(provenance(spec))
        if csv:
            run.store.commit("results.csv", lambda tmp: results.to_csv(tmp, index=False))
        if report:  # drawn in a staging folder, each file recorded before it appears
            with run.store.staged() as stage:
                _write_report(run, results, stage, elapsed, ndev * size, rss_chunks)
        run.store.finish()
        if not simulated:
            print(
                "jaxquad: nothing simulated: every part of this run was already written and "
                "verifies; the table was merged again and the report redrawn",
                file=sys.stderr,
            )
        return results
    finally:
        run.store.lock.release()


#: Bytes per variant and column of the tables a sweep holds at once (the variant table, the
#: merged results and pandas' copy while merging): float64 columns, three copies.
_BYTES_PER_CELL = 8 * 3
#: Result columns of a variant besides the varied ones (indices, status, final errors, ...).
_RESULT_COLUMNS = 120


def study_memory(spec: SweepSpec) -> int:
    """Estimated peak bytes of the study's tables (they grow with N; the chunks do not)."""
    columns = len(spec.varied) + _RESULT_COLUMNS
    return spec.n_variants * columns * _BYTES_PER_CELL


def check_fits(spec: SweepSpec, allow_large: bool = False) -> None:
    """Refuse a study whose tables would not fit in half of this machine's memory, before
    anything runs (``allow_large`` overrides it)."""
    need = study_memory(spec)
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    if need > total / 2 and not allow_large:
        raise ConfigError(
            "study",
            f"{spec.n_variants:_} variants need ~{need / 2**30:.1f} GiB for their tables, more "
            f"than half of this machine's {total / 2**30:.0f} GiB; allowed: fewer variants, "
            "or --allow-large",
        )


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
) -> None:
    """summary.md and the figures of the merged table, into ``folder``."""
    from jaxquad.reports.sweep import write_report

    write_report(
        run.spec,
        results,
        folder,
        elapsed=elapsed,
        chunk=run.chunk,
        devices=devices,
        rss_chunks_mb=rss_chunks_mb,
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
    run: _Run, rank: int, size: int, resume: bool, progress: bool, stop_after: int | None
) -> tuple[float, int] | None:
    """Write this process's parts (``i % size == rank``) that need it; returns the wall time
    [s] they took and the variants they hold, or None when ``stop_after`` parts were written
    first. An interruption shows the progress line once more: the parts written."""
    plan = run.plan
    mine = [i for i in range(len(plan)) if i % size == rank]
    todo = [i for i in mine if _needs_run(run.store, i, resume)]
    total = len(run.table)
    bar = Progress(
        total,
        done=total - sum(len(plan[i]) for i in todo) if size == 1 else 0,
        enabled=progress,
    )
    t0 = time.time()
    try:
        for n_done, i in enumerate(todo):
            if stop_after is not None and n_done >= stop_after:
                return None
            interrupt.check()
            run.write_part(i)
            bar.advance(len(plan[i]))
    except KeyboardInterrupt:
        bar.show()
        raise
    return time.time() - t0, sum(len(plan[i]) for i in todo)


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


def _peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MB]."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _barrier(name: str) -> None:
    """Wait for every process under ``jax.distributed`` (a no-op in a single process)."""
    import jax

    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


def sweep(path: str, **kwargs) -> pd.DataFrame:
    """Load the spec at ``path`` and :func:`run_sweep` it (keyword arguments as there)."""
    from jaxquad.spec.sweep import load_spec

    return run_sweep(load_spec(path), **kwargs)


__all__ = ["run_sweep", "sweep", "run_chunk", "default_out", "REASONS"]
