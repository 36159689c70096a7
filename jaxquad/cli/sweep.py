"""``jaxquad sweep FILE``: a sweep spec into OUT (resume, force, devices, processes, a Dask
cluster); a killed run prints the command that resumes it."""

from __future__ import annotations

from jaxquad import interrupt
from jaxquad._xla.cache import cache_short_run
from jaxquad.cli.common import (
    add_executor_flags,
    check_processes,
    executor_flags,
    executor_from_args,
    use_all_cores,
)
from jaxquad.errors import ConfigError

NAME = "sweep"


def add_parser(sub) -> None:
    """``jaxquad sweep FILE``: a sweep spec into OUT (resume, force, devices, processes)."""
    w = sub.add_parser(NAME, help="run a sweep spec: results.parquet, summary.md, heatmaps")
    w.add_argument("spec", metavar="FILE", help="sweep spec (TOML), e.g. sweeps/quick.toml")
    w.add_argument("--out", help="output folder (default runs/sweeps/<spec name>, git-ignored)")
    w.add_argument("--resume", action="store_true", help="continue a killed run of the same spec")
    w.add_argument(
        "--redraw",
        action="store_true",
        help="with --resume of a finished folder: merge the table and draw the report again "
        "(without it such a resume verifies the folder and rewrites nothing)",
    )
    w.add_argument("--force", action="store_true", help="overwrite an OUT holding another spec")
    w.add_argument(
        "--devices",
        type=int,
        default=None,
        help="local devices to shard each chunk over (default: all)",
    )
    w.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    w.add_argument("--csv", action="store_true", help="also write OUT/results.csv")
    w.add_argument(
        "--allow-large",
        action="store_true",
        help="run a study whose tables need more than half of this machine's memory",
    )
    w.add_argument("--coordinator", help="jax.distributed coordinator HOST:PORT (multi-process)")
    w.add_argument("--num-processes", type=int, default=1, help="processes (multi-process)")
    w.add_argument("--process-id", type=int, default=0, help="this process (multi-process)")
    add_executor_flags(w)


def prepare(args) -> None:
    """Before any check: one CPU device per core, for the sharded chunks."""
    use_all_cores()


def run(args) -> int:
    import time

    from jaxquad.runs.sweep import default_out, run_sweep
    from jaxquad.spec.sweep import load_spec
    from jaxquad.store.manifest import CLI

    check_processes(args)
    executor = executor_from_args(args)
    if executor.dask:
        _check_dask_layout(args)
    if args.coordinator:
        check_coordinator(args.coordinator, args.num_processes, args.process_id)
    spec = load_spec(args.spec)
    cache_short_run(spec.n_variants * spec.settings.n_steps)
    if args.coordinator:
        import jax

        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(
            args.coordinator, num_processes=args.num_processes, process_id=args.process_id
        )
    out = args.out or default_out(spec)
    t0 = time.time()
    # SIGTERM ends the run like Ctrl-C (jaxquad.interrupt): the part in flight is dropped
    # (its temporary file removed), the finished parts stay, the lock is released
    resume = (
        f"jaxquad: interrupted; the finished parts are kept in {out}/parts. Resume with: "
        f"jaxquad sweep {args.spec} --out {out} --resume{executor_flags(executor)}"
    )
    interrupt.on_interrupt(resume)
    try:
        df = run_sweep(
            spec,
            out=out,
            resume=args.resume,
            redraw=args.redraw,
            force=args.force,
            devices=args.devices,
            progress=not args.no_progress,
            allow_large=args.allow_large,
            csv=args.csv,
            naming=CLI,
            **executor.kwargs(),
        )
    except KeyboardInterrupt:
        return interrupt.report(resume)
    if df is not None:
        wrote = (
            f"verified {out}, nothing rewritten"
            if df.attrs.get("rewritten") is False
            else f"wrote {out}/results.parquet and {out}/summary.md"
        )
        print(f"{done_line(df, time.time() - t0)}; {wrote}")
    return 0


def check_coordinator(address: str, processes: int, process_id: int) -> None:
    """``--coordinator HOST:PORT`` with a port in 1..65535, ``--num-processes`` at least 1
    and ``--process-id`` in 0..processes - 1, before jax.distributed starts."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ConfigError(
            "--coordinator", f"value {address!r} is not HOST:PORT with a port in 1..65535"
        )
    if processes < 1:
        raise ConfigError("--num-processes", f"value {processes} is out of range; allowed: >= 1")
    if not 0 <= process_id < processes:
        raise ConfigError(
            "--process-id",
            f"value {process_id} is out of range; allowed: 0..{processes - 1} (--num-processes)",
        )


def done_line(df, seconds: float) -> str:
    """What a finished sweep did, counted: the variants simulated by this invocation apart
    from those reused from parts already written (``df.attrs["simulated_variants"]``; None
    when other processes flew a share), then how many did not converge."""
    n = len(df)
    simulated = df.attrs.get("simulated_variants")
    if simulated == 0:
        work = f"{n} variants, nothing simulated (every part already written)"
    elif simulated is None or simulated == n:
        work = f"{n} variants in {seconds:.1f} s"
    else:
        work = (
            f"{n} variants: {simulated} simulated in {seconds:.1f} s, {n - simulated} reused "
            "from parts already written"
        )
    failed = int((~df["converged"].astype(bool)).sum())
    return f"{work}; {failed} not converged, of which {int(df['diverged'].sum())} diverged"


def _check_dask_layout(args) -> None:
    """Refuse what a Dask run cannot honour: a Dask worker runs each chunk on one device (the
    cluster's workers are its parallelism), and the client is one process, not a
    ``jax.distributed`` program."""
    if args.devices is not None:
        raise ConfigError(
            "--devices",
            "not with --executor dask: each Dask worker runs a chunk on one device; "
            "scale with --workers N (a local cluster) or the cluster's workers",
        )
    if args.coordinator or args.num_processes > 1:
        raise ConfigError(
            "--coordinator",
            "not with --executor dask: the Dask client is one process (jax.distributed is for "
            "one program over several accelerators)",
        )
