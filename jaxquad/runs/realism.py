"""``jaxquad report realism``'s folder: the wind study on every configuration, rotor faults,
payload (the studies: :mod:`jaxquad.studies.realism`, :mod:`jaxquad.studies.realism_faults`;
the tables: :mod:`jaxquad.studies.realism_tables`; the report: :mod:`jaxquad.reports.realism`).

Writes to the output folder (default ``reports/realism/``):

* one sweep folder per configuration (``<airframe>_<reference>_<controller>/``: results,
  summary.md, the heatmaps over mean wind x latency, the failure map);
* ``boundary.png`` and ``boundary.csv``: per configuration and wind condition, the smallest
  latency at which half of the plants do not converge, with its interval (the latencies whose
  cells' 95 % Wilson intervals contain 50 %); ``cells.csv``: every cell's count of plants
  not converged, its n and Wilson interval; ``effects.csv`` and ``ranking.csv``: the main
  effects and the largest against the next, ``aero.csv``: with aerodynamics against without,
  each paired over the plants (:mod:`jaxquad.studies.realism_paired`); ``gust.csv`` and
  ``gust_paired.csv``; ``outer.csv``: the default outer loop against the others
  (:mod:`jaxquad.studies.realism_outer`);
* ``faults.png``, ``faults.csv``: one rotor's thrust cut at t_f, first channel out of bounds
  and time to failure; ``payload.png``, ``payload.csv``: the pick-up and drop transients
  (each on every vehicle of :data:`jaxquad.studies.realism_faults.VEHICLES`);
* ``README.md``: what ran, the tables and the sentences computed from them.

The folder is a study folder (:mod:`jaxquad.store.folder`): locked, its top-level files
recorded in its manifest (identity: :func:`jaxquad.studies.realism.realism_identity`), the
sweep folders under the same rules; ``resume`` continues a killed run (finished sweeps
merged again, the rest redrawn), ``force`` starts over.
"""

from __future__ import annotations

import os

import pandas as pd

from jaxquad.runs import realism_pool
from jaxquad.runs.executor import LOCAL, Executor, executor_options, session
from jaxquad.runs.sweep import run_sweep
from jaxquad.spec.sweep import parse_spec
from jaxquad.store.folder import StudyFolder
from jaxquad.store.manifest import PYTHON
from jaxquad.studies import realism, realism_faults
from jaxquad.studies.realism import SPEC, TUNED_GAINS, configurations
from jaxquad.studies.realism_tables import not_converged


def wind_runs(
    out: str,
    spec_path: str = SPEC,
    tuned_gains: str | None = TUNED_GAINS,
    progress=print,
    resume: bool = False,
    force: bool = False,
    naming=None,
    options: Executor = LOCAL,
) -> pd.DataFrame:
    """Run every configuration of :func:`~jaxquad.studies.realism.configurations` into
    ``out/<name>/``, each a sweep folder (``resume``, ``force``, ``naming``: as
    :func:`~jaxquad.runs.sweep.run_sweep`; ``options``: where their chunks are computed,
    :func:`jaxquad.runs.executor.executor_options`, one cluster for every configuration).
    In this process's executor the configurations are flown on every core, in groups that
    share compiled programs (:mod:`jaxquad.runs.realism_pool`).

    Returns:
        every flight of every configuration, one row each: the sweep's columns, the
        configuration's (:meth:`~jaxquad.studies.realism.Configuration.labels`),
        ``not_converged``, ``folder``, ``tolerance`` and ``position_tolerance``.
    """
    configs = configurations(spec_path, tuned_gains)
    with session(options) as options:
        if options.dask:  # the cluster computes the chunks: one configuration at a time
            tables = [
                _wind_run(config, out, spec_path, progress, resume, force, naming, options)
                for config in configs
            ]
        else:  # every core: groups of configurations that share compiled programs
            args = (out, spec_path, _quiet, resume, force, naming, options)
            tables = realism_pool.fly(_wind_run, configs, spec_path, args, progress)
    return pd.concat(tables, ignore_index=True)


def _quiet(message: str) -> None:
    """The progress of a configuration flown in a worker (the parent says what finished)."""


def _wind_run(config, out, spec_path, progress, resume, force, naming, options) -> pd.DataFrame:
    """One configuration's sweep (``out/<name>/``) and its table with the labels of
    :func:`wind_runs`."""
    spec = parse_spec(config.raw, spec_path)
    progress(f"wind study: {config.name}")
    df = run_sweep(
        spec,
        out=os.path.join(out, config.name),
        resume=resume,
        force=force,
        progress=False,
        **({"naming": naming} if naming else {}),
        **options.kwargs(),
    )
    return df.assign(
        **config.labels(),
        not_converged=not_converged(df, spec.report.tolerance, spec.report.position_tolerance),
        folder=config.name,
        tolerance=spec.report.tolerance,
        position_tolerance=spec.report.position_tolerance,
    )


def fault_and_payload_runs(progress=print) -> tuple:
    """The rotor-fault and payload studies on every vehicle of
    :data:`~jaxquad.studies.realism_faults.VEHICLES`: (faults, their trajectories, payload,
    their trajectories), the tables concatenated, the trajectories' keys led by the vehicle."""
    faults, fault_trajs, payload, payload_trajs = [], {}, [], {}
    for vehicle in realism_faults.VEHICLES:
        progress(f"rotor faults: {vehicle}")
        table, trajs = realism_faults.rotor_faults(vehicle)
        faults.append(table)
        fault_trajs.update(trajs)
        progress(f"payload steps: {vehicle}")
        table, trajs = realism_faults.payload_steps(vehicle)
        payload.append(table)
        payload_trajs.update(trajs)
    return (
        pd.concat(faults, ignore_index=True),
        fault_trajs,
        pd.concat(payload, ignore_index=True),
        payload_trajs,
    )


def write_realism_report(
    out: str = "reports/realism",
    progress=print,
    resume: bool = False,
    force: bool = False,
    naming=None,
    spec_path: str = realism.SPEC,
    tuned_gains: str | None = None,
    executor: str = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    client=None,
) -> str:
    """Run the studies of :mod:`jaxquad.studies.realism` and write the report; returns the
    README's path.

    Args:
        resume: continue a killed run of the same inputs
            (:func:`jaxquad.studies.realism.realism_identity`).
        force: start over in an OUT holding another run (only jaxquad's files removed).
        naming: how errors name the folder and flags. spec_path, tuned_gains: the wind
            study's spec and the tuned gains (default ``realism.TUNED_GAINS``).
        executor, workers, scheduler, client: where the wind study's sweeps compute their
            chunks (:func:`jaxquad.runs.sweep.run_sweep`); one cluster serves them all (the
            fault and payload studies run in this process).
    """
    from jaxquad.reports.realism import REALISM_FILES, write_files

    naming = naming or PYTHON
    options = executor_options(executor, workers, scheduler, client, naming)
    gains = realism.TUNED_GAINS if tuned_gains is None else tuned_gains
    runs = realism.configurations(spec_path, gains)
    folder = StudyFolder(
        out,
        "realism",
        realism.realism_identity(spec_path, gains),
        naming,
        tuple(config.name for config in runs),
    )
    with folder.running(resume, force, list(REALISM_FILES)):
        flights = wind_runs(out, spec_path, gains, progress, resume, force, naming, options=options)
        studies = fault_and_payload_runs(progress)
        with folder.staged() as stage:
            write_files(stage, flights, *studies, spec_path=spec_path)
    return folder.path("README.md")
