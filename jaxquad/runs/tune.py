"""``jaxquad tune``'s folder: tune (:func:`jaxquad.tuning.loop.tune`, resumable: the
history and the loop's position committed after every iteration, :class:`FolderStudy`),
compare on held-out plants with the true law (:func:`jaxquad.tuning.heldout.compare`), and
write OUT: ``history.parquet``, ``tune-state.npz``, ``gains.toml`` (:func:`jaxquad.tuning.gains_file.write_gains_toml`), ``tuning.json``
(:mod:`jaxquad.tuning.record`) and the report (``summary.md``, ``convergence.png``,
``sensitivity.png``: :func:`jaxquad.reports.tuning.write_report`)."""

from __future__ import annotations

from jaxquad.runs.folders import default_folder
from jaxquad.spec.tune import TuneSpec, load_tune_spec
from jaxquad.spec.tune_run import apply_flags, run_flags
from jaxquad.store.provenance import package_version
from jaxquad.sweep.progress import Progress
from jaxquad.tuning.gains_file import write_gains_toml
from jaxquad.tuning.heldout import Comparison, compare
from jaxquad.tuning.loop import TuneResult, tune
from jaxquad.tuning.record import load_tuning, save_tuning, tune_identity
from jaxquad.tuning.study import history_table, load_position, save_position


def default_out(spec: TuneSpec) -> str:
    """``runs/tuning/<spec name>`` (:mod:`jaxquad.runs.folders`: never a committed folder)."""
    return default_folder("tuning", spec.sweep.name)


#: What ``jaxquad tune`` writes besides the report: the gains and the run's data (the
#: optimiser's result and the held-out comparison, from which the report is redrawn).
TUNE_FILES = ("gains.toml", "tuning.json")


#: The report's files (:data:`jaxquad.reports.tuning.REPORT_FILES`); ``sensitivity.png``
#: too where the comparison holds the tuned gains' scans (:func:`report_names`).
REPORT_NAMES = ("summary.md", "convergence.png")
SENSITIVITY = "sensitivity.png"
#: Most seeds of every stochastic search (``--seeds``; each one repeats every search).
MAX_SEEDS = 100


def report_names(comparison: Comparison) -> tuple[str, ...]:
    """The report files drawn for ``comparison``: :data:`REPORT_NAMES`, and
    :data:`SENSITIVITY` where it holds the scans."""
    return REPORT_NAMES + ((SENSITIVITY,) if comparison.sensitivity else ())


#: Written after every iteration: the history table and the loop's saved position
#: (:mod:`jaxquad.tuning.study`), from which ``resume`` continues an interrupted tuning.
HISTORY, STATE = "history.parquet", "tune-state.npz"


def run_tuning(
    spec: TuneSpec,
    out: str | None = None,
    progress=print,
    devices: int | None = None,
    report: bool = True,
    baselines: bool | str = "all",
    resume: bool = False,
    force: bool = False,
    naming=None,
    steps: int | None = None,
    plants: int | None = None,
    bar: bool = True,
    method: str | None = None,
    seeds: int = 1,
) -> tuple[TuneResult, Comparison]:
    """Tune, compare on held-out plants with the true law, and write OUT as ``jaxquad tune``
    does: ``history.parquet`` and ``tune-state.npz`` after every iteration, then
    ``gains.toml``, ``tuning.json`` and (``report``) the report (:data:`REPORT_NAMES`), under
    the rules of every study folder (:mod:`jaxquad.store.folder`: lock, manifest, no user
    file touched).

    Args:
        spec: a validated tuning spec (:func:`~jaxquad.spec.tune.load_tune_spec`).
        out: output folder (default ``runs/tuning/<spec name>``), created if missing.
        progress: called with one line per event (None: silent).
        devices: local devices every batch of rollouts is split over (None: all).
        report: also write the summary and the figure (:mod:`jaxquad.reports.tuning`).
        baselines: the derivative-free searches beside random search (:func:`compare`):
            ``"all"`` (or True: CMA-ES at the tuner's budget, 3x, 10x and its wall time, TPE
            at its budget and 3x), ``"cmaes"`` (CMA-ES only) or ``"none"`` (or False).
        resume: continue a tuning of the same identity (:func:`tune_identity`): a finished
            one whose files verify is reused (a missing report is redrawn), an interrupted
            one continues after its last completed iteration, to the result an
            uninterrupted run gives (:mod:`jaxquad.tuning.study`).
        force: start over in an OUT holding another tuning (only jaxquad's files removed).
        naming: how errors name the folder and flags (:data:`jaxquad.store.manifest.CLI`
            from the command line; default the Python arguments).
        steps: iterations in place of ``[tune] steps``; plants: training plants per step in
            place of ``[montecarlo] samples`` (:mod:`jaxquad.spec.tune_run`; either enters
            the identity when it differs from the spec's).
        bar: draw the progress bar with its ETA on stderr (:class:`Progress`).
        method: the search in place of ``[tune] method`` (a ``Method`` value, e.g.
            ``"sep-cmaes"``, ``"gradient"``; it enters the identity when it differs).
        seeds: seeds of every stochastic search (:func:`compare`; in the identity if not 1).

    Returns:
        The optimiser's :class:`TuneResult` and the held-out :class:`Comparison`.
    """
    from jaxquad.store.manifest import CLI, PYTHON

    naming = naming or PYTHON
    flags = run_flags(spec, steps, plants, baselines, cli=naming == CLI, method=method)
    folder = _study_folder(spec, out, flags, _checked_seeds(seeds, naming == CLI), naming)
    outputs = [HISTORY, STATE, *TUNE_FILES, *(REPORT_NAMES + (SENSITIVITY,) if report else ())]
    with folder.running(resume, force, outputs):
        run = (apply_flags(spec, flags), flags.baselines, seeds)
        return _in_folder(folder, run, report, progress, devices, bar)


