"""Where a study writes when no ``--out`` is given: ``runs/<kind>/<name>``, a git-ignored
folder beside the checkout's tracked tree, so that a command from the README never touches a
committed report. The committed folders under ``reports/`` are written with an explicit
``--out`` (``make studies``)."""

from __future__ import annotations

import os

#: The root of every study's default output folder (ignored by git).
RUNS = "runs"


def default_folder(kind: str, name: str | None = None) -> str:
    """``runs/<kind>`` or ``runs/<kind>/<name>`` (e.g. ``runs/sweeps/quick``)."""
    return os.path.join(RUNS, kind, *([name] if name else []))
