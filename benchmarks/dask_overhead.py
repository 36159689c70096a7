"""What a Dask task costs a sweep: the same sweep in this process and on local Dask clusters of
1 and 2 workers (``executor="dask"``), in one run.

The sweep is ``sweeps/quick.toml``'s study (equivalent law, attitude reference, T = 2 s at
1 kHz) on a finer gain grid, at the default chunk (1,024 variants): ``--variants`` of them,
so that there are several chunks to share out. Every configuration is timed warm: the
in-process runner after one untimed run (its compile), each cluster after every worker has
computed one chunk (``client.run``: each worker compiles the shape once; that time is reported
apart, as is the cluster's start). Repeats alternate the configurations, so that a noisy
neighbour weighs on all of them alike; medians are reported. Prints:

* per-task overhead: (Dask wall on 1 worker - in-process wall on 1 device) per chunk, in %
  of the in-process chunk time (a worker runs each chunk on one device);
* the round trip of a no-op task and of a part's table (the floor of the overhead);
* throughput [variants/s] of each configuration and the scaling from 1 to 2 workers; the
  in-process run sharded over every core (the CLI's default) for reference.

::

    python benchmarks/dask_overhead.py [--variants 8192] [--repeats 3]
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import tempfile
import time
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)  # this checkout's jaxquad (the workers inherit the path)


def build_spec(variants: int):
    """quick.toml's study on a (variants / 64) x 64 gain grid, at the default chunk."""
    from jaxquad.spec.sweep import parse_spec

    path = os.path.join(ROOT, "sweeps", "quick.toml")
    with open(path, "rb") as fh:
        raw = tomllib.load(fh)
    raw.pop("chunk")  # the default chunk
    raw["name"] = "dask_overhead"
    raw["grid"] = {
        "gains.z.lambda": {"logspace": [-0.5, 2.5, variants // 64]},
        "gains.z.alpha": {"logspace": [-1.0, 5.0, 64]},
    }
    return parse_spec(raw, path)


def timed_sweep(spec, folder: str, **kwargs) -> float:
    """Wall seconds of one run_sweep into a fresh OUT (no report, no progress line)."""
    from jaxquad.runs.sweep import run_sweep

    out = tempfile.mkdtemp(dir=folder)
    t0 = time.perf_counter()
    run_sweep(spec, out=out, progress=False, report=False, **kwargs)
    return time.perf_counter() - t0


def start_cluster(workers: int, spec, rows, chunk: int) -> tuple:
    """A local cluster of ``workers`` (one thread each) with every worker warm; returns
    (cluster, client, seconds to start, seconds for each worker's compile and first chunk)."""
    from distributed import Client, LocalCluster

    from jaxquad.runs.dask_executor import compute_chunk

    t0 = time.perf_counter()
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    )
    client = Client(cluster)
    client.wait_for_workers(workers)
    started = time.perf_counter() - t0
    t0 = time.perf_counter()
    client.run(compute_chunk, spec, rows, chunk)  # on every worker at once
    return cluster, client, started, time.perf_counter() - t0


def _echo(table):
    return table


def round_trips(client, table, repeats: int = 10) -> tuple[float, float]:
    """Median seconds of a no-op task, and of a task that is sent a part's table and returns
    it: the scheduling floor, and that plus the table's transfer both ways."""

    def once(*args):
        t0 = time.perf_counter()
        client.submit(_echo, *args, pure=False).result()
        return time.perf_counter() - t0

    noop = statistics.median(once(None) for _ in range(repeats))
    return noop, statistics.median(once(table) for _ in range(repeats))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=8192, help="a multiple of 64")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    logging.getLogger("distributed").setLevel(logging.ERROR)  # the cluster's INFO lines
    os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count()}")
    from jaxquad.spec.sampling import variant_table

    spec = build_spec(args.variants)
    n, chunk = spec.n_variants, min(spec.chunk, spec.n_variants)
    chunks = -(-n // chunk)
    rows = variant_table(spec).iloc[:chunk]
    folder = tempfile.mkdtemp(prefix="jaxquad-dask-overhead-")
    print(
        f"{n} variants, chunk {chunk}, {chunks} chunks, T = 2 s at 1 kHz; {os.cpu_count()} "
        f"cores; load average {os.getloadavg()[0]:.1f} (other users' processes included)"
    )

    cold = timed_sweep(spec, folder, devices=1)
    warm_local = timed_sweep(spec, folder, devices=1)
    print(f"in-process, 1 device: first run {cold:.2f} s, warm {warm_local:.2f} s")
    clusters = {}
    for w in (1, 2):
        cluster, client, started, warm = start_cluster(w, spec, rows, chunk)
        clusters[w] = (cluster, client)
        print(
            f"dask, {w} worker(s): cluster started in {started:.2f} s; each worker's compile "
            f"and first chunk {warm:.2f} s"
        )

    configs = {
        "in-process, 1 device": {"devices": 1},
        "in-process, all devices": {"devices": None},
        "dask, 1 worker": {"executor": "dask", "client": clusters[1][1]},
        "dask, 2 workers": {"executor": "dask", "client": clusters[2][1]},
    }
    from jaxquad.sweep.chunks import run_chunk

    noop, echo = round_trips(clusters[1][1], run_chunk(spec, rows, chunk))
    walls = {name: [] for name in configs}
    timed_sweep(spec, folder, devices=None)  # the sharded shape's compile, untimed
    for _ in range(args.repeats):
        for name, kwargs in configs.items():
            walls[name].append(timed_sweep(spec, folder, **kwargs))
    for cluster, client in clusters.values():
        client.close()
        cluster.close()

    print(f"\nwarm walls [s], {args.repeats} alternated repeats (median; each run):")
    med = {name: statistics.median(w) for name, w in walls.items()}
    for name, w in walls.items():
        print(
            f"  {name:<24} {med[name]:6.2f}  ({', '.join(f'{x:.2f}' for x in w)})  "
            f"{n / med[name]:9,.0f} variants/s"
        )
    local, one, two = med["in-process, 1 device"], med["dask, 1 worker"], med["dask, 2 workers"]
    per_chunk = local / chunks
    over = (one - local) / chunks
    print(
        f"\nper task: in-process chunk {per_chunk * 1e3:.0f} ms; dask overhead "
        f"{over * 1e3:+.0f} ms per chunk = {100 * over / per_chunk:+.1f} % (compile excluded)"
    )
    pairs = [100 * (d / lo - 1) for d, lo in zip(walls["dask, 1 worker"], walls[next(iter(walls))])]
    print(f"  per repeat (same order): {', '.join(f'{p:+.1f} %' for p in pairs)}")
    print(
        f"  a no-op task's round trip {noop * 1e3:.1f} ms; a part's table sent and returned "
        f"{echo * 1e3:.1f} ms"
    )
    print(f"throughput 1 -> 2 workers: x{one / two:.2f}")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":  # the cluster's worker processes import this module: guarded
    sys.exit(main())
