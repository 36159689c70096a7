"""What a study folder's manifest records and how errors name the folder: the format marker,
the keys a resume must match, :class:`Naming` (the CLI's flags or the Python arguments), the
identity's fingerprint (:func:`digest`), and the one error naming every file in the way."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shlex
import time
from dataclasses import dataclass

from jaxquad.store.io import StoreError, sha256_file

MANIFEST = "manifest.json"
FORMAT = "jaxquad-study/1"
STAGING = ".jaxquad-staging-"
STAGING_RE = re.compile(r"^\.jaxquad-staging-\d+$")
TEMPORARY_RE = re.compile(r"^(.+)\.tmp-\d+$")
#: What a resume must match in a study's identity (its name and path may differ).
MATCH = ("spec_sha256", "jaxquad")


@dataclass(frozen=True)
class Naming:
    """How errors name the output folder and the two flags: the CLI's flags or the Python
    API's keyword arguments."""

    out: str
    resume: str
    force: str


PYTHON = Naming("out", "resume=True", "force=True")
CLI = Naming("--out", "--resume", "--force")


def digest(*parts) -> str:
    """sha256 of the canonical JSON of ``parts`` (an identity's fingerprint)."""
    text = json.dumps(parts, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def file_sha256(path: str | None) -> str | None:
    """sha256 of an input file, or None where there is none."""
    return sha256_file(path) if path and os.path.isfile(path) else None


def aside_name(path: str) -> str:
    """A free name beside ``path`` that says it was unreadable."""
    base = f"{path}.unreadable-{time.strftime('%Y%m%d-%H%M%S')}"
    aside, k = base, 1
    while os.path.exists(aside):
        aside, k = f"{base}-{k}", k + 1
    return aside


def blocked_error(out: str, n: Naming, blockers: list[tuple[str, str]]) -> StoreError:
    """One error naming every file in the way (each once, with its first reason), with one
    line that moves them aside."""
    blockers = list({p: (p, why) for p, why in reversed(blockers)}.values())[::-1]
    aside = f"{out.rstrip(os.sep)}.moved-aside"
    paths = [p for p, _ in blockers]
    mv = f"mkdir -p {shlex.quote(aside)} && mv {' '.join(map(shlex.quote, paths))} " + (
        f"{shlex.quote(aside)}/"
    )
    if len(blockers) == 1:
        path, why = blockers[0]
        what = (
            f"{path} was changed since jaxquad wrote it"
            if why.startswith("changed")
            else f"{path} exists and jaxquad cannot verify that it wrote it ({why})"
        )
        return StoreError(
            n.out,
            f"{what}; jaxquad will not overwrite or delete it: move it away ({mv}) or "
            f"use another {n.out}",
        )
    listing = ", ".join(f"{p} ({why})" for p, why in blockers)
    return StoreError(
        n.out,
        f"{len(blockers)} files in the way that jaxquad cannot verify it wrote: {listing}; "
        f"jaxquad will not overwrite or delete them: move them away ({mv}) or use "
        f"another {n.out}",
    )
