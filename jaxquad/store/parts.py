"""The output folder of a sweep, and the rules by which jaxquad touches it.

Layout of ``OUT``::

    OUT/.jaxquad.lock              advisory lock held for the duration of a run (pid, host)
    OUT/manifest.json              format marker, spec identity, the plan of every part, and
                                   the sha256 of every file the run wrote
    OUT/parts/part-00000.parquet   one per chunk of the plan
    OUT/parts/part-00000.json      its record: variant range, row count, sha256 of the part
    OUT/results.parquet            the merged table, one row per variant
    OUT/summary.md, *.png, ...     the report

The rules are every study folder's (:mod:`jaxquad.store.folder`: the lock, files recorded
in the manifest before they appear, nothing removed that jaxquad cannot prove it wrote, every
blocker in one error), plus the parts: a part whose record (``part-N.json``, written before
the part is renamed into place) carries jaxquad's format marker is jaxquad's, even without a
manifest; a part file without one blocks the run. A part is merged only when its record, its
sha256 and its variant column all match the plan; the merged table must hold exactly one row
per variant before it replaces ``results.parquet``. Without a manifest (deleted), a
``results.parquet`` equal to the merge of the verified parts is recognised as jaxquad's.

The manifest keeps the layout of ``jaxquad-sweep/2`` (the identity's keys at its top level),
with ``pending`` only while a file is being renamed into place.
"""

from __future__ import annotations

import hashlib
import json
import os
import re

import numpy as np
import pandas as pd

from jaxquad.store.folder import StudyFolder
from jaxquad.store.io import (
    StoreError,
    atomic_write,
    io_error,
    remove_quietly,
    sha256_file,
    write_json,
)
from jaxquad.store.manifest import PYTHON, Naming

FORMAT = "jaxquad-sweep/2"
PART_FORMAT = "jaxquad-part/1"
MANIFEST = "manifest.json"
RESULTS = "results.parquet"
#: What a resume must match (the spec's name and path may differ: same content, same run).
IDENTITY = ("spec_sha256", "variants", "chunk", "chunks", "plan_sha256")
_PART_TMP = re.compile(r"^part-\d{5,}\.(parquet|json)\.tmp-\d+$")


def variants_digest(variants: np.ndarray) -> str:
    """sha256 of a part's variant indices (int64, in plan order)."""
    return hashlib.sha256(np.asarray(variants, np.int64).tobytes()).hexdigest()


def part_name(i: int) -> str:
    """File name of part ``i`` of the plan (``part-00003.parquet``)."""
    return f"part-{i:05d}.parquet"