def _study_folder(spec: TuneSpec, out: str | None, flags, seeds: int, naming):
    """The run's study folder (not yet prepared), after the spec's last check."""
    from jaxquad.store.folder import StudyFolder

    spec.sweep.check_inert()  # before OUT is touched: a key that changes nothing is refused
    identity = tune_identity(spec, flags=flags, seeds=seeds)
    return StudyFolder(out or default_out(spec), "tune", identity, naming)


def _checked_seeds(seeds, cli: bool) -> int:
    """``seeds`` if an integer 1 .. :data:`MAX_SEEDS`, else a ConfigError naming the flag."""
    from jaxquad.errors import ConfigError

    if isinstance(seeds, bool) or not isinstance(seeds, int) or not 1 <= seeds <= MAX_SEEDS:
        raise ConfigError(
            "--seeds" if cli else "seeds=",
            f"value {seeds!r} is out of range; allowed: integer 1 .. {MAX_SEEDS} (seeds of "
            "every stochastic search)",
        )
    return seeds


def _in_folder(folder, run: tuple, report: bool, progress, devices, bar):
    """The run in its prepared folder: a finished tuning reused, else tuned (resumed from
    its saved position where there is one) and compared; the report drawn if missing.
    ``run``: (the spec with the run flags applied, the baselines, the seeds)."""
    spec, baselines, seeds = run
    reused = all(name in folder.files for name in TUNE_FILES)
    if reused:
        result, comparison = load_tuning(folder.path("tuning.json"))
        if progress:
            progress(f"{folder.out}: a finished tuning of the same spec reused")
    else:
        study = FolderStudy(folder, spec, progress, bar)
        result, comparison = _tune_and_compare(spec, folder, study, devices, baselines, seeds)
    if report and not (reused and all(n in folder.files for n in report_names(comparison))):
        from jaxquad.reports.tuning import write_report

        with folder.staged() as stage:
            write_report(spec, result, comparison, stage)
    return result, comparison


class FolderStudy:
    """The tuner's ``study`` (:func:`jaxquad.tuning.loop.tune`) in a study folder: restores
    the position an interrupted run saved (``tune-state.npz``, if the folder verified it),
    and after every iteration commits the position and ``history.parquet`` (each recorded
    in the manifest before it appears) and advances the progress bar."""

    def __init__(self, folder, spec: TuneSpec, progress, bar: bool):
        self.folder, self.spec, self.say = folder, spec, progress
        self.bar = Progress(spec.options.steps, enabled=bar, unit="iterations")
        # the tuner's lines around the bar (cleared and redrawn on a terminal)
        self.progress = None if progress is None else (lambda line: self.bar.note(line, progress))

    def restore(self, templates: dict, make_search, game):
        """The saved position, or None (none, or not this folder's)."""
        if STATE not in self.folder.files:
            return None
        at = load_position(self.folder.path(STATE), templates, make_search, game)
        self.bar.done = self.bar.start_done = at.next
        return at

    def record(self, at, game) -> None:
        """Commit the position and the history after an iteration; the bar to its count."""
        self.folder.commit(STATE, lambda tmp: save_position(tmp, at, game))
        table = history_table(self.spec.keys, at)
        self.folder.commit(HISTORY, lambda tmp: table.to_parquet(tmp, index=False))
        self.bar.advance(max(at.next - self.bar.done, 0))
        if at.done and self.bar.done < self.bar.total:  # an early stop: the line as it ends
            self.bar.show()
        if at.done or at.next >= self.spec.options.steps:
            self.bar.close()


def _tune_and_compare(spec: TuneSpec, folder, study: FolderStudy, devices, baselines, seeds=1):
    """Tune (resumable: ``study``), commit ``gains.toml``, compare on the held-out plants,
    commit ``tuning.json``; returns the result and the comparison."""
    progress = study.progress
    try:
        result = tune(spec, progress=progress, devices=devices, study=study)
    finally:
        study.bar.close()
    tuned_for = {
        "controller": spec.settings.controller,
        "reference": spec.settings.reference,
        "spec": spec.sweep.path,
        "jaxquad": package_version("jaxquad"),
    }
    if spec.settings.position:  # which outer loop flew the tuning
        tuned_for["outer"] = spec.settings.outer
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
    # seeds only when asked for: a stand-in comparison (the folder's tests) need not take it
    more = {"seeds": seeds} if seeds != 1 else {}
    comparison = compare(
        spec, result, devices=devices, baselines=baselines, progress=progress, **more
    )
    folder.commit("tuning.json", lambda tmp: save_tuning(tmp, result, comparison))
    return result, comparison


def tuning(path: str, **kwargs) -> tuple[TuneResult, Comparison]:
    """Load the tuning spec at ``path`` and :func:`run_tuning` it (keyword arguments as there)."""
    return run_tuning(load_tune_spec(path), **kwargs)
