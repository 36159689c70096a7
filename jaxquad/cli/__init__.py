"""Command line: a thin layer over the Python API.

    jaxquad simulate [--vehicle NAME] [--controller NAME] [--reference attitude|hover|step]
                     [--T 10]
                     [--dt 1e-3] [--dt-ctrl DT] [--aero-moment signed|paper] [--x64]
                     [--set KEY=VALUE ...] [--gains FILE.toml] [--json] [--plot FILE.png]
    jaxquad sweep FILE [--out OUT] [--resume] [--force] [--devices N]
    jaxquad tune FILE [--out OUT] [--resume] [--force] [--devices N]
    jaxquad compare FILE [--out OUT] [--resume] [--force]
    jaxquad falsify FILE [--out OUT] [--resume] [--force] [--methods montecarlo,gradient,cmaes]
    jaxquad plan --risk 0.01 [--confidence 0.99] [--failures 3]
    jaxquad keys [PREFIX] [--csv] [--vehicle NAME]
    jaxquad vehicles [--json]
    jaxquad stability-table [--out CSV] [--dt 2e-4]
    jaxquad report paper|stability|helix|realism [--out reports/<which>] [--resume] [--force]

Every command that writes a study folder (sweep, tune, compare, falsify, report realism)
follows :mod:`jaxquad.store.folder`: a lock, a manifest of what jaxquad wrote, no file of
yours touched; ``--resume`` continues a killed run of the same inputs, ``--force`` starts over.

Short runs (``simulate``, ``report``, sweeps under ~2e8 variant-steps) keep their compiled
programs in a persistent cache (``~/.cache/jaxquad/xla``; ``JAXQUAD_CACHE_DIR`` moves it,
``JAXQUAD_NO_CACHE=1`` turns it off): see :mod:`jaxquad._xla.cache`.

Exit status: 0 done (also when stdout is a pipe closed early, as by ``head``); 2 bad input
(one line on stderr, no traceback, nothing written); 3 ``simulate``: the vehicle diverged
(the indices are still printed); 130 interrupted, by Ctrl-C (SIGINT) or SIGTERM alike, in any
phase, within seconds (:mod:`jaxquad.interrupt`; a sweep prints its resume command).

The package: one module per sub-command (its ``NAME``, ``add_parser(sub)`` and ``run(args)``
side by side; optionally ``prepare(args)``, what must happen before any check: the CPU
devices, the compilation cache), listed once in :data:`COMMANDS`; what they share (exit
statuses, output-path checks, study-folder flags, the resumable interruption) in
:mod:`jaxquad.cli.common`. Heavy imports (the studies, the reports) wait inside ``run``.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from jaxquad import interrupt
from jaxquad.cli.common import (  # noqa: F401 (EXIT_*: the exit statuses, here too)
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_NOT_CONVERGED,
    check_out_flag,
)
from jaxquad.errors import ConfigError

#: The sub-commands, in the order of ``jaxquad --help``: ``{name: module}``; a new one is
#: a module + one entry here and in :data:`HELP`.
COMMANDS = {
    "simulate": "simulate",
    "sweep": "sweep",
    "tune": "tune",
    "compare": "compare",
    "falsify": "falsify",
    "plan": "plan",
    "keys": "keys",
    "vehicles": "vehicles",
    "stability-table": "stability_table",
    "report": "report",
}
#: Each sub-command's one-line help, its module's own (a test holds them equal): here so that
#: ``jaxquad --help`` lists them without importing one (they import jax).
HELP = {
    "simulate": "simulate one vehicle and print its indices",
    "sweep": "run a sweep spec: results.parquet, summary.md, heatmaps",
    "tune": "tune gains on training plants (default: sep-CMA-ES on the true law; --method gradient: optax through the rollout), judged on held-out plants",
    "compare": "tune every controller alike and fly all on one held-out population",
    "falsify": "search a box of leaves for the worst variant",
    "plan": "Monte Carlo samples needed to certify a failure probability or to estimate a rate",
    "keys": "list the settable keys (--set, specs) with units and ranges",
    "vehicles": "list the vehicle presets (--vehicle, vehicle = in specs)",
    "stability-table": "regenerate the worst-case contraction table (jaxquad/data/worst_case_r.csv)",
    "report": "regenerate a report: paper, stability, helix into reports/<which>; realism (a study of ~15 min on 2 cores) into runs/realism unless --out",
}


def command_module(name: str):
    """The module of sub-command ``name``, imported now. Its imports take seconds (jax,
    numpy): a KeyboardInterrupt raised inside one can leave a C extension half initialised
    (numpy then fails with a RecursionError) or be dropped by a gc callback, so SIGINT and
    SIGTERM are only recorded while they run, and reported after."""
    import importlib

    module = f"jaxquad.cli.{COMMANDS[name]}"
    if module in sys.modules:
        return sys.modules[module]
    seen: list = []
    handlers = (
        {s: signal.signal(s, lambda signum, frame: seen.append(signum)) for s in _SIGNALS}
        if threading.current_thread() is threading.main_thread()
        else {}
    )
    try:
        return importlib.import_module(module)
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        if seen:
            raise KeyboardInterrupt


_SIGNALS = (signal.SIGINT, signal.SIGTERM)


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
        self.exit(EXIT_BAD_INPUT, f"jaxquad: error: {message}\n")


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("jaxquad")
    except metadata.PackageNotFoundError:
        return "unknown"


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The ``jaxquad`` parser: each sub-command's module adds its parser; with ``only``, that
    one's alone (the others listed by name and help, their modules not imported: ``""`` for
    none, as ``jaxquad --help`` needs)."""
    p = _Parser(prog="jaxquad", description="Quadrotor super-twisting SMC batch simulator.")
    p.add_argument("--version", action="version", version=f"jaxquad {_version()}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        if only is None or name == only:
            command_module(name).add_parser(sub)
        else:
            sub.add_parser(name, help=command_help(name))
    return p


def command_help(name: str) -> str:
    """The one-line help of sub-command ``name`` (:data:`HELP`)."""
    return HELP[name]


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


#: Flags ``jaxquad`` answers without a sub-command's module.
_TOP_FLAGS = {"-h", "--help", "--version"}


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
    words = sys.argv[1:] if argv is None else list(argv)
    named = next((w for w in words if not w.startswith("-")), None)
    # only the chosen sub-command's module is imported; --help and --version none
    only = named if named in COMMANDS else ("" if set(words) <= _TOP_FLAGS else None)
    args = build_parser(only).parse_args(argv)
    command = command_module(args.command)
    prepare = getattr(command, "prepare", None)
    if prepare is not None:
        prepare(args)
    try:
        check_out_flag(args)
        return command.run(args)
    except ConfigError as exc:
        print(f"jaxquad: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        raise  # to main (an OSError, but not a file the user named)
    except OSError as exc:  # a file system error the checks could not foresee
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"jaxquad: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
