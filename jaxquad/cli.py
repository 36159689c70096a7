"""Command line: a thin layer over the Python API.

    jaxquad simulate [--controller NAME] [--reference attitude|hover|step] [--T 10]
                     [--dt 1e-3] [--dt-ctrl DT] [--aero-moment signed|paper] [--x64]
                     [--set KEY=VALUE ...] [--gains FILE.toml] [--json] [--plot FILE.png]
    jaxquad sweep FILE [--out OUT] [--resume] [--force] [--devices N]
    jaxquad tune FILE [--out OUT] [--resume] [--force] [--devices N]
    jaxquad compare FILE [--out OUT] [--resume] [--force]
    jaxquad falsify FILE [--out OUT] [--resume] [--force] [--methods montecarlo,gradient,cmaes]
    jaxquad plan --risk 0.01 [--confidence 0.99] [--failures 3]
    jaxquad keys [PREFIX] [--csv]
    jaxquad stability-table [--out CSV] [--dt 2e-4]
    jaxquad report paper|stability|helix|realism [--out reports/<which>] [--resume] [--force]

Every command that writes a study folder (sweep, tune, compare, falsify, report realism)
follows :mod:`jaxquad.studies.folder`: a lock, a manifest of what jaxquad wrote, no file of
yours touched; ``--resume`` continues a killed run of the same inputs, ``--force`` starts over.

Short runs (``simulate``, ``report``, sweeps under ~2e8 variant-steps) keep their compiled
programs in a persistent cache (``~/.cache/jaxquad/xla``; ``JAXQUAD_CACHE_DIR`` moves it,
``JAXQUAD_NO_CACHE=1`` turns it off): see :mod:`jaxquad._xla.cache`.

Exit status: 0 done (also when stdout is a pipe closed early, as by ``head``); 2 bad input
(one line on stderr, no traceback, nothing written); 3 ``simulate``: the vehicle diverged
(the indices are still printed); 130 interrupted, by Ctrl-C (SIGINT) or SIGTERM alike, in any
phase, within seconds (:mod:`jaxquad.interrupt`; a sweep prints its resume command).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading

# The imports below take seconds (jax, numpy). A KeyboardInterrupt raised inside one can
# leave a C extension half initialised (numpy then fails with a RecursionError) or be
# dropped by a gc callback, so SIGINT and SIGTERM are only recorded while they run.
_during_imports: list = []
_handlers = (
    {
        s: signal.signal(s, lambda signum, frame: _during_imports.append(signum))
        for s in (signal.SIGINT, signal.SIGTERM)
    }
    if threading.current_thread() is threading.main_thread()
    else {}
)
from jaxquad import interrupt  # noqa: E402
from jaxquad._xla.cache import cache_short_run  # noqa: E402
from jaxquad.cli_paths import check_out_flag, check_output_file, check_output_folder  # noqa: E402
from jaxquad.cli_simulate import (  # noqa: E402, F401 (EXIT_*: the exit statuses, here too)
    EXIT_DIVERGED,
    EXIT_NOT_CONVERGED,
    add_simulate,
    cmd_simulate,
)
from jaxquad.errors import ConfigError  # noqa: E402

for _sig, _handler in _handlers.items():
    signal.signal(_sig, _handler)
if _during_imports:
    print("\njaxquad: interrupted", file=sys.stderr)
    sys.exit(interrupt.EXIT_INTERRUPTED)


class _DefaultsOnce(argparse.ArgumentDefaultsHelpFormatter):
    """Each option's default, once: not where its help already says it, and not for a flag
    (off by default) or an option without a default (None)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS, []):
            return text
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        # every --help shows each option's default, once
        kwargs.setdefault("formatter_class", _DefaultsOnce)
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line, status 2, no usage dump
        self.exit(2, f"jaxquad: error: {message}\n")


def _version() -> str:
    from jaxquad.studies.provenance import package_version

    return package_version("jaxquad")


def build_parser() -> argparse.ArgumentParser:
    """The ``jaxquad`` parser: one ``_add_<command>`` function per sub-command."""
    p = _Parser(prog="jaxquad", description="Quadrotor super-twisting SMC batch simulator.")
    p.add_argument("--version", action="version", version=f"jaxquad {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in (
        add_simulate,
        _add_sweep,
        _add_tune,
        _add_keys,
        _add_stability_table,
        _add_report,
    ):
        add(sub)
    return p


