"""``jaxquad report realism``'s folder: wind x sensor delay for every controller, rotor faults,
payload (the studies: :mod:`jaxquad.studies.realism`; the report: :mod:`jaxquad.reports.realism`).

Writes to the output folder (default ``reports/realism/``):

* one sweep folder per configuration (``wind_delay_<name>/``: results, summary.md, the
  ITAE and chattering heatmaps over turbulence x latency, the failure map);
* ``boundary.png`` and ``boundary.csv``: per turbulence intensity, the smallest latency at
  which half of the plants do not converge, one line per configuration;
* ``faults.png``, ``faults.csv``: one rotor's thrust cut at t_f, first channel out of bounds
  and time to failure; ``payload.png``, ``payload.csv``: the pick-up and drop transients;
* ``README.md``: what ran and the tables.

The folder is a study folder (:mod:`jaxquad.store.folder`): locked, its top-level files
recorded in its manifest (identity: the spec's content, the tuned gains file's, jaxquad's
version), the sweep folders under the same rules; ``resume`` continues a killed run (finished
sweeps merged again, the rest redrawn), ``force`` starts over.
"""

from __future__ import annotations

import os

import pandas as pd

from jaxquad.runs.sweep import run_sweep
from jaxquad.spec.sweep import parse_spec
from jaxquad.store.folder import StudyFolder
from jaxquad.store.manifest import PYTHON
from jaxquad.studies import realism
from jaxquad.studies.realism import SPEC, TUNED_GAINS, configurations, not_converged


def wind_delay(
    out: str,
    spec_path: str = SPEC,
    tuned_gains: str | None = TUNED_GAINS,
    progress=print,
    resume: bool = False,
    force: bool = False,
    naming=None,
) -> dict[str, pd.DataFrame]:
    """Run every configuration of :func:`~jaxquad.studies.realism.configurations` into ``out/<spec name>/``, each a
    sweep folder (``resume``, ``force``, ``naming``: as :func:`~jaxquad.runs.sweep.run_sweep`).

    Returns:
        label -> the sweep's results table (one row per variant).
    """
    tables = {}
    for label, raw in configurations(spec_path, tuned_gains).items():
        spec = parse_spec(raw, spec_path)
        progress(f"wind x delay: {label}")
        df = run_sweep(
            spec,
            out=os.path.join(out, raw["name"]),
            resume=resume,
            force=force,
            progress=False,
            **({"naming": naming} if naming else {}),
        )
        tables[label] = df.assign(
            not_converged=not_converged(df, spec.report.tolerance, spec.report.position_tolerance),
            folder=raw["name"],
            tolerance=spec.report.tolerance,
            position_tolerance=spec.report.position_tolerance,
        )
    return tables


def write_realism_report(
    out: str = "reports/realism",
    progress=print,
    resume: bool = False,
    force: bool = False,
    naming=None,
    spec_path: str = realism.SPEC,
    tuned_gains: str | None = None,
) -> str:
    """Run the studies of :mod:`jaxquad.studies.realism` and write the report; returns the
    README's path.

    Args:
        resume: continue a killed run of the same inputs
            (:func:`jaxquad.studies.realism.realism_identity`).
        force: start over in an OUT holding another run (only jaxquad's files removed).
        naming: how errors name the folder and flags. spec_path, tuned_gains: the wind x
            delay spec and the tuned gains (default ``realism.TUNED_GAINS``).
    """
    from jaxquad.reports.realism import REALISM_FILES, write_files

    naming = naming or PYTHON
    gains = realism.TUNED_GAINS if tuned_gains is None else tuned_gains
    runs = realism.configurations(spec_path, gains)
    folder = StudyFolder(
        out,
        "realism",
        realism.realism_identity(spec_path, gains),
        naming,
        tuple(raw["name"] for raw in runs.values()),
    )
    with folder.running(resume, force, list(REALISM_FILES)):
        tables = wind_delay(
            out,
            spec_path,
            gains,
            progress=progress,
            resume=resume,
            force=force,
            naming=naming,
        )
        boundary, overall = realism.failure_boundary(tables)
        progress("rotor faults")
        faults, fault_trajs = realism.rotor_faults()
        progress("payload steps")
        payload, payload_trajs = realism.payload_steps()
        with folder.staged() as stage:
            write_files(
                stage, tables, boundary, overall, faults, fault_trajs, payload, payload_trajs
            )
    return folder.path("README.md")
