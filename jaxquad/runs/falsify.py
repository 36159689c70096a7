"""``jaxquad falsify``'s folder: :func:`run_falsify` runs
:func:`jaxquad.studies.falsify.falsify` and writes its table as ``OUT/worst.parquet`` with
``OUT/summary.md`` and the worst variant's trajectory (:mod:`jaxquad.reports.falsify`) in a
study folder (:mod:`jaxquad.store.folder`): with ``resume``, a ``worst.parquet`` of the same
spec, methods and inputs is reused and the report redrawn.
"""

from __future__ import annotations

import pandas as pd

from jaxquad.runs.folders import default_folder
from jaxquad.studies.falsify import falsify
from jaxquad.studies.falsify_spec import METHODS, FalsifySpec, falsify_identity

#: What :func:`run_falsify` writes in OUT.
FALSIFY_FILES = ("worst.parquet", "summary.md", "worst.png")


def default_out(spec: FalsifySpec) -> str:
    """``runs/falsify/<spec name>`` (:mod:`jaxquad.runs.folders`: never a committed folder)."""
    return default_folder("falsify", spec.name)


def run_falsify(
    spec: FalsifySpec,
    out: str | None = None,
    methods=METHODS,
    progress=print,
    resume: bool = False,
    force: bool = False,
    naming=None,
) -> pd.DataFrame:
    """Falsify and write OUT as ``jaxquad falsify`` does (module docstring); returns the
    table of ``worst.parquet``.

    Args:
        out: output folder (default ``runs/falsify/<name>``). resume: reuse the table of a
            finished run of the same identity (:func:`falsify_identity`) and redraw the
            report. force: start over in an OUT holding another run (only jaxquad's files
            removed). naming: how errors name the folder and flags.
    """
    from jaxquad.reports.falsify import draw_report
    from jaxquad.store.folder import StudyFolder
    from jaxquad.store.manifest import PYTHON

    methods = list(methods)
    spec.sweep.check_inert()  # before OUT is touched: a box key that changes nothing
    out = out or default_out(spec)
    folder = StudyFolder(out, "falsify", falsify_identity(spec, methods), naming or PYTHON)
    with folder.running(resume, force, list(FALSIFY_FILES)):
        if "worst.parquet" in folder.files:
            df = pd.read_parquet(folder.path("worst.parquet"))
            progress(f"{out}: the table of a finished run of the same spec reused")
        else:
            df = falsify(spec, methods, progress=progress)
            folder.commit("worst.parquet", lambda tmp: df.to_parquet(tmp, index=False))
        with folder.staged() as stage:
            draw_report(spec, df, stage)
    return df
