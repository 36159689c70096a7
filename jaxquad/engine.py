"""Run a sweep: fixed-size chunks, atomic parquet parts, manifest, resume, devices, hosts.

Layout of an output folder ``OUT``::

    OUT/manifest.json              spec name and sha256, variant and chunk counts
    OUT/parts/part-00000.parquet   one per chunk, written to a temporary name then renamed
    OUT/results.parquet            the merged table, one row per variant
    OUT/summary.md, OUT/*.png      the report (jaxquad.sweep_report)

Every chunk has the same size (the last is padded by repeating its final variant, and the
padding dropped), so one compiled function serves the whole sweep and peak memory depends on
the chunk size, never on the number of variants. A killed run loses at most the chunk in
flight: ``resume=True`` skips every chunk whose part exists. A variant's measurement-noise key
depends only on the seed and its global index, so results do not depend on chunking.

Devices: the batch axis of each chunk is sharded over ``devices`` local devices on a one-axis
mesh. Hosts: under ``jax.distributed`` each process takes chunks ``i`` with
``i % process_count == process_index`` and writes its own parts; process 0 merges.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time

import numpy as np
import pandas as pd

from .errors import ConfigError
from .params import validate, with_values
from . import failure
from .closed_loop import REASONS, padded_rows, simulate_batch
from .sampling import variant_table
from .spec import SweepSpec, public_key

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
        raise ConfigError("--devices", f"value {n} is out of range; allowed: 1..{len(local)} "
                                       "(local devices)")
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
        self.done += n
        now = time.time()
        if not self.enabled or (not self.tty and now - self.last < 5 and self.done < self.total):
            return
        self.last = now
        rate = (self.done - self.start_done) / max(now - self.start, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        bar = "#" * int(30 * self.done / self.total)
        line = (f"[{bar:<30}] {self.done}/{self.total} variants  {rate:,.0f} variants/s  "
                f"ETA {eta:,.0f} s")
        print(("\r" if self.tty else "") + line, end="" if self.tty else "\n", file=sys.stderr,
              flush=True)
        if self.tty and self.done >= self.total:
            print(file=sys.stderr)


def _manifest(spec: SweepSpec, n: int, chunk: int, chunks: int) -> dict:
    return {"spec": spec.name, "spec_sha256": spec.digest(), "variants": n, "chunk": chunk,
            "chunks": chunks, "spec_path": spec.path}


def _write_atomic(df: pd.DataFrame, path: str) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    df.to_parquet(tmp, index=False)
    os.replace(tmp, path)


def prepare_out(spec: SweepSpec, out: str, manifest: dict, resume: bool, force: bool) -> None:
    """Create OUT, or check that it belongs to this spec (see the module docstring)."""
    path = os.path.join(out, "manifest.json")
    if os.path.exists(path):
        with open(path) as fh:
            old = json.load(fh)
        same = old.get("spec_sha256") == manifest["spec_sha256"] and old.get("chunk") == manifest["chunk"]
        if resume and not same:
            raise ConfigError("--resume", f"{out} holds a run of a different spec (or chunk size) "
                                          f"({old.get('spec')!r}, sha256 {old.get('spec_sha256', '')[:12]}); "
                                          "refusing to mix results: use another --out, or --force to start over")
        if not same and not force:
            raise ConfigError("--out", f"{out} holds results of another spec ({old.get('spec')!r}); "
                                       "use --force to overwrite it or --out to choose another folder")
        parts = os.path.join(out, "parts")
        if same and not resume and not force and os.path.isdir(parts) and os.listdir(parts):
            raise ConfigError("--out", f"{out} already holds parts of this spec; use --resume to "
                                       "continue it or --force to start over")
        if not resume:
            shutil.rmtree(out)
    elif os.path.exists(out) and os.listdir(out):
        if not force:
            raise ConfigError("--out", f"{out} exists and is not a sweep folder; use --force or another --out")
        shutil.rmtree(os.path.join(out, "parts"), ignore_errors=True)   # no stale parts
    os.makedirs(os.path.join(out, "parts"), exist_ok=True)
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w") as fh:
        json.dump(manifest, fh, indent=1)
    os.replace(tmp, path)


def chunk_plan(spec: SweepSpec, table: pd.DataFrame, chunk: int) -> list[np.ndarray]:
    """Row positions of every chunk. Chunks never mix values of a static axis
    (``settings.dt_ctrl``): variants are grouped by them first, in order of appearance."""
    static = spec.varied_static
    groups = [np.arange(len(table))] if not static else \
        [idx for _, idx in table.groupby(static, sort=False).indices.items()]
    plan = []
    for idx in groups:
        plan += [idx[i:i + chunk] for i in range(0, len(idx), chunk)]
    return plan


def run_chunk(spec: SweepSpec, rows: pd.DataFrame, chunk: int, sharding=None) -> pd.DataFrame:
    """Simulate one chunk of variant rows (padded to ``chunk``) and return its result rows."""
    n = len(rows)
    pad = padded_rows(n, chunk)
    overrides = {k: rows[k].to_numpy(float)[pad] for k in spec.varied_leaves}
    settings = spec.settings_for({k: rows[k].iloc[0] for k in spec.varied_static})
    variant = rows["variant"].to_numpy()[pad]
    result = simulate_batch(overrides, spec.base, settings, seed=spec.seed,
                            variant_index=variant, sharding=sharding)
    cols = result.columns()
    if settings.stability:
        from .bounds import a_priori_range
        full = with_values(spec.base, {k: np.asarray(v) for k, v in overrides.items()})
        cols.update(result.stability_columns(full.gains, settings.stability_q))
        # a-priori bounds need bounds on the references' derivatives: derived for attitude,
        # hover and step (not for the command filter of position references, nor for the
        # literal helix modes, which leave the box at once)
        derived = settings.reference in ("attitude", "hover", "step")
        for ch, cond in (a_priori_range(full, settings.law, settings.reference, spec.box,
                                        q=settings.stability_q) if derived else {}).items():
            cols[f"{ch}.apriori.cond_holds"] = cond.pop("holds")
            cols.update({f"{ch}.apriori.{k}": v for k, v in cond.items()})
    cols = {k: np.broadcast_to(v, (chunk,))[:n] for k, v in cols.items()}
    cols["reason"] = np.array([failure.label(c, m) for c, m in zip(cols["reason"], cols.pop("nonfinite"))])
    out = rows.rename(columns={k: public_key(k) for k in spec.varied}).reset_index(drop=True)
    out["seed"] = spec.seed
    return pd.concat([out, pd.DataFrame(cols)], axis=1)


def run_sweep(spec: SweepSpec, out: str | None = None, resume: bool = False, force: bool = False,
              devices: int | None = 1, progress: bool = True, report: bool = True,
              stop_after: int | None = None) -> pd.DataFrame | None:
    """Run (or resume) a sweep and return its results table.

    Args:
        spec: a validated spec (:func:`jaxquad.spec.load_spec`).
        out: output folder (default ``reports/sweeps/<name>``).
        resume: continue from the parts already written. force: overwrite another spec's OUT.
        devices: local devices to shard each chunk over (None: all).
        progress: draw the progress line on stderr. report: write summary.md and figures.
        stop_after: stop after this many chunks (tests of resume); returns None then.

    Returns:
        The merged table (one row per variant; varied values under their dotted names,
        indices as ``z.ISE``, ..., ``peak_rpm``, ``diverged``, ``t_diverged``, ``variant``,
        ``seed``), or None on the processes other than 0 under ``jax.distributed``.
    """
    import jax
    out = out or default_out(spec)
    table = variant_table(spec)
    validate(with_values(spec.base, {k: table[k].to_numpy(float) for k in spec.varied_leaves}))
    sharding, ndev = batch_sharding(devices)
    chunk = min(spec.chunk, len(table))
    chunk = -(-chunk // ndev) * ndev                        # whole multiple of the devices
    plan = chunk_plan(spec, table, chunk)
    manifest = _manifest(spec, len(table), chunk, len(plan))
    rank, size = jax.process_index(), jax.process_count()
    if rank == 0:
        prepare_out(spec, out, manifest, resume, force)
    _barrier("jaxquad-prepared")
    parts = os.path.join(out, "parts")
    mine = [i for i in range(manifest["chunks"]) if i % size == rank]
    todo = [i for i in mine if not os.path.exists(_part(parts, i))]
    bar = Progress(len(table), done=len(table) - sum(len(plan[i]) for i in todo)
                   if size == 1 else 0, enabled=progress)
    t0 = time.time()
    for n_done, i in enumerate(todo):
        if stop_after is not None and n_done >= stop_after:
            return None
        rows = table.iloc[plan[i]]
        _write_atomic(run_chunk(spec, rows, chunk, sharding), _part(parts, i))
        bar.advance(len(rows))
    elapsed = time.time() - t0
    rss_chunks = _peak_rss_mb()
    _barrier("jaxquad-parts-written")
    if rank != 0:
        return None
    results = merge(out)
    if report:
        from .sweep_report import write_report
        write_report(spec, results, out, elapsed=elapsed, chunk=chunk, devices=ndev * size,
                     rss_chunks_mb=rss_chunks)
    return results


def _peak_rss_mb() -> float:
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _part(parts: str, i: int) -> str:
    return os.path.join(parts, f"part-{i:05d}.parquet")


def _barrier(name: str) -> None:
    import jax
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils
        multihost_utils.sync_global_devices(name)


def merge(out: str) -> pd.DataFrame:
    """Concatenate every part of OUT into ``OUT/results.parquet`` (all parts must exist)."""
    with open(os.path.join(out, "manifest.json")) as fh:
        manifest = json.load(fh)
    parts = os.path.join(out, "parts")
    missing = [i for i in range(manifest["chunks"]) if not os.path.exists(_part(parts, i))]
    if missing:
        raise ConfigError(out, f"{len(missing)} of {manifest['chunks']} parts missing (first: "
                               f"part-{missing[0]:05d}); run again with --resume")
    # Stream the parts into one file, a part at a time (memory: one part, not N rows).
    import pyarrow as pa
    import pyarrow.parquet as pq
    path = os.path.join(out, "results.parquet")
    tmp = f"{path}.tmp-{os.getpid()}"
    order = sorted(range(manifest["chunks"]), key=lambda i: int(
        pq.read_table(_part(parts, i), columns=["variant"]).column(0)[0].as_py()))
    writer = None
    for i in order:
        table = pq.read_table(_part(parts, i))
        table = table.take(pa.compute.sort_indices(table, [("variant", "ascending")]))
        if writer is None:
            writer = pq.ParquetWriter(tmp, table.schema)
        writer.write_table(table)
    writer.close()
    df = pd.read_parquet(tmp)
    if not df["variant"].is_monotonic_increasing:   # static axes interleave the chunks
        df = df.sort_values("variant", kind="stable").reset_index(drop=True)
        df.to_parquet(tmp, index=False)
    os.replace(tmp, path)
    return df


def sweep(path: str, **kwargs) -> pd.DataFrame:
    """Load the spec at ``path`` and :func:`run_sweep` it (keyword arguments as there)."""
    from .spec import load_spec
    return run_sweep(load_spec(path), **kwargs)


__all__ = ["run_sweep", "sweep", "merge", "run_chunk", "default_out", "REASONS"]