def _add_sweep(sub) -> None:
    """``jaxquad sweep FILE``: a sweep spec into OUT (resume, force, devices, processes)."""
    w = sub.add_parser("sweep", help="run a sweep spec: results.parquet, summary.md, heatmaps")
    w.add_argument("spec", metavar="FILE", help="sweep spec (TOML), e.g. sweeps/quick.toml")
    w.add_argument("--out", help="output folder (default reports/sweeps/<spec name>)")
    w.add_argument("--resume", action="store_true", help="continue a killed run of the same spec")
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


def _add_tune(sub) -> None:
    """``jaxquad tune FILE``: gains tuned with optax through the rollout."""
    t = sub.add_parser("tune", help="tune gains with optax through the rollout")
    t.add_argument("spec", metavar="FILE", help="tuning spec, e.g. sweeps/tune_equivalent.toml")
    t.add_argument("--out", help="output folder (default reports/tuning/<spec name>)")
    _add_folder_flags(t)
    t.add_argument(
        "--devices",
        type=int,
        default=None,
        help="local devices to split each batch of plants over (default: all)",
    )


def _add_keys(sub) -> None:
    """``jaxquad keys [PREFIX]``: every settable key, its unit, default, range and meaning."""
    cmp = sub.add_parser(
        "compare", help="tune every controller alike and fly all on one held-out population"
    )
    cmp.add_argument("spec", help="comparison spec (sweeps/compare_controllers.toml)")
    cmp.add_argument("--out", default=None, help="output folder (default reports/compare)")
    _add_folder_flags(cmp)
    fz = sub.add_parser("falsify", help="search a box of leaves for the worst variant")
    fz.add_argument("spec", help="falsification spec (sweeps/falsify_*.toml)")
    fz.add_argument("--out", default=None, help="output folder (default reports/falsify/<name>)")
    _add_folder_flags(fz)
    fz.add_argument(
        "--methods", default="montecarlo,gradient,cmaes", help="comma-separated methods to run"
    )
    pl = sub.add_parser("plan", help="Monte Carlo samples needed to certify a failure probability")
    pl.add_argument("--risk", type=float, required=True, help="failure probability to certify")
    pl.add_argument("--confidence", type=float, default=0.99, help="confidence level")
    pl.add_argument(
        "--failures", type=int, default=3, help="also for 1 .. this many observed failures"
    )
    k = sub.add_parser("keys", help="list the settable keys (--set, specs) with units and ranges")
    k.add_argument(
        "prefix",
        nargs="?",
        default="",
        help="only keys starting with this; 'settings': a spec's settings and static axes",
    )
    k.add_argument("--csv", action="store_true", help="print CSV instead of a table")


def cmd_keys(args) -> int:
    from jaxquad.physics.keys import describe_keys, describe_settings, format_keys

    if args.prefix == "settings":
        table = describe_settings()
    else:
        table = describe_keys(args.prefix)
    if table.empty:
        raise ConfigError(
            "keys", f"no key starts with {args.prefix!r}; try plant, gains, ref, settings"
        )
    print(table.to_csv(index=False) if args.csv else format_keys(table))
    return 0


def _add_stability_table(sub) -> None:
    """``jaxquad stability-table``: the worst-case contraction table (CSV)."""
    c = sub.add_parser(
        "stability-table",
        help="regenerate the worst-case contraction table (jaxquad/data/worst_case_r.csv)",
    )
    c.add_argument("--out", default=None, help="CSV path (default: the shipped table)")
    c.add_argument("--dt", type=float, default=2e-4, help="integration step of the normalised loop")


def _add_report(sub) -> None:
    """``jaxquad report paper|stability|helix|realism``: regenerate a report folder."""
    r = sub.add_parser("report", help="regenerate a report under reports/")
    r.add_argument("which", choices=["paper", "stability", "helix", "realism"])
    r.add_argument("--out", default=None, help="output folder (default reports/<which>)")
    _add_folder_flags(r, "(realism only)")


def _add_folder_flags(p, only: str = "") -> None:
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


