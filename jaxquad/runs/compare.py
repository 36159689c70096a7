"""``jaxquad compare``'s folder (the spec, its identity and the layout of OUT:
:mod:`jaxquad.studies.compare`): :func:`run_compare` tunes every controller alike on plants
of the population (``OUT/tuned/<controller>/``, tuning folders), flies every flight on the
population at every sample time (``OUT/flights/<label>/``, sweep folders), merges the flights into
``OUT/results.parquet`` (with the outcome columns at the population's tolerances:
:func:`with_outcomes`) and draws the report (:mod:`jaxquad.reports.compare`)."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pandas as pd

from jaxquad.runs.executor import executor_options, session
from jaxquad.runs.folders import default_folder
from jaxquad.spec.sweep import parse_spec
from jaxquad.store.folder import StudyFolder
from jaxquad.store.manifest import PYTHON
from jaxquad.studies.compare import (
    COMPARE_FILES,
    CompareSpec,
    Flight,
    compare_identity,
    tuning_spec,
)


def _tuned_gains(spec: CompareSpec, controller: str, out: str, progress, flags: dict) -> str:
    """``OUT/tuned/<controller>/gains.toml``: a tuning folder, tuned now or (resume) reused
    from a finished run of the same tuning spec, controller and inputs."""
    from jaxquad.runs.tune import run_tuning

    folder = os.path.join(out, "tuned", controller)
    progress(f"{controller}: {spec.tune_path} on the population's plants -> {folder}")
    # no CMA-ES/TPE baselines here: the controllers are compared, not the tuner
    run_tuning(
        tuning_spec(spec, controller),
        out=folder,
        progress=progress,
        baselines=False,
        **flags,
    )
    return os.path.join(folder, "gains.toml")


def _fly(spec: CompareSpec, flight: Flight, gains_file: str | None, out: str, progress, flags):
    """One flight: the population at every sample time under one gain set (a sweep; no
    ``gains_file``: the controller's default gains)."""
    from jaxquad.runs.sweep import run_sweep

    raw = {
        **spec.raw,
        "name": flight.label,
        "controller": flight.controller,
        "grid": {"settings.dt_ctrl": list(spec.dt_ctrl)},
    }
    if gains_file:
        raw["gains_file"] = os.path.abspath(gains_file)
    sweep = parse_spec(raw, spec.path)
    folder = os.path.join(out, "flights", flight.label)
    progress(f"{flight.label}: flying {sweep.n_variants:_} variants")
    df = run_sweep(sweep, out=folder, devices=None, progress=False, report=False, **flags)
    df.insert(0, "gains", flight.gains)
    df.insert(0, "controller", flight.controller)
    df.insert(0, "flight", flight.label)
    return df


def with_outcomes(df: pd.DataFrame, spec: CompareSpec) -> pd.DataFrame:
    """The table with ``outcome``, ``converged``, ``lost`` and ``t_lost``
    (:func:`~jaxquad.sim.convergence.outcome_columns`) judged at the population's
    ``[report]`` tolerances, those the summary counts with (replacing any a flight's sweep
    wrote, and filling them into a table of a run that predates them)."""
    from jaxquad.reports.sweep_outcome import with_outcomes as judged

    stale = [c for c in ("outcome", "converged", "lost", "t_lost") if c in df]
    return judged(df.drop(columns=stale), spec.population.report)


def run_compare(
    spec: CompareSpec,
    out: str | None = None,
    progress=print,
    resume: bool = False,
    force: bool = False,
    naming=None,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    client=None,
) -> pd.DataFrame:
    """Tune, fly and report (module docstring); returns the merged table.

    Args:
        out: output folder (default ``runs/compare``). resume: continue a killed run of
            the same identity (:func:`compare_identity`). force: start over in an OUT holding
            another comparison (only jaxquad's files removed). naming: how errors name the
            folder and flags (:data:`jaxquad.store.manifest.CLI` from the command line).
        executor, workers, scheduler, client: where the flights' sweeps compute their chunks
            (:func:`jaxquad.runs.sweep.run_sweep`); one cluster serves every flight.
    """
    from jaxquad.reports.compare import write_report

    naming = naming or PYTHON
    options = executor_options(executor, workers, scheduler, client, naming)
    # the population's keys, before anything runs: refused when no controller reads them
    pop = spec.population
    dataclasses.replace(
        pop, grid={"settings.controller": np.array(spec.controllers, dtype=object)}
    ).check_inert()
    out = out or default_folder("compare")
    folder = StudyFolder(out, "compare", compare_identity(spec), naming, ("tuned", "flights"))
    flags = {"resume": resume, "force": force, "naming": naming}
    with folder.running(resume, force, list(COMPARE_FILES)):
        if "results.parquet" in folder.files:  # resume of a finished run: redraw only
            df = with_outcomes(pd.read_parquet(folder.path("results.parquet")), spec)
            progress(f"{out}: the table of a finished run of the same spec reused")
        else:
            df = with_outcomes(_tune_and_fly(spec, out, progress, flags, options), spec)
            folder.commit("results.parquet", lambda tmp: df.to_parquet(tmp, index=False))
        with folder.staged() as stage:
            write_report(spec, df, stage)
    return df


def _tune_and_fly(spec: CompareSpec, out: str, progress, flags: dict, options) -> pd.DataFrame:
    """Every controller tuned (or its finished tuning reused), then every flight flown (on
    the executor ``options``, one cluster for them all): the merged table."""
    gains = {c: _tuned_gains(spec, c, out, progress, flags) for c in spec.controllers}
    with session(options) as options:  # the cluster starts once the tunings are done
        fly = {**flags, **options.kwargs()}
        tables = [
            _fly(spec, f, gains[f.controller] if f.tuned else None, out, progress, fly)
            for f in spec.flights
        ]
    return pd.concat(tables, ignore_index=True)