class Store(StudyFolder):
    """One sweep's output folder: manifest, parts, records, verification, safe clean-up.

    Args:
        out: the folder. identity: the run's description for the manifest (spec name and
            sha256, variants, chunk, chunks, seed, spec path); a resume must match its
            :data:`IDENTITY` keys. plan: the variant indices of every part (int arrays).
        naming: how errors name the folder and the flags.
    """

    format = FORMAT
    word = "parts"

    def __init__(self, out: str, identity: dict, plan: list[np.ndarray], naming: Naming = PYTHON):
        digest = hashlib.sha256()
        for v in plan:
            digest.update(variants_digest(v).encode())
        super().__init__(
            out, "sweep", {**identity, "plan_sha256": digest.hexdigest()}, naming, ("parts",)
        )
        self.plan = plan
        self.parts = os.path.join(out, "parts")
        self.parts_sha: dict = {}
        # the hashes the manifest recorded at the last merge (a resume verifies against them)
        self.merged_sha: dict = {}

    # ------------------------------------------------------------------ paths
    def part(self, i: int) -> str:
        """Path of part i's table."""
        return os.path.join(self.parts, part_name(i))

    def record(self, i: int) -> str:
        """Path of part i's record (``part-NNNNN.json``)."""
        return os.path.join(self.parts, f"part-{i:05d}.json")

    # ------------------------------------------------------------------ manifest
    def manifest(self) -> dict:
        """Format, identity, the plan of every part (with its sha256 where merged), the files
        the run wrote (name -> sha256) and those being renamed into place."""
        parts = [
            {
                "file": f"parts/{part_name(i)}",
                "first": int(v.min()),
                "last": int(v.max()),
                "rows": len(v),
                "variants_sha256": variants_digest(v),
                "sha256": self.parts_sha.get(i),
            }
            for i, v in enumerate(self.plan)
        ]
        files = dict(sorted(self.files.items()))  # in name order, as a resume lists them
        out = {"format": FORMAT, **self.identity, "parts": parts, "files": files}
        if self.pending:
            out["pending"] = dict(sorted(self.pending.items()))
        return out

    def old_identity(self, old: dict) -> dict:
        return old

    def matches(self, old: dict) -> bool:
        return all(old.get(k) == self.identity.get(k) for k in IDENTITY)

    # ------------------------------------------------------------------ parts
    def read_record(self, i: int) -> dict | None:
        """Part i's record if it is jaxquad's (any spec), else None."""
        try:
            with open(self.record(i)) as fh:
                rec = json.load(fh)
        except (OSError, ValueError):
            return None
        return rec if isinstance(rec, dict) and rec.get("format") == PART_FORMAT else None

    def verify_part(self, i: int) -> str | None:
        """None if part i is exactly what this plan needs, else why not (one phrase)."""
        if not os.path.exists(self.part(i)):
            return "missing"
        rec = self.read_record(i)
        if rec is None:
            return "no record"
        want = self.plan[i]
        if (
            rec.get("spec_sha256") != self.identity["spec_sha256"]
            or rec.get("part") != i
            or rec.get("rows") != len(want)
            or rec.get("variants_sha256") != variants_digest(want)
        ):
            return "its record belongs to another plan"
        sha = sha256_file(self.part(i))
        if sha != rec.get("sha256"):
            return "checksum mismatch (the file changed after it was written)"
        if i in self.merged_sha and sha != self.merged_sha[i]:
            return (
                "checksum mismatch against the manifest (the part and its record changed "
                "after they were merged)"
            )
        return None

    def write_part(self, i: int, df: pd.DataFrame) -> None:
        """Write part i: table to a temporary name, record (with its sha256), then rename."""
        v = self.plan[i]
        self.merged_sha.pop(i, None)  # flown again: verified against its new record

        def write(tmp):
            df.to_parquet(tmp, index=False)
            write_json(
                self.record(i),
                {
                    "format": PART_FORMAT,
                    "part": i,
                    "spec_sha256": self.identity["spec_sha256"],
                    "first": int(v.min()),
                    "last": int(v.max()),
                    "rows": len(v),
                    "variants_sha256": variants_digest(v),
                    "sha256": sha256_file(tmp),
                },
            )

        atomic_write(self.part(i), write)

    def read_part(self, i: int) -> pd.DataFrame:
        """Part i as a table, refused unless its variant column is exactly the plan's."""
        df = pd.read_parquet(self.part(i))
        if not np.array_equal(df["variant"].to_numpy(np.int64), np.asarray(self.plan[i], np.int64)):
            raise StoreError(self.part(i), "its variant column does not match the plan; not merged")
        return df

    # ------------------------------------------------------------------ preparing OUT
    def prepare(self, resume: bool, force: bool, outputs: list[str]) -> bool:
        """:meth:`StudyFolder.prepare` with ``results.parquet`` and the parts; ``outputs``:
        the other files the run will write (the report, results.csv). On ``resume`` the
        part hashes the manifest recorded when the parts were merged are kept: a part is
        then verified against them too (:meth:`verify_part`), and the manifest rewritten
        with them is the one that was there."""
        if resume:
            self.parts_sha = self._merged_hashes()
            self.merged_sha = dict(self.parts_sha)
        return super().prepare(resume, force, [RESULTS, *outputs])

    def _merged_hashes(self) -> dict[int, str]:
        """{part index: sha256} the old manifest recorded for the parts of this plan (an
        unreadable or foreign manifest records none; :meth:`prepare` judges it)."""
        try:
            with open(self.path(MANIFEST)) as fh:
                old = json.load(fh)
        except (OSError, ValueError):
            return {}
        parts = old.get("parts") if isinstance(old, dict) else None
        if not isinstance(parts, list) or len(parts) != len(self.plan):
            return {}
        out = {}
        for i, entry in enumerate(parts):
            sha = entry.get("sha256") if isinstance(entry, dict) else None
            same_plan = isinstance(entry, dict) and entry.get("variants_sha256") == (
                variants_digest(self.plan[i])
            )
            if isinstance(sha, str) and same_plan:
                out[i] = sha
        return out

    def setup(self) -> None:
        try:
            os.makedirs(self.parts, exist_ok=True)
        except OSError as exc:
            raise io_error(self.parts, exc) from None

    def _ours_parts(self) -> list[int]:
        return [i for i in self._part_indices() if self.read_record(i) is not None]

    def has_work(self, listed: dict) -> bool:
        return bool(self._ours_parts())

    def recognise(self, name: str) -> bool:
        """``results.parquet`` is jaxquad's when it equals the merge of the verified parts."""
        if name != RESULTS or any(self.verify_part(i) for i in range(len(self.plan))):
            return False
        try:
            have = pd.read_parquet(self.path(RESULTS))
            want = self._concat()
        except Exception:  # unreadable or not this plan's: not proven
            return False
        return have.reset_index(drop=True).equals(want)

    def extra_blockers(self) -> list[tuple[str, str]]:
        """A part file of the plan without a record: jaxquad did not write it."""
        return [
            (self.part(i), f"not written by jaxquad: no record {os.path.basename(self.record(i))}")
            for i in range(len(self.plan))
            if os.path.exists(self.part(i)) and self.read_record(i) is None
        ]

    def clear(self) -> None:
        for i in self._ours_parts():
            remove_quietly(self.part(i))
            remove_quietly(self.record(i))

    def temporary_folders(self):
        return [*super().temporary_folders(), (self.parts, _PART_TMP.match)]

    def _part_indices(self) -> list[int]:
        """Indices of the part tables present in OUT/parts, sorted."""
        out = []
        for name in os.listdir(self.parts):
            m = re.match(r"^part-(\d{5,})\.parquet$", name)
            if m:
                out.append(int(m.group(1)))
        return sorted(out)

    # ------------------------------------------------------------------ merging
    def merge(self, provenance: dict | None = None) -> tuple[pd.DataFrame, dict]:
        """Verify every part, concatenate them in variant order into ``results.parquet``
        (with ``provenance`` as the JSON string ``attrs["jaxquad"]`` of its metadata).

        Returns:
            (the table, {part index: sha256}).
        """
        bad = {i: why for i in range(len(self.plan)) if (why := self.verify_part(i))}
        if bad:
            i, why = next(iter(bad.items()))
            raise StoreError(
                self.out,
                f"{len(bad)} of {len(self.plan)} parts missing or failing "
                f"verification (first: {part_name(i)}: {why}); run again "
                f"with {self.naming.resume}",
            )
        df = self._concat()
        n = self.identity["variants"]
        if len(df) != n or not np.array_equal(df["variant"].to_numpy(np.int64), np.arange(n)):
            raise StoreError(
                self.out,
                f"the parts hold {len(df)} rows, not exactly one row per "
                f"variant 0..{n - 1}; not merged",
            )
        if provenance is not None:
            df.attrs["jaxquad"] = json.dumps(provenance, sort_keys=True)
        self.commit(RESULTS, lambda tmp: df.to_parquet(tmp, index=False))
        self.parts_sha = {i: self.read_record(i)["sha256"] for i in range(len(self.plan))}
        return df, self.parts_sha

    def _concat(self) -> pd.DataFrame:
        """Every part, in variant order."""
        df = pd.concat([self.read_part(i) for i in range(len(self.plan))], ignore_index=True)
        return df.sort_values("variant", kind="stable").reset_index(drop=True)