def cmd_stability_table(args) -> int:
    import os

    from jaxquad.stability.criteria import TABLE_HEADER, TABLE_PATH, write_table

    if not (math.isfinite(args.dt) and 0 < args.dt <= 1e-2):
        raise ConfigError("--dt", f"value {args.dt!r} is out of range; allowed: 0 < dt <= 0.01")
    path = args.out or TABLE_PATH
    check_output_file(path, "--out")
    if os.path.exists(path):  # overwrite only a table this command wrote
        with open(path, errors="replace") as fh:
            if not fh.readline().startswith(TABLE_HEADER):
                raise ConfigError("--out", f"{path} exists and is not a jaxquad table; not touched")
    print(f"wrote {write_table(path, dt=args.dt)}")
    return 0


def cmd_report(args) -> int:
    check_output_folder(args.out or f"reports/{args.which}")
    if args.which != "realism" and (args.resume or args.force):
        flag = "--resume" if args.resume else "--force"
        raise ConfigError(
            flag, f"only for jaxquad report realism (a study folder), not {args.which}"
        )
    if args.which == "helix":
        from jaxquad.reports.helix import write_helix_report

        print(f"wrote {write_helix_report(args.out or 'reports/helix')}")
        return 0
    if args.which == "realism":
        from jaxquad.reports.realism import write_realism_report
        from jaxquad.studies.folder import CLI

        out = args.out or "reports/realism"
        path = _resumable(
            f"jaxquad report realism --out {out} --resume",
            lambda: write_realism_report(out, resume=args.resume, force=args.force, naming=CLI),
        )
        print(f"wrote {path}")
        return 0
    if args.which == "stability":
        from jaxquad.reports.stability import write_report

        path = write_report(args.out or "reports/stability")
        print(f"wrote {path}")
        return 0
    from jaxquad.reports.paper import write_paper_report

    path = write_paper_report(args.out or "reports/paper")
    print(f"wrote {path}")
    return 0


def cmd_sweep(args) -> int:
    import time

    from jaxquad.studies.folder import CLI
    from jaxquad.studies.spec import load_spec
    from jaxquad.studies.sweep import default_out, run_sweep

    check_processes(args)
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
        f"jaxquad sweep {args.spec} --out {out} --resume"
    )
    interrupt.on_interrupt(resume)
    try:
        df = run_sweep(
            spec,
            out=out,
            resume=args.resume,
            force=args.force,
            devices=args.devices,
            progress=not args.no_progress,
            allow_large=args.allow_large,
            csv=args.csv,
            naming=CLI,
        )
    except KeyboardInterrupt:
        return interrupt.report(resume)
    if df is not None:
        print(
            f"{len(df)} variants in {time.time() - t0:.1f} s; {int(df['diverged'].sum())} diverged; "
            f"wrote {out}/results.parquet and {out}/summary.md"
        )
    return 0


def _resumable(resume_line: str, run):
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


def cmd_falsify(args) -> int:
    from jaxquad.studies.falsify import check_methods, default_out, load_falsify_spec, run_falsify
    from jaxquad.studies.folder import CLI

    spec = load_falsify_spec(args.spec)
    methods = check_methods([m.strip() for m in args.methods.split(",") if m.strip()])
    out = args.out or default_out(spec)
    check_output_folder(out)
    _resumable(
        f"jaxquad falsify {args.spec} --out {out} --methods {','.join(methods)} --resume",
        lambda: run_falsify(
            spec,
            out,
            methods,
            progress=lambda line: print(line, flush=True),
            resume=args.resume,
            force=args.force,
            naming=CLI,
        ),
    )
    print(f"wrote {out}/summary.md and {out}/worst.parquet")
    return 0


def cmd_plan(args) -> int:
    from jaxquad.studies.certify import MAX_FAILURES, MIN_RISK, samples_needed

    if not (math.isfinite(args.risk) and MIN_RISK <= args.risk < 1):
        raise ConfigError(
            "--risk", f"value {args.risk!r} is out of range; allowed: {MIN_RISK:g} <= risk < 1"
        )
    if not (math.isfinite(args.confidence) and 0 < args.confidence < 1):
        raise ConfigError(
            "--confidence",
            f"value {args.confidence!r} is out of range; allowed: 0 < confidence < 1",
        )
    if not 0 <= args.failures <= MAX_FAILURES:
        raise ConfigError(
            "--failures",
            f"value {args.failures} is out of range; allowed: 0 <= failures <= {MAX_FAILURES}",
        )
    needed = [samples_needed(args.risk, args.confidence, k) for k in range(args.failures + 1)]
    print(
        f"samples to certify P(failure) <= {args.risk:g} with {args.confidence:.4g} confidence "
        "(exact one-sided Clopper-Pearson):"
    )
    for k, n in enumerate(needed):
        print(f"  {k} failure{'s' if k != 1 else ''} observed: {n:_} samples")
    return 0


