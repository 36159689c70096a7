"""What the sub-commands share, in one place: the exit statuses, the checks of output paths
before anything runs (a file: ``--plot``, ``--trajectory``, ``stability-table --out``; a
folder: every study's ``--out``), the ``--resume``/``--force`` flags of a study folder and
the interruption that keeps it resumable, the multi-process layout of a sweep, the executor
flags of every command built from sweeps (``--executor``, ``--workers``, ``--scheduler``) and
the CPU devices of a sharded run."""

from __future__ import annotations

from jaxquad import interrupt
from jaxquad.errors import ConfigError

#: Exit status of bad input: one line on stderr, no traceback, nothing written.
EXIT_BAD_INPUT = 2
#: Exit status of ``jaxquad simulate`` when the vehicle diverged (scripts can tell).
EXIT_DIVERGED = 3
#: ... when it flew to the end but did not converge (a final error above the tolerance, or
#: a position flight lost: off its path by more than the position tolerance).
EXIT_NOT_CONVERGED = 4
# 130, interrupted (Ctrl-C or SIGTERM): jaxquad.interrupt.EXIT_INTERRUPTED


def check_output_file(path: str, flag: str, formats: tuple[str, ...] | None = None) -> None:
    """Refuse an output file that cannot be written, before anything runs: an empty name, a
    name whose extension is not one of ``formats`` (None: any), a folder, a missing or
    read-only parent folder."""
    import os

    if not path:
        raise ConfigError(flag, "empty file name")
    parent = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ConfigError(flag, f"{path} is a folder, not a file")
    if not os.path.isdir(parent):
        raise ConfigError(flag, f"{path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise ConfigError(flag, f"{path}: not writable")
    ext = os.path.splitext(path)[1].lstrip(".").lower()
    if formats is not None and ext not in formats:
        raise ConfigError(
            flag, f"{path}: format {ext or '(none)'!r} is not one of {', '.join(formats)}"
        )


def check_output_folder(path: str, flag: str = "--out") -> None:
    """Refuse an output folder that is a file, or whose nearest existing parent is not a
    writable folder, before anything runs."""
    import os

    if not path:
        raise ConfigError(flag, "empty folder name")
    if os.path.exists(path) and not os.path.isdir(path):
        raise ConfigError(flag, f"{path} exists and is not a folder")
    parent = os.path.abspath(path)
    while not os.path.exists(parent):
        parent = os.path.dirname(parent)
    if not os.path.isdir(parent) or not os.access(parent, os.W_OK):
        raise ConfigError(flag, f"{path}: cannot create it under {parent} (not a writable folder)")


def check_out_flag(args) -> None:
    """Refuse ``--out ''`` on every command that takes --out: an empty name is a mistake
    (a script's unset variable), not a request for the default."""
    if getattr(args, "out", None) == "":
        kind = "file" if args.command == "stability-table" else "folder"
        raise ConfigError("--out", f"empty {kind} name")


def add_folder_flags(p, only: str = "") -> None:
    """``--resume`` and ``--force``: the same meaning for every study folder."""
    p.add_argument(
        "--resume",
        action="store_true",
        help=f"continue a killed run of the same inputs (verified files kept) {only}".strip(),
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="start over in an OUT holding another run (only jaxquad's own files removed) "
        f"{only}".strip(),
    )


def resumable(resume_line: str, run):
    """``run()``; an interruption (Ctrl-C or SIGTERM, :mod:`jaxquad.interrupt`) prints the
    line that resumes it (the watchdog prints the same line if the run is stuck in compiled
    code) and ends the command with status 130; the study's folder stays resumable."""
    message = f"jaxquad: interrupted; resume with: {resume_line}"
    interrupt.on_interrupt(message)
    try:
        return run()
    except KeyboardInterrupt:
        interrupt.report(message)
        raise


def use_all_cores() -> None:
    """Expose one CPU device per core (before the backend starts), so that a sweep can shard
    its batch over all of them: one thread per device runs faster than XLA's own threading of
    a single device (benchmarks/README.md, item 6). Respects a user's XLA_FLAGS."""
    import os

    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        os.environ["XLA_FLAGS"] = (
            f"{flags} --xla_force_host_platform_device_count={os.cpu_count() or 1}".strip()
        )


def check_processes(args) -> None:
    """Refuse a multi-process layout that jax.distributed would not give: several processes
    need ``--coordinator`` (without it each would run the whole sweep as one process), and
    ``--process-id`` is one of ``0 .. --num-processes - 1``."""
    if args.num_processes < 1:
        raise ConfigError(
            "--num-processes", f"value {args.num_processes} is out of range; allowed: >= 1"
        )
    if not 0 <= args.process_id < args.num_processes:
        raise ConfigError(
            "--process-id",
            f"value {args.process_id} is out of range; allowed: 0 .. {args.num_processes - 1} "
            "(--num-processes - 1)",
        )
    if args.num_processes > 1 and not args.coordinator:
        raise ConfigError(
            "--num-processes",
            f"{args.num_processes} processes need --coordinator HOST:PORT (without it every "
            "process would run the whole sweep)",
        )


def add_executor_flags(p) -> None:
    """``--executor``, ``--workers``, ``--scheduler``: where a study's sweeps compute their
    chunks (:mod:`jaxquad.runs.executor`); the same on every command built from sweeps."""
    p.add_argument(
        "--executor",
        default="local",
        metavar="local|dask",
        help="local: in this process; dask: each chunk a task on a Dask cluster "
        "(pip install 'jaxquad[dask]')",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="with --executor dask: start a local cluster of N worker processes "
        "(default: one per core)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="with --executor dask: use the running Dask scheduler at ADDRESS (tcp://HOST:8786)",
    )


def executor_from_args(args):
    """The checked :class:`jaxquad.runs.executor.Executor` of the flags above (a ConfigError
    naming the flag and its allowed values, before anything runs)."""
    from jaxquad.runs.executor import executor_options
    from jaxquad.store.manifest import CLI

    return executor_options(args.executor, args.workers, args.scheduler, naming=CLI)


def executor_flags(executor) -> str:
    """The flags that select ``executor`` again, for a resume line (empty for local)."""
    if not executor.dask:
        return ""
    more = [f"--workers {executor.workers}"] if executor.workers else []
    more += [f"--scheduler {executor.scheduler}"] if executor.scheduler else []
    return " ".join(["", "--executor dask", *more])
