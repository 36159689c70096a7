"""``jaxquad tune``'s folder: tune (:func:`jaxquad.tuning.loop.tune`), compare on held-out
plants with the true law (:func:`jaxquad.tuning.heldout.compare`), and write OUT:
``gains.toml`` (:func:`jaxquad.tuning.gains_file.write_gains_toml`), ``tuning.json``
(:mod:`jaxquad.tuning.record`) and the report (``summary.md``, ``convergence.png``:
:func:`jaxquad.reports.tuning.write_report`)."""

from __future__ import annotations

import os

from jaxquad.spec.tune import TuneSpec, load_tune_spec
from jaxquad.store.provenance import package_version
from jaxquad.tuning.gains_file import write_gains_toml
from jaxquad.tuning.heldout import Comparison, compare
from jaxquad.tuning.loop import TuneResult, tune
from jaxquad.tuning.record import load_tuning, save_tuning, tune_identity


def default_out(spec: TuneSpec) -> str:
    """``reports/tuning/<spec name>``."""
    return os.path.join("reports", "tuning", spec.sweep.name)


#: What ``jaxquad tune`` writes besides the report: the gains and the run's data (the
#: optimiser's result and the held-out comparison, from which the report is redrawn).
TUNE_FILES = ("gains.toml", "tuning.json")


#: The report's files (:data:`jaxquad.reports.tuning.REPORT_FILES`).
REPORT_NAMES = ("summary.md", "convergence.png")


def run_tuning(
    spec: TuneSpec,
    out: str | None = None,
    progress=print,
    devices: int | None = None,
    report: bool = True,
    baselines: bool = True,
    resume: bool = False,
    force: bool = False,
    naming=None,
) -> tuple[TuneResult, Comparison]:
    """Tune, compare on held-out plants with the true law, and write OUT as ``jaxquad tune``
    does: ``gains.toml``, ``tuning.json`` and (``report``) ``summary.md`` and
    ``convergence.png``, under the rules of every study folder (:mod:`jaxquad.store.folder`:
    lock, manifest, no user file touched).

    Args:
        spec: a validated tuning spec (:func:`~jaxquad.spec.tune.load_tune_spec`).
        out: output folder (default ``reports/tuning/<spec name>``), created if missing.
        progress: called with one line per event (None: silent).
        devices: local devices every batch of rollouts is split over (None: all).
        report: also write the summary and the figure (:mod:`jaxquad.reports.tuning`).
        baselines: also run CMA-ES and TPE at the tuner's budget and at 10x
            (:func:`compare`).
        resume: reuse a finished tuning of the same identity (:func:`tune_identity`) whose
            files verify (a missing report is redrawn); anything less is tuned again.
        force: start over in an OUT holding another tuning (only jaxquad's files removed).
        naming: how errors name the folder and flags (:data:`jaxquad.store.manifest.CLI`
            from the command line; default the Python arguments).

    Returns:
        The optimiser's :class:`TuneResult` and the held-out :class:`Comparison`.
    """
    from jaxquad.store.folder import StudyFolder
    from jaxquad.store.manifest import PYTHON

    spec.sweep.check_inert()  # before OUT is touched: a key that changes nothing is refused
    out = out or default_out(spec)
    say = progress or (lambda line: None)
    folder = StudyFolder(out, "tune", tune_identity(spec, baselines), naming or PYTHON)
    outputs = [*TUNE_FILES, *(REPORT_NAMES if report else ())]
    with folder.running(resume, force, outputs):
        reused = all(name in folder.files for name in TUNE_FILES)
        if reused:
            result, comparison = load_tuning(folder.path("tuning.json"))
            say(f"{out}: a finished tuning of the same spec reused")
        else:
            result, comparison = _tune_and_compare(spec, folder, progress, devices, baselines)
        if report and not (reused and all(n in folder.files for n in REPORT_NAMES)):
            from jaxquad.reports.tuning import write_report

            with folder.staged() as stage:
                write_report(spec, result, comparison, stage)
    return result, comparison


def _tune_and_compare(spec: TuneSpec, folder, progress, devices, baselines: bool):
    """Tune, commit ``gains.toml``, compare on the held-out plants, commit ``tuning.json``;
    returns the result and the comparison."""
    result = tune(spec, progress=progress, devices=devices)
    tuned_for = {
        "controller": spec.settings.controller,
        "reference": spec.settings.reference,
        "spec": spec.sweep.path,
        "jaxquad": package_version("jaxquad"),
    }
    if spec.sweep.vehicle != "paper":  # off the default only: the paper's files read as before
        tuned_for["vehicle"] = spec.sweep.vehicle
    folder.commit(
        "gains.toml",
        lambda tmp: write_gains_toml(
            result.keys,
            result.gains,
            tmp,
            spec.sweep.base,
            tuned_for,
            controller=spec.settings.controller,
        ),
    )
    comparison = compare(spec, result, devices=devices, baselines=baselines, progress=progress)
    folder.commit("tuning.json", lambda tmp: save_tuning(tmp, result, comparison))
    return result, comparison


def tuning(path: str, **kwargs) -> tuple[TuneResult, Comparison]:
    """Load the tuning spec at ``path`` and :func:`run_tuning` it (keyword arguments as there)."""
    return run_tuning(load_tune_spec(path), **kwargs)
