"""Where a sweep's chunks are computed: ``"local"``, in this process (the default), or
``"dask"``, each planned chunk a task on a Dask cluster (:mod:`jaxquad.runs.dask_executor`).

This module checks the options and opens the cluster; it never imports dask itself, so the
in-process runner works without it installed (dask and distributed are the optional extra
``jaxquad[dask]``). Every check runs before anything is computed and names the argument (the
CLI's flag, or the Python keyword) and its allowed values.
"""

from __future__ import annotations

import contextlib
import importlib.util
from dataclasses import dataclass
from typing import Any

from jaxquad.errors import ConfigError
from jaxquad.store.manifest import PYTHON, Naming

#: The executors, in the order the errors list them.
EXECUTORS = ("local", "dask")
INSTALL = "pip install 'jaxquad[dask]'"


@dataclass(frozen=True)
class Executor:
    """Validated executor options (:func:`executor_options`).

    Attributes:
        name: ``"local"`` or ``"dask"``. workers: worker processes of a local cluster
            started for the run (one thread each). scheduler: address of a running Dask
            scheduler (``tcp://HOST:8786``). client: a ``dask.distributed.Client`` the caller
            opened (and closes). At most one of the three is set, and only for ``"dask"``;
            none set: a local cluster of one worker per core.
    """

    name: str = "local"
    workers: int | None = None
    scheduler: str | None = None
    client: Any = None

    @property
    def dask(self) -> bool:
        return self.name == "dask"

    def kwargs(self) -> dict:
        """The keyword arguments of :func:`jaxquad.runs.sweep.run_sweep` that select it."""
        return {
            "executor": self.name,
            "workers": self.workers,
            "scheduler": self.scheduler,
            "client": self.client,
        }


LOCAL = Executor()


def executor_options(
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    naming: Naming = PYTHON,
) -> Executor:
    """Check the options (names in errors as ``naming`` gives them: CLI flags or keywords).

    Raises:
        ConfigError: an unknown executor; ``workers`` below 1; more than one of workers,
            scheduler and client; any of them without ``executor="dask"``; or dask asked for
            without dask and distributed installed.
    """
    flag = _flags(naming)
    if executor not in EXECUTORS:
        raise ConfigError(
            flag["executor"], f"unknown executor {executor!r}; allowed: {', '.join(EXECUTORS)}"
        )
    given = [
        name
        for name, value in (("workers", workers), ("scheduler", scheduler), ("client", client))
        if value is not None
    ]
    if given and executor != "dask":
        raise ConfigError(
            flag[given[0]],
            f"only with {flag['executor']} dask (the {executor} executor runs in this process)",
        )
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)):
        raise ConfigError(flag["workers"], f"{workers!r} is not an integer; allowed: >= 1")
    if workers is not None and workers < 1:
        raise ConfigError(flag["workers"], f"value {workers} is out of range; allowed: >= 1")
    if len(given) > 1:
        raise ConfigError(
            flag[given[0]],
            f"give one of {flag['workers']} N (start a local cluster), {flag['scheduler']} "
            f"ADDRESS (use a running one){'' if _cli(naming) else ', client (an open Client)'}; "
            f"not {' and '.join(flag[g] for g in given)}",
        )
    if scheduler is not None and not str(scheduler).strip():
        raise ConfigError(flag["scheduler"], "empty address; allowed: HOST:PORT or tcp://HOST:PORT")
    if executor == "dask" and client is None and not dask_installed():
        raise ConfigError(
            flag["executor"], f"dask needs the packages dask and distributed: {INSTALL}"
        )
    return Executor(executor, workers, scheduler, client)


def dask_installed() -> bool:
    """Whether dask and distributed can be imported (found, not imported)."""
    try:
        return all(importlib.util.find_spec(m) is not None for m in ("dask", "distributed"))
    except (ImportError, ValueError):  # a module set to None in sys.modules: blocked
        return False


def _flags(naming: Naming) -> dict:
    """How errors name each option: ``--workers`` on the command line, ``workers`` in Python."""
    cli = _cli(naming)
    return {k: f"--{k}" if cli else k for k in ("executor", "workers", "scheduler", "client")}


def _cli(naming: Naming) -> bool:
    """Whether errors name the command line's flags (:data:`jaxquad.store.manifest.CLI`)."""
    return naming.out.startswith("--")


@contextlib.contextmanager
def session(options: Executor):
    """One cluster for a whole study (a comparison's or the realism report's sweeps): yields
    the options with ``client`` set to an open Client (a local cluster of ``workers``, or the
    one at ``scheduler``; closed on exit), or the options unchanged when there is nothing to
    open (the local executor, or a client the caller passed)."""
    if not options.dask or options.client is not None:
        yield options
        return
    from jaxquad.runs.dask_executor import open_client

    with open_client(options.workers, options.scheduler) as client:
        yield Executor("dask", client=client)


__all__ = ["EXECUTORS", "Executor", "LOCAL", "executor_options", "session", "dask_installed"]