def cmd_compare(args) -> int:
    from jaxquad.studies.compare import load_compare_spec, run_compare
    from jaxquad.studies.folder import CLI

    spec = load_compare_spec(args.spec)
    out = args.out or "reports/compare"
    check_output_folder(out)
    df = _resumable(
        f"jaxquad compare {args.spec} --out {out} --resume",
        lambda: run_compare(
            spec,
            out,
            progress=lambda line: print(line, flush=True),
            resume=args.resume,
            force=args.force,
            naming=CLI,
        ),
    )
    print(f"{len(df)} flights of plants; wrote {out}/results.parquet and {out}/summary.md")
    return 0


def cmd_tune(args) -> int:
    from jaxquad.studies.folder import CLI
    from jaxquad.studies.tune_spec import load_tune_spec
    from jaxquad.studies.tuning import default_out, run_tuning

    spec = load_tune_spec(args.spec)
    out = args.out or default_out(spec)
    check_output_folder(out)
    _, held = _resumable(
        f"jaxquad tune {args.spec} --out {out} --resume",
        lambda: run_tuning(
            spec,
            out,
            progress=lambda line: print(line, flush=True),
            devices=args.devices,
            resume=args.resume,
            force=args.force,
            naming=CLI,
        ),
    )
    for lab, v, r in zip(held.labels, held.heldout_objective, held.change_vs_initial):
        print(f"held-out {lab}: {v:.5g} ({r:+.1%} vs initial)")
    if held.target:
        print(held.target)
    for warning in held.warnings:
        print(f"WARNING: {warning}")
    print(f"wrote {out}/gains.toml, {out}/summary.md, {out}/convergence.png")
    return 0


def main(argv=None) -> int:
    """The command line (``argv``: the arguments, default ``sys.argv[1:]``). Run as the
    program (no ``argv``), it takes over SIGINT and SIGTERM (:func:`jaxquad.interrupt.install`);
    called with arguments, from Python, it leaves the caller's signal handling alone."""
    program = argv is None
    if program:
        interrupt.install()
    try:
        status = _run(argv)
        sys.stdout.flush()  # a closed pipe shows here, inside the handlers below
    except KeyboardInterrupt:
        return _interrupted(program)
    except BrokenPipeError:  # output piped into `head` and closed early: quiet, as POSIX tools
        _silence_stdout()
        return 0
    except Exception:
        # raised inside an import or a C extension, the interrupt can surface as another
        # error (a half-initialised module); after a signal, any error is the interruption
        if interrupt.received() is not None:
            return _interrupted(program)
        raise
    if interrupt.received() is not None:  # a KeyboardInterrupt that some code swallowed
        return _interrupted(program)
    return status


def _interrupted(program: bool) -> int:
    """Report the interruption; as the program, end the process here: the interpreter's
    teardown while XLA's threads are still compiling or running has crashed (SIGSEGV), and
    everything a command cleans up (temporary parts, the lock) its finally blocks have done."""
    import os

    status = interrupt.report()
    if program:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)
    return status


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush at exit does not fail
    on the closed pipe again (the recipe of Python's signal documentation)."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _run(argv) -> int:
    args = build_parser().parse_args(argv)
    if args.command in ("sweep", "tune", "compare"):
        use_all_cores()
    if args.command == "report":
        cache_short_run(0)
    try:
        check_out_flag(args)
        if args.command == "simulate":
            return cmd_simulate(args)
        if args.command == "sweep":
            return cmd_sweep(args)
        if args.command == "tune":
            return cmd_tune(args)
        if args.command == "keys":
            return cmd_keys(args)
        if args.command == "compare":
            return cmd_compare(args)
        if args.command == "plan":
            return cmd_plan(args)
        if args.command == "falsify":
            return cmd_falsify(args)
        if args.command == "stability-table":
            return cmd_stability_table(args)
        return cmd_report(args)
    except ConfigError as exc:
        print(f"jaxquad: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        raise  # to main (an OSError, but not a file the user named)
    except OSError as exc:  # a file system error the checks could not foresee
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"jaxquad: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
